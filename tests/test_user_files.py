"""A user's own files, as they have them (issue 30), each run end to end and audited.

Built in ``tmp_path`` from the shared real data: a TLC file with its own column names (the
five-borough hour renamed), a FleetPy network folder in UTM metres with ``crs.info``, stop-only
nodes and sub-second edge times (the FiMDP Manhattan graph rewritten in FleetPy's layout) with a
FleetPy request file, and the raw OpenStreetMap extract as driving and as walking network.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from typer.testing import CliRunner

from starsplus import api
from starsplus.cli import app
from starsplus.errors import StarsError
from starsplus.geo import mph_to_mps
from starsplus.inputs.network import load_network
from tests.conftest import require

pytestmark = pytest.mark.realdata

TLC_NAMES = {"tpep_pickup_datetime": "ptime", "tpep_dropoff_datetime": "dtime", "passenger_count": "npass",
             "pickup_longitude": "olng", "pickup_latitude": "olat", "dropoff_longitude": "dlng",
             "dropoff_latitude": "dlat", "trip_distance": "dist"}
OSM = "network/osm_aguascalientes/aguascalientes"


def _run(data: dict, tmp_path, name: str = "run") -> tuple[api.Result, list[str]]:
    lines: list[str] = []
    result = api.simulate(api.Scenario.from_dict(data), progress=False, log=lines.append)
    report = api.audit(result.save(tmp_path / name))
    assert report.ok, [v for c in report.checks for v in c.violations][:5]
    return result, lines


# ------------------------------------------------------------------------------ a TLC file, its own names

@pytest.fixture(scope="module")
def green_like(shared_data, tmp_path_factory):
    """The real five-borough hour with a green-taxi-like header of its own (``ptime, npass, olng, ...``)."""
    src = require(shared_data, "trips/tlc_yellow_2015-01-10_h00/yellow_tripdata_2015-01-10_h00.csv.gz")
    frame = pd.read_csv(src).iloc[::5].head(6000)  # spread over the whole hour (and the evening before)
    frame = frame[list(TLC_NAMES)].rename(columns=TLC_NAMES)
    path = tmp_path_factory.mktemp("green") / "my_trips.csv"
    frame.to_csv(path, index=False)
    return path


def _tlc_scenario(path, columns: dict | None) -> dict:
    return {"name": "own-columns", "seed": 1,
            "network": {"path": "{data}/network/manhattan_wallar", "format": "wallar", "weights": "speed"},
            "demand": {"path": str(path), "format": "tlc", "start": "2015-01-10T00:00:00",
                       "end": "2015-01-10T00:15:00",
                       **({"columns": columns} if columns else {})},
            "fleet": {"size": 60}}


def test_tlc_with_its_own_column_names(green_like, tmp_path, module_cache):
    with pytest.raises(StarsError, match=r"missing pickup_datetime.*\[demand\.columns\]"):
        api.Scenario.from_dict(_tlc_scenario(green_like, None)) and api.load_demand(
            api.Scenario.from_dict(_tlc_scenario(green_like, None)))
    mapping = {"pickup_datetime": "ptime", "dropoff_datetime": "dtime", "passenger_count": "npass",
               "pickup_lon": "olng", "pickup_lat": "olat", "dropoff_lon": "dlng", "dropoff_lat": "dlat"}
    result, lines = _run(_tlc_scenario(green_like, mapping), tmp_path)
    cleaning = result.run_info["demand"]["cleaning"]
    assert cleaning["input_rows"] == 6000 and result.metrics["n_requests"] == cleaning["kept"] > 1000
    # every row accounted for, said on the console, with the warning naming the biggest reason
    assert sum(v for k, v in cleaning.items() if k not in ("input_rows", "kept") and isinstance(v, int)) \
        + cleaning["kept"] == 6000
    assert any(line.startswith("  dropped outside_network:") for line in lines)
    assert any(line.startswith("warning:") and "outside_time_window" in line for line in lines)


def test_column_mapping_errors_name_what_to_fix(green_like):
    bad = _tlc_scenario(green_like, {"pickup_datetme": "ptime"})
    with pytest.raises(StarsError, match=r"demand\.columns\.pickup_datetme.*did you mean 'pickup_datetime'"):
        api.load_demand(api.Scenario.from_dict(bad))
    bad = _tlc_scenario(green_like, {"pickup_datetime": "ptim"})
    with pytest.raises(StarsError, match=r"no such column \(did you mean 'ptime'\?\)"):
        api.load_demand(api.Scenario.from_dict(bad))


def test_projected_coordinates_need_a_crs(green_like, tmp_path):
    """UTM metres in the TLC columns: named as projected, with demand.crs; given the crs, they load."""
    from pyproj import Transformer

    frame = pd.read_csv(green_like)
    tr = Transformer.from_crs("EPSG:4326", "EPSG:32618", always_xy=True)
    for x, y in (("olng", "olat"), ("dlng", "dlat")):
        ok = (frame[x] != 0) & (frame[y] != 0)
        frame.loc[ok, x], frame.loc[ok, y] = tr.transform(frame.loc[ok, x].to_numpy(), frame.loc[ok, y].to_numpy())
    path = tmp_path / "utm.csv"
    frame.to_csv(path, index=False)
    mapping = {"pickup_datetime": "ptime", "dropoff_datetime": "dtime", "pickup_lon": "olng", "pickup_lat": "olat",
               "dropoff_lon": "dlng", "dropoff_lat": "dlat"}
    data = _tlc_scenario(path, mapping)
    with pytest.raises(StarsError, match=r"projected coordinates.*set demand\.crs"):
        api.load_demand(api.Scenario.from_dict(data))
    data["demand"]["crs"] = "EPSG:32618"
    _, req = api.load_demand(api.Scenario.from_dict(data))
    _, plain = api.load_demand(api.Scenario.from_dict(_tlc_scenario(green_like, mapping)))
    assert len(req) == len(plain) and np.array_equal(req.origin, plain.origin)


# ------------------------------------------------------------------------------ FleetPy's files

@pytest.fixture(scope="module")
def fleetpy_dirs(shared_data, tmp_path_factory):
    """A FleetPy network folder (UTM 18N, crs.info, stop-only nodes, sub-second and zero edge times)
    and a request file, written from the real FiMDP Manhattan graph."""
    from pyproj import Transformer

    net = load_network(require(shared_data, "network/manhattan_fimdp_subset/NYC.graphml.gz"), weights="network")
    rng = np.random.default_rng(7)
    root = tmp_path_factory.mktemp("fleetpy")
    base = root / "networks" / "manhattan_fimdp" / "base"
    base.mkdir(parents=True)
    x, y = Transformer.from_crs("EPSG:4326", "EPSG:32618", always_xy=True).transform(net.lon, net.lat)
    stop = np.zeros(net.n_nodes, dtype=bool)
    stop[rng.choice(net.n_nodes, 25, replace=False)] = True
    pd.DataFrame({"node_index": np.arange(net.n_nodes), "is_stop_only": stop, "pos_x": x, "pos_y": y}).to_csv(
        base / "nodes.csv", index=False)
    tt = net.travel_time_s.copy()
    short = rng.random(tt.size) < 0.05
    tt[short] = 0.4  # real sub-second times: kept as they are
    tt[rng.choice(tt.size, 10, replace=False)] = 0.0  # zeros: replaced by length / speed
    pd.DataFrame({"from_node": net.edge_sources, "to_node": net.indices, "distance": net.length_m,
                  "travel_time": tt}).to_csv(base / "edges.csv", index=False)
    (base / "crs.info").write_text("epsg:32618\n")
    trips = root / "demand" / "fimdp" / "matched" / "manhattan_fimdp"
    trips.mkdir(parents=True)
    n = 400
    pd.DataFrame({"request_id": np.arange(n) + 1000, "rq_time": np.sort(rng.integers(0, 1800, n)),
                  "start": rng.integers(0, net.n_nodes, n), "end": rng.integers(0, net.n_nodes, n)}).to_csv(
        trips / "trips_test.csv", index=False)
    return root / "networks" / "manhattan_fimdp", trips / "trips_test.csv", stop


def _fleetpy_scenario(network, trips, **network_keys) -> dict:
    return {"name": "fleetpy", "seed": 3, "network": {"path": str(network), "format": "fleetpy", **network_keys},
            "demand": {"path": str(trips), "format": "fleetpy"}, "fleet": {"size": 25}}


def test_fleetpy_network_and_requests_as_they_are(fleetpy_dirs, tmp_path, module_cache):
    network, trips, stop = fleetpy_dirs
    result, lines = _run(_fleetpy_scenario(network, trips), tmp_path)
    info = result.run_info["network"]["info"]
    assert info["weights"] == "network" and info["fleetpy_stop_only_nodes"] == 25
    assert any("edge times: the file's own" in line for line in lines)
    # no route passes through a stop-only node: they are not in the routing graph at all
    assert not np.isin(np.flatnonzero(stop), result.nodes["node_id"]).any()
    # every request is kept (those at stop-only nodes placed on the nearest routable node)
    assert result.metrics["n_requests"] == 400 and set(result.requests["request_id"]) == set(range(1000, 1400))
    # the direct trip times are FleetPy's own shortest paths on the file's times (sub-second ones kept)
    nodes = pd.read_csv(network / "base" / "nodes.csv")
    edges = pd.read_csv(network / "base" / "edges.csv")
    keep = ~nodes["is_stop_only"].to_numpy()[edges["from_node"]] & ~nodes["is_stop_only"].to_numpy()[edges["to_node"]]
    e = edges[keep]
    t = e["travel_time"].to_numpy()
    t = np.where(t > 0, t, e["distance"].to_numpy() / mph_to_mps(17.5))
    n = len(nodes)
    graph = csr_matrix((t, (e["from_node"], e["to_node"])), shape=(n, n))
    req = result.requests
    served = req["status"] == "served"
    o, d = req["origin_node"].to_numpy()[served], req["destination_node"].to_numpy()[served]
    theirs = dijkstra(graph, indices=np.unique(o))
    row = {v: i for i, v in enumerate(np.unique(o))}
    expect = theirs[[row[v] for v in o], d]
    np.testing.assert_allclose(req["direct_time_s"].to_numpy()[served], expect, atol=0.05)


def test_fleetpy_stop_only_routed_and_projection_named(fleetpy_dirs, tmp_path):
    network, trips, _ = fleetpy_dirs
    net = api.load_network(api.Scenario.from_dict(_fleetpy_scenario(network, trips, stop_only="route")))
    assert net.info["stop_only"] == "route" and net.n_nodes > 1000
    copy = tmp_path / "nocrs" / "base"
    copy.mkdir(parents=True)
    for f in ("nodes.csv", "edges.csv"):
        (copy / f).write_bytes((network / "base" / f).read_bytes())
    with pytest.raises(StarsError, match=r"look like projected coordinates.*network\.crs"):
        api.load_network(api.Scenario.from_dict(_fleetpy_scenario(copy.parent, trips)))
    net = api.load_network(api.Scenario.from_dict(_fleetpy_scenario(copy.parent, trips, crs="EPSG:32618")))
    assert 40.7 < net.lat.mean() < 40.9


# ------------------------------------------------------------------------------ OpenStreetMap, driving and walking

def _osm_scenario(drive: str, walk: str | None, max_walk_m: float = 300.0) -> dict:
    data = {"name": "aguascalientes", "seed": 1, "network": {"path": "{data}/" + drive},
            "demand": {"format": "synthetic", "n_requests": 300, "duration_s": 1800}, "fleet": {"size": 10},
            "constraints": {"max_walk_m": max_walk_m}}
    if walk is not None:
        data["walk"] = {"path": "{data}/" + walk}
    return data


@pytest.mark.parametrize("drive, walk", [(OSM + ".osm.pbf", OSM + ".osm.bz2"), (OSM + ".osm.bz2", OSM + ".osm.pbf")])
def test_osm_extract_as_driving_and_walking_network(shared_data, drive, walk, tmp_path, module_cache):
    pytest.importorskip("osmium")
    require(shared_data, drive)
    result, lines = _run(_osm_scenario(drive, walk), tmp_path)
    assert set(result.walk) == {"walk_nodes", "walk_edges", "walk_links"}
    assert any("on its own walking network" in line for line in lines)
    assert result.run_info["walk_network"]["linked_nodes"] == result.run_info["network"]["nodes"]
    assert result.metrics["service_rate_pct"] > 50
    # the walking network is walked: not the driving one made undirected (footways, steps, ...)
    plain, _ = _run(_osm_scenario(drive, None), tmp_path, "plain")
    assert plain.run_info["meeting_points"]["mean_per_node"] != result.run_info["meeting_points"]["mean_per_node"]
    assert api.load(tmp_path / "run") == result


def test_the_audit_checks_walks_on_the_run_walking_network(shared_data, tmp_path, module_cache):
    """Walk lengths changed in walk_edges.parquet: the audit's shortest walks no longer match."""
    pytest.importorskip("osmium")
    require(shared_data, OSM + ".osm.pbf")
    result = api.simulate(api.Scenario.from_dict(_osm_scenario(OSM + ".osm.pbf", OSM + ".osm.bz2")), progress=False)
    run_dir = result.save(tmp_path / "run")
    edges = pd.read_parquet(run_dir / "walk_edges.parquet")
    edges["length_m"] *= 0.5
    edges.to_parquet(run_dir / "walk_edges.parquet", index=False)
    walking = next(c for c in api.audit(run_dir).checks if c.name == "walking")
    assert walking.violations and "shortest walk" in walking.violations[0]


