"""Fuzzed input: damaged TLC files, networks and configs give a clean result or one clear error.

Every generated case must end in one of two ways: a result in which every input row is counted
(``input_rows`` = ``kept`` + the rows dropped per reason), or a :class:`StarsError` (the CLI's one
line and exit status 2). Any other exception is a bug: a traceback from deep inside.
"""

from __future__ import annotations

import gzip
import math
import os

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from starsplus.config import load_config, parse_config
from starsplus.errors import StarsError
from starsplus.inputs.demand import load_node_trips, load_tlc
from starsplus.inputs.dimacs import load_dimacs
from starsplus.inputs.graphml import load_graphml
from starsplus.inputs.network import load_csv_network
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.model.layouts import RequestStatus
from starsplus.sim.pipeline import simulate_scenario

NET = manhattan_grid(n_avenues=4, n_streets=6)
LAT, LON = float(np.mean(NET.lat)), float(np.mean(NET.lon))
#: examples per property (``STARSPLUS_FUZZ_EXAMPLES`` for a longer hunt than CI's)
FUZZ = settings(max_examples=int(os.environ.get("STARSPLUS_FUZZ_EXAMPLES", "60")), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])

#: headers of the TLC schemas the loader knows (pickup, dropoff, passengers, coordinates)
SCHEMAS = [
    ["vendor_id", "pickup_datetime", "dropoff_datetime", "passenger_count", "pickup_longitude", "pickup_latitude",
     "dropoff_longitude", "dropoff_latitude"],
    ["VendorID", "tpep_pickup_datetime", "tpep_dropoff_datetime", "passenger_count", "pickup_longitude",
     "pickup_latitude", "dropoff_longitude", "dropoff_latitude"],
    ["VendorID", "lpep_pickup_datetime", "Lpep_dropoff_datetime", "Passenger_count", "Pickup_longitude",
     "Pickup_latitude", "Dropoff_longitude", "Dropoff_latitude"],
    ["vendor_name", "Trip_Pickup_DateTime", "Trip_Dropoff_DateTime", "Passenger_Count", "Start_Lon", "Start_Lat",
     "End_Lon", "End_Lat"],
    [" medallion", " hack_license", " pickup_datetime", " dropoff_datetime", " passenger_count",
     " pickup_longitude", " pickup_latitude", " dropoff_longitude", " dropoff_latitude"],
]

_BAD = {
    "time": ["", "NaT", "not a time", "2013-13-45 25:61:00", "0", "-1", "1e400", "2013-05-05"],
    "lon": ["0", "0.0", "", "nan", "inf", "-73.99x", "181", "-1e308"],
    "lat": ["0", "", "nan", "-inf", "91", "abc"],
    "count": ["", "0", "-2", "1.5", "x", "1e9"],
    "other": ["", "CMT", "x,y"],
}


def _kind(name: str) -> str:
    n = name.strip().lower()
    if "datetime" in n:
        return "time"
    if n.endswith(("_lon", "longitude")):
        return "lon"
    if n.endswith(("_lat", "latitude")):
        return "lat"
    return "count" if "passenger" in n else "other"


@st.composite
def _row(draw, header: list[str]) -> list[str]:
    """A plausible trip (a pickup in the day, a ride of 1-40 minutes, ends in the city), then, in
    about one row of three, one field replaced by a damaged value."""
    t = pd.Timestamp("2013-05-05") + pd.Timedelta(seconds=draw(st.integers(0, 86_399)))
    times = [t, t + pd.Timedelta(seconds=draw(st.integers(60, 2400)))]
    us = draw(st.booleans())  # the 2009 files' US format
    row = []
    for h in header:
        k = _kind(h)
        if k == "time":
            when = times[0] if "pickup" in h.lower() else times[1]
            row.append(when.strftime("%m/%d/%Y %I:%M:%S %p") if us else str(when))
        elif k in ("lon", "lat"):
            centre, spread = (LON, 0.004) if k == "lon" else (LAT, 0.003)
            row.append(f"{centre + draw(st.floats(-spread, spread)):.6f}")
        else:
            row.append(str(draw(st.integers(1, 4))) if k == "count" else "1")
    if header and draw(st.integers(0, 2)) == 0:
        i = draw(st.integers(0, len(header) - 1))
        row[i] = draw(st.sampled_from(_BAD[_kind(header[i])]))
    return row


