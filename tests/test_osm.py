"""The offline OpenStreetMap reader (starsplus.inputs.osm): tag rules on small synthetic files,
the real Aguascalientes extract (.osm.bz2 and .osm.pbf of the same data), and the errors."""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import require
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from starsplus.errors import StarsError
from starsplus.geo import haversine_m
from starsplus.inputs.osm import OsmGraph, load_osm, maxspeed_mps, read_osm

AGUAS = "network/osm_aguascalientes/aguascalientes.osm"
FOOT_ONLY = ("footway", "pedestrian", "steps", "path")
ARRAYS = ("node_ids", "lat", "lon", "src", "dst", "length_m", "edge_time_s", "highway", "way_id")


@pytest.fixture(scope="module")
def osmium():
    return pytest.importorskip("osmium", reason="the [osm] extra (pyosmium) is not installed")


def write_osm(path: Path, nodes: dict[int, tuple[float, float]],
              ways: list[tuple[int, list[int], dict[str, str]]]) -> Path:
    """A minimal OSM XML file: ``nodes`` {id: (lat, lon)}, ``ways`` [(id, refs, tags)]."""
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", '<osm version="0.6" generator="test">']
    lines += [f'  <node id="{i}" version="1" lat="{la:.7f}" lon="{lo:.7f}"/>' for i, (la, lo) in nodes.items()]
    for wid, refs, tags in ways:
        lines.append(f'  <way id="{wid}" version="1">')
        lines += [f'    <nd ref="{r}"/>' for r in refs]
        lines += [f'    <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        lines.append("  </way>")
    path.write_text("\n".join([*lines, "</osm>", ""]), encoding="utf-8")
    return path


def edges_of(g: OsmGraph, way: int) -> list[tuple[int, int]]:
    """The (OSM node id, OSM node id) edges of one way, in output order."""
    sel = g.way_id == way
    return list(zip(g.node_ids[g.src[sel]].tolist(), g.node_ids[g.dst[sel]].tolist(), strict=True))


def hav(nodes: dict[int, tuple[float, float]], refs: list[int]) -> float:
    la = np.array([nodes[r][0] for r in refs])
    lo = np.array([nodes[r][1] for r in refs])
    return float(haversine_m(la[:-1], lo[:-1], la[1:], lo[1:]).sum())


# ----------------------------------------------------------------------------- synthetic rules

# a 3 x 5 grid of nodes about 100 m apart
GRID = {10 * r + c: (21.87 + 0.0009 * r, -102.27 + 0.001 * c) for r in range(1, 4) for c in range(1, 6)}
RULES = [
    (100, [11, 12, 13], {"highway": "residential", "oneway": "-1", "maxspeed": "30 mph"}),
    (101, [13, 14], {"highway": "footway"}),
    (102, [14, 24], {"highway": "residential", "oneway": "reversible"}),
    (103, [21, 31, 32, 21], {"highway": "tertiary", "junction": "roundabout"}),  # closed, alone
    (104, [24, 23], {"highway": "residential", "access": "private", "foot": "yes"}),
    (105, [23, 33], {"highway": "cycleway", "foot": "designated"}),
    (106, [33, 34], {"highway": "cycleway"}),
    (107, [11, 21], {"highway": "service", "service": "parking_aisle"}),
    (108, [22, 23, 33, 32, 22], {"highway": "pedestrian", "area": "yes"}),
    (109, [13, 999, 23, 33], {"highway": "residential", "oneway": "yes", "maxspeed": "RU:urban"}),  # 999: missing
    (110, [34, 24], {"highway": "motorway"}),
    (111, [15, 25], {"highway": "residential", "motor_vehicle": "no", "motorcar": "yes", "maxspeed": "36"}),
    (112, [14, 14, 24], {"highway": "secondary", "oneway": "no", "junction": "roundabout"}),  # repeated ref
]


@pytest.fixture(scope="module")
def rules_file(tmp_path_factory, osmium) -> Path:
    return write_osm(tmp_path_factory.mktemp("osm") / "rules.osm", GRID, RULES)


def test_drive_rules(rules_file):
    g = read_osm(rules_file, "drive")
    assert edges_of(g, 100) == [(13, 11)]  # oneway=-1: backward only; 12 is a shape node, folded in
    assert 12 not in g.node_ids.tolist()
    assert edges_of(g, 102) == [(14, 24), (24, 14)]  # reversible: both ways, as OSMnx
    # a closed roundabout alone: split at its middle node, one-way
    assert edges_of(g, 103) == [(21, 31), (31, 21)] and g.info["loops_split"] == 1
    assert edges_of(g, 109) == [(23, 33)] and g.info["missing_node_refs"] == 1  # split where 999 is missing
    assert edges_of(g, 110) == [(34, 24)]  # motorway: implied one-way
    assert edges_of(g, 111) == [(15, 25), (25, 15)]  # motorcar=yes beats motor_vehicle=no
    assert edges_of(g, 112) == [(14, 24), (24, 14)]  # oneway=no beats the implied one-way
    assert set(g.way_id.tolist()) == {100, 102, 103, 109, 110, 111, 112}  # 101, 104-108 are not drivable
    assert g.info["ways"] == 13 and g.info["ways_kept"] == 7 and g.info["oneway_edges"] == 5
    length = g.length_m[g.way_id == 100][0]
    assert length == pytest.approx(hav(GRID, [11, 12, 13]), abs=1e-6)
    assert g.edge_time_s[g.way_id == 100][0] == pytest.approx(length / (30 * 0.44704))
    assert g.edge_time_s[g.way_id == 111] == pytest.approx(g.length_m[g.way_id == 111] / 10.0)
    assert np.isnan(g.edge_time_s[g.way_id == 109]).all() and np.isnan(g.edge_time_s[g.way_id == 102]).all()
    assert g.node_ids.tolist() == sorted(g.node_ids.tolist())


def test_walk_rules(rules_file):
    g = read_osm(rules_file, "walk")
    assert set(g.way_id.tolist()) == {100, 101, 102, 103, 104, 105, 107, 109, 111, 112}  # not 106, 108, 110
    assert edges_of(g, 100) == [(11, 13), (13, 11)]  # one-way streets are walked both ways
    assert edges_of(g, 104) == [(24, 23), (23, 24)]  # foot=yes beats access=private
    assert np.isnan(g.edge_time_s).all()
    pairs = list(zip(g.src.tolist(), g.dst.tolist(), strict=True))
    assert pairs[1::2] == [(v, u) for u, v in pairs[0::2]]  # every edge followed by its reverse


def test_maxspeed_parsing():
    assert maxspeed_mps("50") == pytest.approx(50 / 3.6)
    assert maxspeed_mps("50 km/h") == maxspeed_mps("50kmh") == maxspeed_mps(" 50 KPH ") == pytest.approx(50 / 3.6)
    assert maxspeed_mps("30 mph") == pytest.approx(30 * 1609.344 / 3600)
    assert maxspeed_mps("10 knots") == pytest.approx(18.52 / 3.6)
    for text in (None, "", "RU:urban", "walk", "none", "signals", "50;30", "0", "-5", "fast"):
        assert math.isnan(maxspeed_mps(text)), text


def test_no_usable_way(tmp_path, osmium):
    p = write_osm(tmp_path / "paths.osm", GRID, [(1, [11, 12], {"highway": "footway"}),
                                                  (2, [12, 13], {"highway": "steps"}), (3, [13, 14], {})])
    with pytest.raises(StarsError, match=r"paths\.osm: the file has 3 ways \(2 with a highway tag\) but none is a "
                                         r"drivable highway"):
        read_osm(p, "drive")
    assert read_osm(p, "walk").info["edges"] == 4
    with pytest.raises(StarsError, match="mode must be 'drive' or 'walk'"):
        read_osm(p, "bike")  # type: ignore[arg-type]


def test_missing_pyosmium(tmp_path, monkeypatch):
    p = write_osm(tmp_path / "x.osm", GRID, RULES)
    monkeypatch.setitem(sys.modules, "osmium", None)  # import osmium now raises ImportError
    with pytest.raises(StarsError) as exc:
        read_osm(p)
    assert str(exc.value) == (f'{p}: reading OpenStreetMap files needs the optional extra: pip install '
                              f'"starsplus[osm]" (pyosmium)')


def test_missing_file_and_wrong_suffix(tmp_path):
    with pytest.raises(StarsError, match=r"nothere\.osm\.pbf: OpenStreetMap file does not exist"):
        read_osm(tmp_path / "nothere.osm.pbf")
    p = tmp_path / "roads.txt"
    p.write_text("<osm/>")
    with pytest.raises(StarsError, match=r"roads\.txt: unknown OpenStreetMap file suffix; expected one of \.osm"):
        load_osm(p)


def test_garbage_xml(tmp_path, osmium):
    p = tmp_path / "bad.osm"
    p.write_text("this is not xml")
    with pytest.raises(StarsError, match=r"bad\.osm: cannot read OpenStreetMap data \(damaged or truncated"):
        read_osm(p)


# ----------------------------------------------------------------------------- the real extract

@pytest.fixture(scope="module")
def aguas(shared_data, osmium) -> dict[tuple[str, str], OsmGraph]:
    """read_osm of both files in both modes, keyed by (suffix, mode)."""
    paths = {s: require(shared_data, AGUAS + s) for s in (".bz2", ".pbf")}
    return {(s, m): read_osm(p, m) for s, p in paths.items() for m in ("drive", "walk")}


@pytest.fixture(scope="module")
def raw_ways(shared_data, osmium) -> dict[int, tuple[list[int], np.ndarray, np.ndarray, dict[str, str]]]:
    """Every way of the extract read independently: {id: (refs, lat, lon, tags)}."""
    fp = osmium.FileProcessor(str(require(shared_data, AGUAS + ".pbf"))).with_locations()
    out = {}
    for obj in fp:
        if obj.is_way():
            out[obj.id] = ([n.ref for n in obj.nodes], np.array([n.lat for n in obj.nodes]),
                           np.array([n.lon for n in obj.nodes]), dict(obj.tags))
    return out


@pytest.mark.realdata
@pytest.mark.parametrize("mode", ["drive", "walk"])
def test_bz2_and_pbf_identical(aguas, mode):
    a, b = aguas[".bz2", mode], aguas[".pbf", mode]
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    assert {k: v for k, v in a.info.items() if k != "path"} == {k: v for k, v in b.info.items() if k != "path"}
    assert a.info["ways"] == 733 and a.info["highway_ways"] == 674 and a.info["mode"] == mode


@pytest.mark.realdata
def test_drive_and_walk_highways(aguas):
    drive, walk = Counter(aguas[".pbf", "drive"].highway.tolist()), Counter(aguas[".pbf", "walk"].highway.tolist())
    assert not any(drive[h] for h in FOOT_ONLY)
    assert all(walk[h] > 0 for h in FOOT_ONLY)
    assert drive["residential"] > 0 and drive["primary"] > 0 and walk["residential"] > 0
    kept = aguas[".pbf", "drive"].info["ways_kept_by_highway"]
    assert "footway" not in kept and kept["primary"] == 46 and kept["residential"] < 350  # access=private dropped


@pytest.mark.realdata
def test_walk_both_directions_and_known_oneway(aguas):
    w = aguas[".pbf", "walk"]
    assert w.info["oneway_edges"] == 0
    fwd = Counter(zip(w.src.tolist(), w.dst.tolist(), w.way_id.tolist(), strict=True))
    assert fwd == Counter(zip(w.dst.tolist(), w.src.tolist(), w.way_id.tolist(), strict=True))
    roble = 75258247  # Calle Roble, oneway=yes
    d_edges, w_edges = edges_of(aguas[".pbf", "drive"], roble), edges_of(w, roble)
    assert len(d_edges) >= 2 and not set(d_edges) & {(v, u) for u, v in d_edges}
    assert Counter(w_edges) == Counter(d_edges + [(v, u) for u, v in d_edges])


@pytest.mark.realdata
@pytest.mark.parametrize("mode", ["drive", "walk"])
def test_lengths_and_simplification(aguas, raw_ways, mode):
    g = aguas[".pbf", mode]
    graph = set(g.node_ids.tolist())
    kept = sorted(set(g.way_id.tolist()))
    uses: Counter[int] = Counter()
    ends = set()
    for wid in kept:
        refs = raw_ways[wid][0]
        uses.update(refs)
        ends.update((refs[0], refs[-1]))
    must = ends | {n for n, c in uses.items() if c >= 2}
    assert must <= graph  # every way end and every intersection is a graph node
    nbrs: dict[int, set[int]] = {}
    for u, v in zip(g.node_ids[g.src].tolist(), g.node_ids[g.dst].tolist(), strict=True):
        nbrs.setdefault(u, set()).add(v)
        nbrs.setdefault(v, set()).add(u)
    # any other graph node only splits a loop (both its neighbours are the same node)
    assert all(len(nbrs[n]) == 1 for n in graph - must)
    # each edge's length is the haversine sum of the way's geometry between its two nodes
    for k in range(g.src.shape[0]):
        refs, lat, lon, _ = raw_ways[int(g.way_id[k])]
        u, v = int(g.node_ids[g.src[k]]), int(g.node_ids[g.dst[k]])
        spans = []
        for i in (i for i, r in enumerate(refs) if r == u):
            for step in (1, -1):
                j = i + step
                while 0 <= j < len(refs) and refs[j] not in graph:
                    j += step
                if 0 <= j < len(refs) and refs[j] == v:
                    a, b = min(i, j), max(i, j)
                    spans.append(haversine_m(lat[a:b], lon[a:b], lat[a + 1:b + 1], lon[a + 1:b + 1]).sum())
        assert spans and min(abs(s - g.length_m[k]) for s in spans) <= 1e-6, (k, u, v)


@pytest.mark.realdata
def test_maxspeed_times(aguas, raw_ways):
    g = aguas[".pbf", "drive"]
    has = np.array([maxspeed_mps(raw_ways[int(w)][3].get("maxspeed")) for w in g.way_id])
    assert np.isfinite(has).sum() == g.info["maxspeed_edges"] > 0
    finite = np.isfinite(g.edge_time_s)
    assert np.array_equal(finite, np.isfinite(has))
    assert g.edge_time_s[finite] == pytest.approx(g.length_m[finite] / has[finite])
    assert (g.edge_time_s[finite] > 0).all()
    assert np.isnan(aguas[".pbf", "walk"].edge_time_s).all()


@pytest.mark.realdata
@pytest.mark.parametrize("mode", ["drive", "walk"])
def test_load_osm(shared_data, osmium, mode):
    p = require(shared_data, AGUAS + ".pbf")
    net = load_osm(p, mode=mode)
    g = csr_matrix((np.ones(net.n_edges), net.indices, net.indptr), shape=(net.n_nodes, net.n_nodes))
    assert connected_components(g, directed=True, connection="strong")[0] == 1
    assert net.name == "aguascalientes" and net.source_files == (str(p),)
    assert (net.length_m > 0).all() and np.isfinite(net.travel_time_s).all()
    assert net.info["mode"] == mode and net.info["osm"]["mode"] == mode
    assert net.n_nodes >= 0.9 * net.info["nodes_before_scc"]
    assert "footway" in net.info["ways_kept_by_highway"] if mode == "walk" else \
        "footway" not in net.info["ways_kept_by_highway"]


@pytest.mark.realdata
def test_load_osm_network_weights(shared_data, osmium):
    net = load_osm(require(shared_data, AGUAS + ".bz2"), weights="network")
    assert net.info["weights"] == "network"
    assert np.isfinite(net.travel_time_s).all() and (net.travel_time_s > 0).all()


@pytest.mark.realdata
@pytest.mark.parametrize("suffix", [".bz2", ".pbf"])
def test_truncated_file(shared_data, osmium, tmp_path, suffix):
    data = require(shared_data, AGUAS + suffix).read_bytes()
    p = tmp_path / f"cut.osm{suffix}"
    p.write_bytes(data[: len(data) // 3])
    with pytest.raises(StarsError, match=rf"cut\.osm\{suffix}: cannot read OpenStreetMap data"):
        read_osm(p)