# ------------------------------------------------------------------------------ check before a long run

AGUA_TOML = """
name = "aguascalientes"
[network]
path = "{data}/network/osm_aguascalientes/aguascalientes.osm.pbf"
[demand]
format = "synthetic"
n_requests = 300
duration_s = 1800
[fleet]
size = 10
[constraints]
max_walk_m = 300
[walk]
path = "{data}/network/osm_aguascalientes/aguascalientes.osm.bz2"
"""


def test_check_says_what_the_inputs_hold(shared_data, tmp_path, module_cache):
    pytest.importorskip("osmium")
    require(shared_data, OSM + ".osm.pbf")
    cfg = tmp_path / "agua.toml"
    cfg.write_text(AGUA_TOML)
    runner = CliRunner()
    res = runner.invoke(app, ["check", str(cfg), "--out", str(tmp_path / "new-run")])
    assert res.exit_code == 0, res.output
    for text in ("largest strongly connected component", "coordinates: lon", "edge times: the file's own",
                 "walking network", "links:", "demand: 300 requests kept of 300 rows", "meeting points: within 300 m",
                 "memory: about", "check: ok"):
        assert text in res.output, text
    # a folder that is not a run directory: a problem for check, refused by run before simulating
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep me")
    res = runner.invoke(app, ["check", str(cfg), "--out", str(foreign)])
    assert res.exit_code == 2 and "is not a run directory" in res.output
    res = runner.invoke(app, ["run", str(cfg), "--out", str(foreign), "--no-progress"])
    assert isinstance(res.exception, StarsError) and "not a run directory" in str(res.exception)
    assert (foreign / "mine.txt").read_text() == "keep me"