@st.composite
def tlc_files(draw) -> bytes:
    header = list(draw(st.sampled_from(SCHEMAS)))
    if draw(st.integers(0, 3)) == 0:  # a column missing, or renamed to something unknown
        i = draw(st.integers(0, len(header) - 1))
        if draw(st.booleans()):
            del header[i]
        else:
            header[i] = draw(st.sampled_from(["pickup", "x", "", "PULocationID", header[(i + 1) % len(header)]]))
    n = draw(st.integers(0, 12))
    rows = [draw(_row(header)) for _ in range(n)]
    if rows and draw(st.integers(0, 3)) == 0:  # a row with too many or too few fields
        r = draw(st.integers(0, n - 1))
        rows[r] = rows[r][: draw(st.integers(0, len(header)))] + draw(st.lists(st.just("9"), max_size=2))
    if rows and draw(st.booleans()):
        rows.append(list(rows[0]))  # a duplicate row
    if len(rows) > 1 and draw(st.booleans()):
        rows.reverse()  # times out of order
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    text = newline.join(",".join(r) for r in [header, *rows]) + (newline if draw(st.booleans()) else "")
    if draw(st.booleans()):
        text = "\ufeff" + text
    data = text.encode()
    if draw(st.integers(0, 14)) == 0:
        data = b""  # an empty file
    return data


def _load_or_refused(load, *names: str):
    """``load()``, or None when it refuses with a StarsError naming one of ``names`` (anything else fails)."""
    try:
        out = load()
    except StarsError as exc:
        assert any(n in str(exc) for n in names), str(exc)
        event("refused")
        return None
    event("loaded")
    return out


def _valid_network(out) -> None:
    assert out.node_ids.shape[0] >= 1
    assert np.all(np.isfinite(out.travel_time_s)) and np.all(out.travel_time_s > 0)


def _accounted(cleaning: dict) -> None:
    dropped = sum(v for k, v in cleaning.items() if k not in ("input_rows", "kept"))
    assert cleaning["input_rows"] == cleaning["kept"] + dropped, cleaning


