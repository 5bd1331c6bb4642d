"""Taxi zones as cover-cache partitions: the shapefile (pyshp), its .prj (pyproj), exactness."""

from __future__ import annotations

import io
import struct
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
import shapefile
from conftest import require
from pyproj import CRS, Transformer

from starsplus.errors import StarsError
from starsplus.inputs.network import load_network
from starsplus.inputs.polygons import first_region, points_in_polygons
from starsplus.inputs.zones import read_taxi_zones, zone_partition
from starsplus.oracle.matrix import build_oracle
from starsplus.oracle.select import make_oracle

# --- a hand-made shapefile: pyshp's Writer, then the DBF deletion flag patched by hand ------------

X0, Y0 = 940_000.0, 150_000.0  # EPSG:2263 feet, on Staten Island


def square(half: float, cx: float = X0, cy: float = Y0, clockwise: bool = True) -> list[list[float]]:
    ring = [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half],
            [cx - half, cy - half]]  # counter-clockwise
    return ring[::-1] if clockwise else ring


def write_zip(tmp_path: Path, prj: str | None = CRS.from_epsg(2263).to_wkt("WKT1_ESRI"),
              delete: int | None = None) -> Path:
    """Three zones: A (a square), B (a square; deleted when ``delete=1``), C (a square with a hole
    and an island in the hole: shapefile rings, exteriors clockwise, the hole counter-clockwise)."""
    base = tmp_path / "zones"
    for ext in ("shp", "shx", "dbf"):  # a second call in one test: pyshp 3.2 appends to an existing .dbf
        base.with_suffix(f".{ext}").unlink(missing_ok=True)
    w = shapefile.Writer(str(base), shapeType=shapefile.POLYGON)
    w.field("LocationID", "N", 4, 0)
    w.field("zone", "C", 40)
    w.field("borough", "C", 40)
    w.poly([square(1000, X0 - 5000)])
    w.record(1, "A", "Staten Island")
    w.poly([square(1000, X0 + 5000)])
    w.record(2, "B", "Staten Island")
    w.poly([square(3000), square(2000, clockwise=False), square(1000)])
    w.record(3, "C", "Staten Island")
    w.close()
    dbf = bytearray((tmp_path / "zones.dbf").read_bytes())
    if delete is not None:  # byte 0 of a DBF record is its deletion flag: b" " live, b"*" deleted
        header_len, rec_len = struct.unpack("<HH", dbf[8:12])
        dbf[header_len + delete * rec_len] = ord("*")
    out = tmp_path / "zones.zip"
    with zipfile.ZipFile(out, "w") as z:
        for ext in ("shp", "shx"):
            z.write(tmp_path / f"zones.{ext}", f"zones/zones.{ext}")
        z.writestr("zones/zones.dbf", bytes(dbf))
        if prj is not None:
            z.writestr("zones/zones.prj", prj)
    return out


def to_lonlat(x_ft, y_ft):
    """An independent transform: pyproj from the EPSG codes (not the .prj), to NAD83 lon/lat."""
    return Transformer.from_crs("EPSG:2263", "EPSG:4269", always_xy=True).transform(x_ft, y_ft)


def test_deleted_record_is_skipped_and_shapes_stay_with_their_rows(tmp_path):
    assert [z["zone"] for z in read_taxi_zones(write_zip(tmp_path))] == ["A", "B", "C"]
    zones = read_taxi_zones(write_zip(tmp_path, delete=1))
    assert [(z["LocationID"], z["zone"], z["borough"]) for z in zones] == [(1, "A", "Staten Island"),
                                                                            (3, "C", "Staten Island")]
    # C keeps its own geometry (not B's): centred on (X0, Y0), an outer ring with a hole, and the island
    assert [len(p) for p in zones[1]["polygons"]] == [2, 1]
    x = np.array([X0 - 5000, X0 + 5000, X0 + 2500, X0 + 1500, X0, X0 + 4000])  # A, B, C, C's hole, island, out
    lon, lat = to_lonlat(x, np.full_like(x, Y0))
    assert first_region(lon, lat, [z["polygons"] for z in zones]).tolist() == [0, -1, 1, -1, 1, -1]
    np.testing.assert_allclose(zones[1]["polygons"][0][0], np.column_stack(to_lonlat(*np.array(square(3000)).T)),
                               rtol=0, atol=1e-10)


def test_missing_or_unreadable_prj_is_an_error_naming_the_file(tmp_path):
    with pytest.raises(StarsError, match=r"zones\.zip: the zip holds no \.prj file"):
        read_taxi_zones(write_zip(tmp_path, prj=None))
    with pytest.raises(StarsError, match=r"zones\.zip: zones/zones\.prj: the \.prj is not a coordinate system"):
        read_taxi_zones(write_zip(tmp_path, prj="PROJCS[not a projection"))
    (tmp_path / "no.zip").write_bytes(b"not a zip")
    with pytest.raises(StarsError, match=r"no\.zip: not a readable zip"):
        read_taxi_zones(tmp_path / "no.zip")


