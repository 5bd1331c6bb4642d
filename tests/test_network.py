"""Tests of the network loaders: tiny hand-written files for every format, plus the real data."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from starsplus.errors import StarsError
from starsplus.geo import haversine_m, mph_to_mps
from starsplus.inputs.network import (
    build_network,
    detect_format,
    edge_index,
    load_csv_network,
    load_dimacs,
    load_graphml,
    load_network,
    load_wallar,
)
from starsplus.types import max_speed_mps, quantize_times

# A 4-node square near Midtown: 1 <-> 2 <-> 3 <-> 4 <-> 1, about 100 m sides.
LAT = [40.7500, 40.7500, 40.7509, 40.7509]
LON = [-73.9900, -73.9888, -73.9888, -73.9900]
RING = [(1, 2), (2, 1), (2, 3), (3, 2), (3, 4), (4, 3), (4, 1), (1, 4)]


def write(path: Path, text: str) -> Path:
    if path.name.endswith(".gz"):
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


def check_csr(net) -> None:
    assert net.indptr.dtype == np.int64 and net.indices.dtype == np.int32
    assert net.length_m.dtype == np.float64 and net.travel_time_s.dtype == np.float64
    assert net.indptr[0] == 0 and net.indptr[-1] == net.n_edges
    assert np.all(np.diff(net.indptr) >= 0)
    key = net.edge_sources.astype(np.int64) * net.n_nodes + net.indices
    assert np.all(np.diff(key) > 0), "CSR must be sorted by (source, target) without duplicates"
    assert net.lat.shape == net.lon.shape == net.node_ids.shape == (net.n_nodes,)


def strongly_connected(net) -> bool:
    g = csr_matrix((np.ones(net.n_edges), net.indices, net.indptr), shape=(net.n_nodes,) * 2)
    return connected_components(g, directed=True, connection="strong")[0] == 1


# ----------------------------------------------------------------------------- build_network

def test_build_network_dedup_selfloops_and_csr():
    src = [0, 1, 1, 2, 3, 0, 0, 2]
    dst = [1, 2, 2, 3, 0, 0, 1, 2]
    length = [100.0, 50.0, 40.0, 80.0, 70.0, 5.0, 90.0, 1.0]
    net = build_network("t", [10, 20, 30, 40], LAT, LON, src, dst, length)
    check_csr(net)
    assert net.info["self_loops_removed"] == 2
    assert net.info["duplicates_removed"] == 2
    assert net.n_edges == 4 and net.dropped_nodes == 0
    assert net.length_m[edge_index(net, 1, 2)] == 40.0  # fastest parallel edge kept
    assert net.length_m[edge_index(net, 0, 1)] == 90.0
    assert edge_index(net, 1, 0) == -1
    np.testing.assert_array_equal(net.travel_time_s, quantize_times(net.length_m / mph_to_mps(17.5)))  # whole quanta
    assert net.info["weights"] == "speed" and net.info["speed_mph"] == 17.5


def test_build_network_keeps_largest_scc_in_order():
    # 0 -> 1 -> 2 -> 0 is a cycle; 3 only receives, 4 only sends.
    net = build_network("t", [7, 5, 9, 3, 1], LAT + [40.76], LON + [-73.98],
                        [0, 1, 2, 2, 4], [1, 2, 0, 3, 0], [10.0] * 5)
    assert net.dropped_nodes == 2
    assert net.node_ids.tolist() == [7, 5, 9]
    assert net.info["nodes_before_scc"] == 5 and net.info["edges_before_scc"] == 5
    assert net.n_edges == 3 and net.info["edges"] == 3
    assert strongly_connected(net)
    check_csr(net)


def test_build_network_network_weights_replace_and_pick_fastest():
    net = build_network("t", [1, 2], LAT[:2], LON[:2], [0, 1, 0], [1, 0, 1], [100.0, 100.0, 50.0],
                        [0.0, 12.0, 30.0], weights="network", speed_mph=17.5)
    speed_time = 100.0 / (17.5 * 0.44704)
    assert abs(net.travel_time_s[edge_index(net, 0, 1)] - speed_time) < 1e-3  # zero replaced, beats the 30 s copy
    assert net.length_m[edge_index(net, 0, 1)] == 100.0
    assert net.travel_time_s[edge_index(net, 1, 0)] == 12.0
    assert net.info["edge_times_replaced"] == 1 and net.info["weights"] == "network"


def test_edge_times_as_in_the_file():
    """Sub-second times are kept; only missing, zero or negative ones are replaced (or refused)."""
    times = [0.4, np.nan, -3.0, 0.0]
    args = ("t", [1, 2, 3], LAT[:3], LON[:3], [0, 1, 1, 2], [1, 0, 2, 1], [5.0, 100.0, 100.0, 100.0], times)
    net = build_network(*args)  # weights = "auto": the file's times, as there are some
    assert net.info["weights"] == "network" and net.info["edge_times_replaced"] == 3
    assert abs(net.travel_time_s[edge_index(net, 0, 1)] - 0.4) < 1e-3
    with pytest.raises(StarsError, match="missing, zero or negative travel time"):
        build_network(*args, missing_times="error")
    fast = build_network(*args, min_edge_time_s=1.0)
    assert net.info["edge_times_raised"] == 0 and fast.info["edge_times_raised"] == 1
    assert build_network(*args, weights="speed").info["weights"] == "speed"
    assert build_network(*args[:-1]).info["weights"] == "speed"  # no times: length / speed


def test_projected_coordinates_are_named(tmp_path):
    with pytest.raises(StarsError, match=r"look like projected coordinates.*network\.crs"):
        build_network("t", [1, 2], [5331284.5, 5331300.0], [696681.3, 696700.0], [0, 1], [1, 0], [20.0, 20.0])


def test_build_network_speed_weights():
    net = build_network("t", [1, 2], LAT[:2], LON[:2], [0, 1], [1, 0], [100.0, 200.0], [5.0, 5.0],
                        speed_mph=10.0, weights="speed")
    np.testing.assert_array_equal(net.travel_time_s, quantize_times([100.0 / mph_to_mps(10.0), 200.0 / mph_to_mps(10.0)]))


@pytest.mark.parametrize("kw, match", [
    ({"length_m": [10.0, np.nan]}, r"my/file\.csv: 1 edges .*length"),
    ({"length_m": [10.0, -1.0]}, r"my/file\.csv: .*negative length.*edge 2 -> 1"),
    ({"weights": "network"}, r"my/file\.csv: .*needs edge travel times"),
    ({"weights": "network", "missing_times": "error", "edge_time_s": [1.0, np.nan]}, r"my/file\.csv: .*travel time"),
    ({"lat": [40.0, 95.0]}, r"my/file\.csv: .*invalid coordinates"),
    ({"node_ids": [1, 1]}, r"my/file\.csv: .*not unique"),
    ({"src": [0, 0], "dst": [0, 0]}, r"my/file\.csv: .*no edges"),
    ({"weights": "fast"}, r"^weights: "),
    ({"speed_mph": 0.0}, r"^speed_mph: "),
])
def test_build_network_bad_input(kw, match):
    args = {"node_ids": [1, 2], "lat": LAT[:2], "lon": LON[:2], "src": [0, 1], "dst": [1, 0],
            "length_m": [10.0, 10.0], **kw}
    with pytest.raises(StarsError, match=match):
        build_network("t", source_files=("my/file.csv",), **args)


# ----------------------------------------------------------------------------- CSV

def csv_pair(d: Path, gz: bool = False, edges_extra: str = "") -> Path:
    d.mkdir(exist_ok=True)
    sfx = ".csv.gz" if gz else ".csv"
    write(d / f"nodes{sfx}", "node_id,lat,lon\n" + "".join(f"{i + 1},{LAT[i]},{LON[i]}\n" for i in range(4)))
    rows = "".join(f"{u},{v},{100 + 10 * k},{5 + k}\n" for k, (u, v) in enumerate(RING))
    write(d / f"edges{sfx}", "source,target,length_m,travel_time_s\n" + rows + edges_extra)
    return d


@pytest.mark.parametrize("gz", [False, True])
def test_csv_network(tmp_path, gz):
    d = csv_pair(tmp_path / "net", gz)
    net = load_csv_network(d)
    check_csr(net)
    assert net.n_nodes == 4 and net.n_edges == 8 and net.name == "net"
    assert net.length_m[edge_index(net, 0, 1)] == 100.0
    assert load_network(d).n_edges == 8 and detect_format(d) == "csv"
    timed = load_network(d, weights="network")
    assert timed.travel_time_s[edge_index(timed, 0, 1)] == 5.0
    assert len(timed.source_files) == 2


def test_csv_explicit_files_and_node_file(tmp_path):
    d = csv_pair(tmp_path / "net")
    (d / "edges.csv").rename(d / "links.csv")
    net = load_csv_network(d, edges="links.csv")
    assert net.n_edges == 8
    assert load_csv_network(d / "nodes.csv", edges=d / "links.csv").n_nodes == 4


def test_csv_missing_column(tmp_path):
    d = csv_pair(tmp_path / "net")
    write(d / "edges.csv", "source,target,len\n1,2,3\n")
    with pytest.raises(StarsError) as exc:
        load_csv_network(d)
    msg = str(exc.value)
    assert "edges.csv" in msg and "length_m" in msg and "source, target, len" in msg


def test_csv_unknown_node_id(tmp_path):
    d = csv_pair(tmp_path / "net", edges_extra="2,99,10,1\n")
    with pytest.raises(StarsError, match=r"edges\.csv.*line 10.*99"):
        load_csv_network(d)


def test_csv_bad_values_and_duplicate_nodes(tmp_path):
    d = csv_pair(tmp_path / "net", edges_extra="2,3,abc,1\n")
    with pytest.raises(StarsError, match=r"edges\.csv.*line 10.*length_m"):
        load_csv_network(d)
    d2 = csv_pair(tmp_path / "net2")
    write(d2 / "nodes.csv", "node_id,lat,lon\n1,40.75,-73.99\n2,40.75,-73.98\n1,40.76,-73.98\n")
    with pytest.raises(StarsError, match=r"nodes\.csv.*line 4.*node id 1"):
        load_csv_network(d2)


def test_missing_files(tmp_path):
    with pytest.raises(StarsError, match="nowhere"):
        load_network(tmp_path / "nowhere.graphml")
    (tmp_path / "half").mkdir()
    write(tmp_path / "half" / "nodes.csv", "node_id,lat,lon\n")
    with pytest.raises(StarsError, match=r"half.*edges\.csv"):
        load_csv_network(tmp_path / "half")
    with pytest.raises(StarsError, match="half"):
        load_network(tmp_path / "half")
    with pytest.raises(StarsError, match="format"):
        load_network(tmp_path / "half", format="shapefile")
    with pytest.raises(StarsError, match=r"x\.txt"):
        load_network(write(tmp_path / "x.txt", "hi"))


# ----------------------------------------------------------------------------- GraphML

def graphml(keys: bool, node_attrs: dict, edges: list[tuple[int, int, dict]], directed: bool = True) -> str:
    names = sorted({k for e in edges for k in e[2]})
    decl = "".join(f'<key id="e_{k}" for="edge" attr.name="{k}" attr.type="string"/>' for k in names)
    decl += "".join(f'<key id="n_{k}" for="node" attr.name="{k}" attr.type="string"/>' for k in node_attrs)
    kid = (lambda p, k: f"{p}_{k}") if keys else (lambda p, k: k)
    out = ['<?xml version="1.0" encoding="utf-8"?>', '<graphml xmlns="http://graphml.graphdrawing.org/xmlns">',
           decl if keys else "", f'<graph edgedefault="{"directed" if directed else "undirected"}">']
    for i in range(4):
        data = "".join(f'<data key="{kid("n", k)}">{v[i]}</data>' for k, v in node_attrs.items())
        out.append(f'<node id="{i + 1}">{data}</node>')
    for u, v, attrs in edges:
        data = "".join(f'<data key="{kid("e", k)}">{x}</data>' for k, x in attrs.items())
        out.append(f'<edge id="0" source="{u}" target="{v}">{data}</edge>')
    return "\n".join(out + ["</graph>", "</graphml>"])


RING_ATTRS = [(u, v, {"length": 100.0 + k, "travel_time": 9.0 + k}) for k, (u, v) in enumerate(RING)]


@pytest.mark.parametrize("gz", [False, True])
def test_graphml_with_keys(tmp_path, gz):
    p = write(tmp_path / ("g.graphml.gz" if gz else "g.graphml"),
              graphml(True, {"lat": LAT, "lon": LON, "x": [5e5] * 4, "y": [4.5e6] * 4},
                      RING_ATTRS + [(1, 2, {"length": 50.0, "travel_time": 30.0}), (3, 3, {"length": 1.0, "travel_time": 1.0})]))
    net = load_network(p, weights="speed")
    check_csr(net)
    assert detect_format(p) == "graphml" and net.name == "g"
    assert net.n_nodes == 4 and net.n_edges == 8
    assert net.info["duplicates_removed"] == 1 and net.info["self_loops_removed"] == 1
    np.testing.assert_allclose(net.lat, LAT)
    assert net.length_m[edge_index(net, 0, 1)] == 50.0  # shorter wins under uniform speed
    timed = load_graphml(p, weights="network")
    assert timed.travel_time_s[edge_index(timed, 0, 1)] == 9.0  # faster wins under network times
    assert timed.length_m[edge_index(timed, 0, 1)] == 100.0


def test_graphml_without_keys_xy_degrees_and_undirected(tmp_path):
    p = write(tmp_path / "g.graphml", graphml(False, {"x": LON, "y": LAT},
                                              [(1, 2, {"length": 10}), (2, 3, {"length": 11}),
                                               (3, 4, {"length": 12}), (4, 1, {"length": 13})], directed=False))
    net = load_graphml(p)
    assert net.n_edges == 8 and strongly_connected(net)
    np.testing.assert_allclose(net.lon, LON)


def test_graphml_time_mean_fallback(tmp_path):
    edges = [(u, v, {"length": 100.0, "time_mean": 7.5}) for u, v in RING]
    p = write(tmp_path / "g.graphml", graphml(True, {"lat": LAT, "lon": LON}, edges))
    assert np.all(load_graphml(p, weights="network").travel_time_s == 7.5)


def test_graphml_no_coordinates(tmp_path):
    p = write(tmp_path / "bare.graphml.gz", graphml(False, {}, [(u, v, {"d1": 100.0}) for u, v in RING]))
    with pytest.raises(StarsError) as exc:
        load_network(p)
    msg = str(exc.value)
    assert "bare.graphml.gz" in msg and "no node coordinates" in msg and "d1" in msg


def test_graphml_projected_xy_only_is_rejected(tmp_path):
    p = write(tmp_path / "utm.graphml", graphml(True, {"x": [5e5] * 4, "y": [4.5e6] * 4}, RING_ATTRS))
    with pytest.raises(StarsError, match=r"utm\.graphml.*no node coordinates"):
        load_graphml(p)


def test_graphml_bad_edges(tmp_path):
    p = write(tmp_path / "g.graphml", graphml(True, {"lat": LAT, "lon": LON},
                                              RING_ATTRS + [(2, 4, {"travel_time": 3.0})]))
    with pytest.raises(StarsError, match=r"g\.graphml.*edge #9 \(2 -> 4\).*'length'"):
        load_graphml(p)
    p = write(tmp_path / "h.graphml", graphml(True, {"lat": LAT, "lon": LON}, RING_ATTRS + [(2, 77, {"length": 1})]))
    with pytest.raises(StarsError, match=r"h\.graphml.*unknown node id 77"):
        load_graphml(p)
    with pytest.raises(StarsError, match=r"broken\.graphml"):
        load_graphml(write(tmp_path / "broken.graphml", "<graphml><graph><node id='1'>"))


# ----------------------------------------------------------------------------- Wallar

def wallar_dir(d: Path, extra_edge: str = "") -> Path:
    d.mkdir(exist_ok=True)
    write(d / "points.csv.gz", "".join(f"{i + 1},{LAT[i]},{LON[i]}\n" for i in range(4)))
    write(d / "edges.csv.gz", "".join(f"{k + 1},{u},{v}\n" for k, (u, v) in enumerate(RING)) + extra_edge)
    for day, base in (("week", 20), ("sat", 10), ("sun", 0)):
        write(d / f"{day}.csv.gz", "".join(f"{k + 1}," + ",".join(str(base + h + k) for h in range(24)) + "\n"
                                          for k in range(len(RING))))
    return d


def test_wallar(tmp_path):
    d = wallar_dir(tmp_path / "w")
    net = load_network(d)
    check_csr(net)
    assert detect_format(d) == "wallar" and net.n_nodes == 4 and net.n_edges == 8
    e = edge_index(net, 0, 1)
    np.testing.assert_allclose(net.length_m[e], haversine_m(LAT[0], LON[0], LAT[1], LON[1]))
    timed = load_wallar(d, weights="network", day="sat", hour=3)
    assert timed.travel_time_s[e] == 13.0 and timed.info["hour"] == 3
    zero = load_wallar(d, weights="network", day="sun", hour=0)
    speed = load_wallar(d, weights="speed")
    assert zero.travel_time_s[e] == pytest.approx(speed.travel_time_s[e], abs=1e-3)  # a zero time: length / speed
    assert zero.info["edge_times_replaced"] >= 1
    raised = load_wallar(d, weights="network", day="sun", hour=0, min_edge_time_s=2.0)
    assert raised.info["edge_times_raised"] >= 1 and raised.travel_time_s.min() >= 2.0


def test_wallar_bad_input(tmp_path):
    d = wallar_dir(tmp_path / "w", extra_edge="9,2,55\n")
    with pytest.raises(StarsError, match=r"edges\.csv\.gz.*line 9.*55"):
        load_wallar(d)
    d2 = wallar_dir(tmp_path / "w2")
    (d2 / "sat.csv.gz").unlink()
    with pytest.raises(StarsError, match=r"w2.*sat\.csv"):
        load_wallar(d2, weights="network", day="sat")
    with pytest.raises(StarsError, match="day"):
        load_wallar(d2, day="monday")
    with pytest.raises(StarsError, match="hour"):
        load_wallar(d2, hour=24)
    write(d2 / "points.csv.gz", "1,40.7\n2,40.8\n")
    with pytest.raises(StarsError, match=r"points\.csv\.gz.*3 columns"):
        load_wallar(d2)


# ----------------------------------------------------------------------------- DIMACS

def dimacs(d: Path, kind: str = "d", gz: bool = True, arcs=None, m: int | None = None) -> Path:
    sfx = ".gz" if gz else ""
    arcs = arcs if arcs is not None else [(u, v, 1000 + k) for k, (u, v) in enumerate(RING)]
    head = f"c test\nc\np sp 4 {len(arcs) if m is None else m}\nc graph\n"
    gr = write(d / f"USA-road-{kind}.T.gr{sfx}", head + "".join(f"a {u} {v} {w}\n" for u, v, w in arcs))
    write(d / f"USA-road-d.T.co{sfx}", "c coords\np aux sp co 4\n" + "".join(
        f"v {i + 1} {round(LON[i] * 1e6)} {round(LAT[i] * 1e6)}\n" for i in range(4)))
    return gr


@pytest.mark.parametrize("gz", [False, True])
def test_dimacs_distance(tmp_path, gz):
    gr = dimacs(tmp_path, gz=gz)
    net = load_network(gr)
    check_csr(net)
    assert detect_format(gr) == "dimacs" and net.name == "USA-road-d.T"
    assert net.n_nodes == 4 and net.n_edges == 8
    assert net.length_m[edge_index(net, 0, 1)] == 100.0  # 1000 units of 0.1 m
    np.testing.assert_allclose(net.lat, LAT)
    with pytest.raises(StarsError, match=r"USA-road-d\.T\.gr.*needs edge travel times"):
        load_dimacs(gr, weights="network")


def test_dimacs_time_file(tmp_path):
    dimacs(tmp_path)
    gr = dimacs(tmp_path, kind="t", arcs=[(u, v, 2000) for u, v in RING])
    net = load_dimacs(gr, weights="network", speed_mph=20.0, min_edge_time_s=0.0)
    hav = haversine_m(net.lat[net.edge_sources], net.lon[net.edge_sources], net.lat[net.indices],
                      net.lon[net.indices])
    np.testing.assert_allclose(net.length_m, hav)
    np.testing.assert_allclose(net.length_m.sum() / net.travel_time_s.sum(), mph_to_mps(20.0), rtol=1e-4)  # quanta
    assert net.info["dimacs_weight"] == "time" and net.info["dimacs_time_scale"] > 0


def test_dimacs_bad_input(tmp_path):
    gr = dimacs(tmp_path, m=9)
    with pytest.raises(StarsError, match=r"USA-road-d\.T\.gr\.gz.*header says 9 arcs"):
        load_dimacs(gr)
    gr = dimacs(tmp_path, arcs=[(u, v, 5) for u, v in RING] + [(2, 8, 5)])
    with pytest.raises(StarsError, match=r"USA-road-d\.T\.gr\.gz.*line 13.*node id 8"):
        load_dimacs(gr)
    (tmp_path / "USA-road-d.T.co.gz").unlink()
    with pytest.raises(StarsError, match=r"USA-road-d\.T\.co\.gz"):
        load_dimacs(gr)


# ----------------------------------------------------------------------------- queries

def test_max_speed_is_a_bound():
    net = build_network("t", [1, 2, 3, 4], LAT, LON, [u - 1 for u, _ in RING], [v - 1 for _, v in RING],
                        [100.0] * 8, [10.0, 10.0, 20.0, 20.0, 5.0, 5.0, 10.0, 10.0], weights="network")
    u, v = net.edge_sources, net.indices
    vmax = max_speed_mps(net)
    assert np.all(haversine_m(net.lat[u], net.lon[u], net.lat[v], net.lon[v]) / net.travel_time_s <= vmax + 1e-12)
    assert vmax == pytest.approx(haversine_m(LAT[2], LON[2], LAT[3], LON[3])[()] / 5.0)


# ----------------------------------------------------------------------------- real data

@pytest.mark.realdata
def test_real_wallar(shared_data):
    d = require(shared_data, "network/manhattan_wallar")
    net = load_network(d)
    assert (net.n_nodes, net.n_edges, net.dropped_nodes) == (4091, 9452, 0)
    assert strongly_connected(net)
    assert np.median(net.length_m) == pytest.approx(84.2, abs=0.5)
    timed = load_network(d, weights="network", day="week", hour=8)
    assert timed.travel_time_s.min() > 0 and 10 < np.median(timed.travel_time_s) < 40
    assert timed.info["edge_times_replaced"] == 21  # the week's zero times at 8 h: length / speed
    check_csr(net)


@pytest.mark.realdata
def test_real_fimdp_graphml(shared_data):
    net = load_network(require(shared_data, "network/manhattan_fimdp_subset/NYC.graphml.gz"), weights="network")
    assert net.n_nodes == 1038 and net.dropped_nodes == 0
    assert net.n_edges == 2142 - net.info["duplicates_removed"]
    assert 40.74 < net.lat.min() < net.lat.max() < 40.81
    assert np.median(net.travel_time_s) == pytest.approx(18.4, abs=1.0)
    assert 5 < max_speed_mps(net) < 50


@pytest.mark.realdata
def test_real_osm4426_has_no_coordinates(shared_data):
    p = require(shared_data, "network/manhattan_osm_4426/manhattan.graphml.gz")
    with pytest.raises(StarsError, match=r"manhattan\.graphml\.gz.*no node coordinates.*d1"):
        load_network(p)


@pytest.mark.slow
@pytest.mark.realdata
def test_real_dimacs_ny(shared_data):
    gr = require(shared_data, "network/dimacs_ny/USA-road-d.NY.gr.gz")
    require(shared_data, "network/dimacs_ny/USA-road-d.NY.co.gz")
    net = load_network(gr)  # its load time is a benchmark (benchmarks/bench_sssp.py), not a test
    assert net.n_nodes == 264346 and net.dropped_nodes == 0
    assert net.info["duplicates_removed"] == 3746 and net.info["self_loops_removed"] == 0
    # every arc of the file (733,846 on its "p sp" line) is an edge but the parallel ones (the fastest
    # of each pair is kept); no node is dropped, so no edge with it
    assert net.n_edges == 733846 - net.info["duplicates_removed"] == 730100
    assert np.median(net.length_m) == pytest.approx(95, abs=5)
    assert 40.29 < net.lat.min() and net.lat.max() < 41.31 and -74.51 < net.lon.min()
    check_csr(net)