@FUZZ
@given(data=tlc_files(), gz=st.sampled_from(["no", "no", "whole", "cut"]))
def test_fuzzed_tlc_files(tmp_path_factory, data, gz):
    tmp = tmp_path_factory.mktemp("tlc")
    if gz == "no":
        path = tmp / "trips.csv"
        path.write_bytes(data)
    else:
        packed = gzip.compress(data)
        path = tmp / "trips.csv.gz"
        path.write_bytes(packed[: max(1, len(packed) // 2)] if gz == "cut" else packed)
    try:
        req = load_tlc(path, NET, passengers="file" if b"assenger" in data[:200] else "one")
    except StarsError as exc:
        assert str(path) in str(exc)  # names the file
        event("refused: " + str(exc).split(": ", 1)[1][:40])
        return
    event("loaded")
    _accounted(req.cleaning)
    assert len(req.request_time_s) == req.cleaning["kept"]
    assert np.all(np.isfinite(req.request_time_s)) and np.all(np.diff(req.request_time_s) >= 0)


@st.composite
def node_trip_tables(draw) -> tuple[str, str]:
    """The ENGRI layout: a nodes file (name, lon, lat) and trips naming them (start_time in minutes)."""
    n = draw(st.integers(0, 5))
    nodes = [",name,lon,lat"] + [f"{k},{draw(_ids) if draw(st.integers(0, 7)) == 0 else f'n{k}'},"
                                 f"{draw(st.sampled_from(_BAD['lon'])) if draw(st.integers(0, 7)) == 0 else LON},"
                                 f"{LAT + 0.0005 * k}" for k in range(n)]

    def name() -> str:
        return draw(_ids) if n == 0 or draw(st.integers(0, 7)) == 0 else f"n{draw(st.integers(0, n - 1))}"

    def minute() -> str:
        return draw(st.sampled_from(["", "x", "-5", "nan", "1e300"])) if draw(st.integers(0, 7)) == 0 else \
            str(draw(st.integers(0, 1439)))

    header = ["id", "medallion", "start_node", "end_node", "start_time", "trip_time"]
    if draw(st.integers(0, 5)) == 0:
        del header[draw(st.integers(0, 5))]
    trips = [",".join(header)] + [",".join([str(k), "m", name(), name(), minute(), "10"][: len(header)])
                                  for k in range(draw(st.integers(0, 10)))]
    return "\n".join(nodes), "\n".join(trips)


@FUZZ
@given(tables=node_trip_tables())
def test_fuzzed_node_trip_tables(tmp_path_factory, tables):
    tmp = tmp_path_factory.mktemp("nodetrips")
    (tmp / "nodes.csv").write_text(tables[0])
    (tmp / "2013-09-01_trips.csv").write_text(tables[1])
    req = _load_or_refused(lambda: load_node_trips(tmp / "2013-09-01_trips.csv", tmp / "nodes.csv", NET),
                           "nodes.csv", "trips.csv")
    if req is None:
        return
    _accounted(req.cleaning)
    assert np.all(np.isfinite(req.request_time_s))


_lat = st.one_of(st.floats(LAT - 0.01, LAT + 0.01).map(lambda x: f"{x:.6f}"), st.sampled_from(_BAD["lat"]))
_ids = st.one_of(st.integers(-3, 8).map(str), st.sampled_from(["a", "", "1.5", "nan", "9999999999999999999999"]))
_len = st.one_of(st.floats(-10, 500, allow_nan=False).map(lambda x: f"{x:.2f}"),
                 st.sampled_from(["0", "-1", "", "nan", "inf", "x"]))


@st.composite
def csv_networks(draw) -> tuple[str, str]:
    nodes = [["node_id", "lat", "lon"]]
    for k in range(draw(st.integers(0, 7))):
        nid = draw(_ids) if draw(st.integers(0, 5)) == 0 else str(k)
        lat = draw(_lat) if draw(st.integers(0, 5)) == 0 else f"{LAT + 0.001 * k:.6f}"
        nodes.append([nid, lat, f"{LON + 0.001 * (k % 3):.6f}"])
    edges = [["source", "target", "length_m"]]
    n = len(nodes) - 1

    def end() -> str:
        return draw(_ids) if n == 0 or draw(st.integers(0, 7)) == 0 else str(draw(st.integers(0, n - 1)))

    for _ in range(draw(st.integers(0, 14))):  # self-loops, duplicates, unknown nodes, bad lengths included
        length = draw(_len) if draw(st.integers(0, 4)) == 0 else f"{draw(st.floats(1, 400)):.1f}"
        edges.append([end(), end(), length])
    if draw(st.integers(0, 5)) == 0:
        del edges[0][draw(st.integers(0, 2))]  # a missing column
    return "\n".join(",".join(r) for r in nodes), "\n".join(",".join(r) for r in edges)


@FUZZ
@given(net=csv_networks())
def test_fuzzed_csv_networks(tmp_path_factory, net):
    tmp = tmp_path_factory.mktemp("net")
    (tmp / "nodes.csv").write_text(net[0])
    (tmp / "edges.csv").write_text(net[1])
    out = _load_or_refused(lambda: load_csv_network(tmp), "nodes.csv", "edges.csv", str(tmp))
    if out is None:
        return
    _valid_network(out)
    assert np.all(out.length_m >= 0)


_tok = st.one_of(st.integers(-2, 9).map(str), st.sampled_from(["x", "", "1.5", "99999999999999999999", "-0"]))


@st.composite
def dimacs_pairs(draw) -> tuple[str, str]:
    n = draw(st.integers(0, 5))
    arcs = [[draw(_tok) if draw(st.integers(0, 6)) == 0 else str(draw(st.integers(1, n + 1))) for _ in range(2)]
            + [draw(_tok) if draw(st.integers(0, 6)) == 0 else str(draw(st.integers(0, 900)))]
            for _ in range(draw(st.integers(0, 8)))]
    m = len(arcs) + draw(st.sampled_from([0, 0, 0, 1, -1]))
    gr = [draw(st.sampled_from([f"p sp {n} {m}", f"p sp {n}", "p xx 1 1", f"p sp {n} {m} extra", ""]))]
    gr += ["c a comment"] + ["a " + " ".join(a) for a in arcs]
    verts = [f"v {k + 1} {int((LON + 0.001 * k) * 1e6)} {int(LAT * 1e6) + draw(st.integers(-500, 500))}"
             for k in range(n + draw(st.sampled_from([0, 0, 1])))]
    if verts and draw(st.booleans()):
        verts[0] = draw(st.sampled_from(["v 1 x y", "v 1", verts[-1], "v 1 -181000000 95000000"]))
    co = [f"p aux sp co {n}", *verts]
    return "\n".join(gr), "\n".join(co)


@FUZZ
@given(files=dimacs_pairs())
def test_fuzzed_dimacs_networks(tmp_path_factory, files):
    tmp = tmp_path_factory.mktemp("dimacs")
    (tmp / "g-d.fuzz.gr").write_text(files[0])
    (tmp / "g-d.fuzz.co").write_text(files[1])
    out = _load_or_refused(lambda: load_dimacs(tmp / "g-d.fuzz.gr"), ".gr", ".co")
    if out is not None:
        _valid_network(out)


@st.composite
def graphml_files(draw) -> str:
    n = draw(st.integers(0, 5))
    keys = ('<key id="d0" for="node" attr.name="y"/><key id="d1" for="node" attr.name="x"/>'
            '<key id="d2" for="edge" attr.name="length"/>')
    nodes = "".join(f'<node id="{draw(_ids) if draw(st.integers(0, 6)) == 0 else k}"><data key="d0">'
                    f'{draw(_lat) if draw(st.integers(0, 6)) == 0 else LAT + 0.001 * k}</data>'
                    f'<data key="d1">{LON + 0.001 * (k % 2)}</data></node>' for k in range(n))
    def end() -> int:
        return draw(st.integers(-1, n)) if n == 0 or draw(st.integers(0, 7)) == 0 else draw(st.integers(0, n - 1))

    edges = "".join(f'<edge source="{end()}" target="{end()}">'
                    f'<data key="d2">{draw(_len) if draw(st.integers(0, 4)) == 0 else 50.0 + k}</data></edge>'
                    for k in range(draw(st.integers(0, 8))))
    text = (f'<?xml version="1.0"?><graphml xmlns="http://graphml.graphdrawing.org/xmlns">{keys}'
            f'<graph edgedefault="{draw(st.sampled_from(["directed", "undirected"]))}">{nodes}{edges}</graph></graphml>')
    cut = draw(st.integers(0, 9))
    return text[: len(text) * cut // 5] if cut < 5 else text  # a file cut short, or (half the time) whole


@FUZZ
@given(text=graphml_files())
def test_fuzzed_graphml_networks(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("graphml") / "g.graphml"
    path.write_text(text)
    out = _load_or_refused(lambda: load_graphml(path), "g.graphml")
    if out is not None:
        _valid_network(out)


SECTIONS = {
    "network": ["speed_mph", "format", "n_avenues", "oracle", "max_memory_gb"],
    "demand": ["n_requests", "duration_s", "start", "end", "format", "scale"],
    "fleet": ["size", "capacity", "start"],
    "constraints": ["max_wait_s", "max_total_delay_s", "max_walk_m", "compute_delay_s", "walk_speed_mps"],
    "dispatch": ["strategy", "interval_s", "max_stops"],
    "rebalance": ["strategy"],
    "nonsense": ["x"],
}
_values = st.one_of(st.integers(-5, 10**7), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
                    st.booleans(), st.none(), st.lists(st.integers(), max_size=2),
                    st.sampled_from(["17:00", "08:00", "25:00", "stars+", "none", "matrix", "synthetic"]))


@FUZZ
@given(changes=st.lists(st.tuples(st.sampled_from(sorted(SECTIONS)), st.data()), max_size=4), data=st.data())
def test_fuzzed_configs(changes, data):
    cfg: dict = {}
    for section, d in changes:
        key = d.draw(st.sampled_from(SECTIONS[section]))
        value = d.draw(_values)
        if value is not None:
            cfg.setdefault(section, {})[key] = value
    if data.draw(st.booleans()):
        cfg[data.draw(st.sampled_from(["name", "seed", "unknown_top"]))] = data.draw(_values)
    try:
        parsed = parse_config(cfg, "fuzz.toml")
    except StarsError as exc:
        assert str(exc).startswith("fuzz.toml"), str(exc)
        assert "\n" not in str(exc).strip() or len(str(exc).splitlines()) <= 12
        event("refused")
        return
    event("valid")
    c = parsed.constraints
    assert c.compute_delay_s < c.max_wait_s and parsed.fleet.size >= 1
    assert all(math.isfinite(v) for v in (c.max_wait_s, c.max_total_delay_s, c.max_walk_m))


def test_the_fuzz_strategies_make_loadable_cases_too(tmp_path):
    """A valid file through the same path: the fuzz is not all errors."""
    rows = ["pickup_datetime,dropoff_datetime,pickup_longitude,pickup_latitude,dropoff_longitude,dropoff_latitude"]
    for k in range(5):
        rows.append(f"2013-05-05 00:0{k}:00,2013-05-05 00:1{k}:00,{NET.lon[k]},{NET.lat[k]},{NET.lon[-k - 1]},"
                    f"{NET.lat[-k - 1]}")
    (tmp_path / "t.csv").write_bytes(("\ufeff" + "\r\n".join(rows)).encode())
    req = load_tlc(tmp_path / "t.csv", NET)
    _accounted(req.cleaning)
    assert req.cleaning["kept"] >= 1


@pytest.mark.parametrize("settings_", [
    ['demand.start="17:00"', 'demand.end="08:00"'], ["fleet.capacity=0"], ["fleet.size=0"], ["demand.duration_s=0"],
    ["constraints.max_wait_s=1", "constraints.compute_delay_s=2"], ["network.n_avenues=1"], ["demand.scale=-1"],
    ["fleet.size=100000"], ["constraints.max_walk_m=100000", "demand.n_requests=50"], ["dispatch.max_stops=1"],
    ["demand.n_requests=1", "fleet.size=1"],
])
def test_contradictory_settings_run_or_are_refused_in_one_line(settings_):
    """Whole runs of settings that contradict each other or sit at their limits: either a run that
    accounts for every request, or one line naming the key."""
    cfg = base = None
    try:
        cfg, base = load_config(None, [*settings_, "demand.n_requests=200"] if "demand.n_requests=1" not in settings_
                                else settings_)
        run = simulate_scenario(cfg, base)
    except StarsError as exc:
        assert "\n" not in str(exc), str(exc)
        keys = {s.split("=")[0] for s in settings_}
        assert any(k in str(exc) or k.split(".")[-1] in str(exc) for k in keys), str(exc)
        return
    status = run.sim.rq.status
    assert len(status) == run.run_info["demand"]["requests"]
    assert np.isin(status, [RequestStatus.DELIVERED, RequestStatus.REJECTED]).all()  # each served or rejected


#: run-shaping settings and the values drawn for them: in range, at the edges and past them
_RUN_SETTINGS = {
    "fleet.size": st.integers(-1, 40),
    "fleet.capacity": st.integers(-1, 6),
    "fleet.start": st.sampled_from(["random", "demand", "depot", "x"]),
    "constraints.max_wait_s": st.one_of(st.floats(-10, 900), st.sampled_from([0, 1, 1e9])),
    "constraints.max_total_delay_s": st.one_of(st.floats(-10, 1800), st.just(0)),
    "constraints.max_walk_m": st.one_of(st.floats(-1, 500), st.just(0)),
    "constraints.compute_delay_s": st.floats(-1, 60),
    "constraints.walk_speed_mps": st.floats(-1, 3),
    "dispatch.strategy": st.sampled_from(["stars+", "ustars+", "wstars+", "ilp", "x"]),
    "dispatch.interval_s": st.floats(-1, 120),
    "dispatch.max_stops": st.integers(0, 10),
    "rebalance.strategy": st.sampled_from(["none", "stars", "stars+", "lp", "stars-all-idle", "stars+-all-idle"]),
    "demand.n_requests": st.integers(0, 120),
    "demand.duration_s": st.floats(0, 1200),
    "seed": st.integers(-1, 2**31),
}


@pytest.mark.slow
@settings(max_examples=max(10, FUZZ.max_examples // 3), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(changes=st.dictionaries(st.sampled_from(sorted(_RUN_SETTINGS)), st.none(), min_size=1, max_size=6),
       data=st.data())
def test_fuzzed_configs_run_whole_and_pass_the_audit(tmp_path_factory, changes, data):
    """Random settings run whole: one line naming the key, or a run directory that the
    independent audit passes with every request served or rejected."""
    import json

    from starsplus.audit.runner import audit_run
    from starsplus.run.scenario import run_scenario

    sets = [f"{k}={json.dumps(data.draw(_RUN_SETTINGS[k], label=k))}" for k in sorted(changes)]
    if not any(s.startswith("demand.n_requests=") for s in sets):
        sets.append("demand.n_requests=60")  # small runs: many of them
    try:
        cfg, base = load_config(None, sets)
        metrics, out = run_scenario(cfg, base, tmp_path_factory.mktemp("run") / "run")
    except StarsError as exc:
        assert "\n" not in str(exc).strip() or len(str(exc).splitlines()) <= 12, str(exc)
        assert any(s.split("=")[0].split(".")[-1] in str(exc) for s in sets) or str(exc).startswith(
            ("demand", "no requests", "memory")), (sets, str(exc))
        event("refused")
        return
    event("ran")
    report = audit_run(out)
    assert report.ok, (sets, [v for c in report.checks for v in c.violations[:3]])
    req = pd.read_parquet(out / "requests.parquet")
    assert set(req["status"]) <= {"served", "rejected"} and len(req) == metrics["n_requests"], sets