def test_check_names_a_problem(green_like, tmp_path):
    """Demand on a network that does not cover it: one problem line, exit status 2."""
    cfg = tmp_path / "far.toml"
    cfg.write_text(f"""
[network]
path = "{{data}}/network/manhattan_wallar"
weights = "speed"
[demand]
path = "{green_like}"
format = "tlc"
[demand.columns]
pickup_datetime = "ptime"
dropoff_datetime = "dtime"
pickup_lon = "olng"
pickup_lat = "olat"
dropoff_lon = "dlng"
dropoff_lat = "dlat"
""")
    res = CliRunner().invoke(app, ["check", str(cfg), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2, res.output
    assert "problem:" in res.output and "the biggest reason is outside_network" in res.output


def test_newcomer_commands():
    runner = CliRunner()
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.startswith("starsplus ")
    res = runner.invoke(app, ["list"])
    assert res.exit_code == 0
    for text in ("scenarios: default", "grids:", "synthetic", "dispatchers: stars+", "rebalancers:", "fleetpy", "osm"):
        assert text in res.output
    res = runner.invoke(app, ["list", "grds"])
    assert "did you mean 'grids'" in str(res.exception)
    with pytest.raises(StarsError, match="did you mean 'weights'"):
        api.Scenario.default(overrides={"network.weigths": "speed"})
    with pytest.raises(StarsError, match="did you mean 'manhattan_sunday'"):
        api.Scenario.load("manhatan_sunday")