def test_the_prj_is_honoured(tmp_path):
    """The same feet read under another .prj (UTM 18N, metres) land elsewhere, as pyproj puts them."""
    utm = CRS.from_epsg(26918).to_wkt("WKT1_ESRI")
    zones = read_taxi_zones(write_zip(tmp_path, prj=utm))
    ref = Transformer.from_crs("EPSG:26918", "EPSG:4269", always_xy=True).transform(*np.array(square(3000)).T)
    np.testing.assert_allclose(zones[2]["polygons"][0][0], np.column_stack(ref), rtol=0, atol=1e-10)


# --- the TLC file ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zones(shared_data):
    return read_taxi_zones(require(shared_data, "zones/taxi_zones.zip"))


def test_zones_read_and_land_on_the_map(zones):
    assert len(zones) == 263
    by_borough: dict[str, int] = {}
    for z in zones:
        by_borough[z["borough"]] = by_borough.get(z["borough"], 0) + 1
    assert by_borough == {"EWR": 1, "Queens": 69, "Bronx": 43, "Manhattan": 69, "Staten Island": 20,
                          "Brooklyn": 61}
    ewr = zones[0]["polygons"][0][0]
    assert zones[0]["zone"] == "Newark Airport"
    assert -74.2 < ewr[:, 0].mean() < -74.15 and 40.66 < ewr[:, 1].mean() < 40.71
    # landmarks (WGS84, from maps) in their zones, across the city and far from the projection's
    # false origin (74 W, 40 10' N: 40-80 km south of these)
    marks = {"JFK Airport": (-73.7781, 40.6413), "LaGuardia Airport": (-73.8740, 40.7769),
             "Newark Airport": (-74.1745, 40.6895), "Central Park": (-73.9665, 40.7812),
             "Charleston/Tottenville": (-74.2530, 40.5008), "Freshkills Park": (-74.1860, 40.5766),
             "Pelham Bay Park": (-73.8080, 40.8650), "Van Cortlandt Park": (-73.8857, 40.8977),
             "Flushing Meadows-Corona Park": (-73.8448, 40.7400)}
    lon, lat = np.array(list(marks.values())).T
    k = first_region(lon, lat, [z["polygons"] for z in zones])
    assert [zones[i]["zone"] for i in k] == list(marks)


def test_zones_match_an_independent_pyproj_transform(zones, shared_data):
    """Every vertex of the Staten Island, Bronx and Queens zones, against pyproj from EPSG:2263
    (not the .prj) on the raw .shp coordinates read by pyshp alone."""
    with zipfile.ZipFile(require(shared_data, "zones/taxi_zones.zip")) as z:
        blob = {ext: io.BytesIO(z.read(f"taxi_zones/taxi_zones.{ext}")) for ext in ("shp", "shx", "dbf")}
    raw = shapefile.Reader(**blob)
    picked = [i for i, z in enumerate(zones) if z["borough"] in ("Staten Island", "Bronx", "Queens")]
    assert len(picked) == 20 + 43 + 69
    xy = np.concatenate([np.asarray(raw.shape(i).points) for i in picked])
    ll = np.concatenate([r for i in picked for p in zones[i]["polygons"] for r in p])
    assert len(xy) == len(ll) > 50_000
    assert np.hypot(xy[:, 0] - 984_250.0, xy[:, 1]).min() > 100_000  # > 30 km from the false origin
    # polygons regroup the rings but keep their vertices: compare as sorted sets of points
    key = np.lexsort(ll.T[::-1])
    ref = np.column_stack(to_lonlat(xy[:, 0], xy[:, 1]))
    np.testing.assert_allclose(ll[key], ref[np.lexsort(ref.T[::-1])], rtol=0, atol=1e-9)  # 0.1 mm
    # and WGS84 (the networks' lon/lat) to about a metre, whichever NAD83 -> WGS84 step PROJ has
    with warnings.catch_warnings():  # PROJ warns when its best NAD83 -> WGS84 grid is not installed
        warnings.simplefilter("ignore")
        wgs = Transformer.from_crs("EPSG:2263", "EPSG:4326", always_xy=True).transform(xy[:, 0], xy[:, 1])
    wgs = np.column_stack(wgs)
    assert np.abs(wgs[np.lexsort(wgs.T[::-1])] - ll[key]).max() < 2e-5


@pytest.mark.slow
def test_manhattan_nodes_fall_in_manhattan_zones_and_the_cache_is_exact(zones, shared_data, tmp_path):
    net = load_network(require(shared_data, "network/manhattan_wallar"), "wallar")
    manhattan = [p for z in zones if z["borough"] == "Manhattan" for p in z["polygons"]]
    in_man = points_in_polygons(net.lon, net.lat, manhattan)
    assert in_man.mean() > 0.99  # the projection is right to a few metres
    x, y = net.projected()
    labels = zone_partition(net.lon, net.lat, zones, x, y)
    assert labels.min() == 0 and np.unique(labels).size == labels.max() + 1
    orc = make_oracle(net, "cache", cache=tmp_path, min_len=2, jobs=1, zones=require(shared_data,
                                                                                   "zones/taxi_zones.zip"))
    assert orc.info["partitions"] == labels.max() + 1
    ref = build_oracle(net, cache=tmp_path).time_to
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, net.n_nodes, 20_000), rng.integers(0, net.n_nodes, 20_000)
    np.testing.assert_allclose(orc.travel_time(a, b), ref[b, a], rtol=1e-5, atol=1e-3)
