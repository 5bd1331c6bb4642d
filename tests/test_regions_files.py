"""Regions from any polygon file: shapefiles (.shp, zipped), GeoJSON in a named CRS, name fields, merging."""

from __future__ import annotations

import gzip
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import shapefile
from conftest import require
from pyproj import CRS, Transformer

from starsplus.errors import StarsError
from starsplus.inputs.clip import (
    clip_network,
    polygon_file_parts,
    read_named_polygons,
    read_polygons,
)
from starsplus.inputs.polygons import points_in_polygons
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.inputs.zones import read_taxi_zones
from starsplus.rundir.metrics import OUTSIDE, region_of

# --- Aguascalientes, Mexico (UTM zone 13N, EPSG:32613): two squares, one with a hole and an island in it


def box(lon0: float, lon1: float, lat0: float, lat1: float, clockwise: bool = True) -> np.ndarray:
    ring = np.array([[lon0, lat0], [lon1, lat0], [lon1, lat1], [lon0, lat1], [lon0, lat0]])  # counter-clockwise
    return ring[::-1] if clockwise else ring


CENTRO = box(-102.28, -102.27, 21.86, 21.88)
HOLE = box(-102.278, -102.272, 21.865, 21.875, clockwise=False)  # a shapefile's holes run counter-clockwise
ISLAND = box(-102.276, -102.274, 21.868, 21.872)  # inside the hole: a feature of its own, also "Centro"
ORIENTE = box(-102.27, -102.26, 21.86, 21.88)
RECORDS = [("Centro", 1, [CENTRO, HOLE]), ("Jesús María", 2, [ORIENTE]), ("Centro", 3, [ISLAND])]
# a point in each place: Centro, its hole, the island in the hole, Jesús María, outside both (east)
LON = np.array([-102.279, -102.2735, -102.275, -102.265, -102.25])
LAT = np.array([21.87, 21.87, 21.87, 21.87, 21.87])
WHERE = ["Centro", OUTSIDE, "Centro", "Jesús María", OUTSIDE]

UTM13 = "EPSG:32613"
TO_UTM = Transformer.from_crs("EPSG:4326", UTM13, always_xy=True)


def utm(ring: np.ndarray) -> np.ndarray:
    return np.column_stack(TO_UTM.transform(ring[:, 0], ring[:, 1]))


def write_shapefile(folder: Path, prj: str | None = CRS.from_user_input(UTM13).to_wkt("WKT1_ESRI"),
                    project: bool = True) -> Path:
    """``folder/ags.shp`` with its .shx, .dbf and (unless None) .prj: fields NAME (text) and CVE (a code)."""
    folder.mkdir(parents=True, exist_ok=True)
    base = folder / "ags"
    w = shapefile.Writer(str(base), shapeType=shapefile.POLYGON)
    w.field("NAME", "C", 40)
    w.field("CVE", "N", 4, 0)
    for name, code, rings in RECORDS:
        w.poly([(utm(r) if project else r).tolist() for r in rings])
        w.record(name, code)
    w.close()
    if prj is not None:
        (folder / "ags.prj").write_text(prj)
    return base.with_suffix(".shp")


def zip_of(shp: Path, out: Path) -> Path:
    with zipfile.ZipFile(out, "w") as z:
        for part in sorted(shp.parent.glob("ags.*")):
            z.write(part, f"ags/{part.name}")
    return out


def write_geojson(path: Path, crs: dict | None, project: bool = True) -> Path:
    """The same places as GeoJSON (RFC 7946 ring order: outer counter-clockwise), in UTM 13N or lon/lat."""
    def rings(rs):
        return [(utm(r) if project else r)[::-1].tolist() for r in rs]

    features = [{"type": "Feature", "properties": {"name": "Centro", "cve": 1},
                 "geometry": {"type": "MultiPolygon", "coordinates": [rings([CENTRO, HOLE]), rings([ISLAND])]}},
                {"type": "Feature", "properties": {"name": "Jesús María", "cve": 2},
                 "geometry": {"type": "Polygon", "coordinates": rings([ORIENTE])}}]
    data = {"type": "FeatureCollection", "features": features, **({"crs": crs} if crs else {})}
    text = json.dumps(data)
    if path.suffix == ".gz":
        with gzip.open(path, "wt", encoding="utf-8") as fh:
            fh.write(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def assert_aguascalientes(named: dict) -> None:
    assert list(named) == ["Centro", "Jesús María"]  # the two "Centro" features are one region
    assert len(named["Centro"]) == 2 and [len(p) for p in named["Centro"]] == [2, 1]
    assert region_of(LON, LAT, named).tolist() == WHERE
    # the corners came back to lon/lat (UTM there and back: well under a micro-degree)
    corners = np.concatenate([r for p in named["Centro"] for r in p])
    expected = np.concatenate([CENTRO, HOLE, ISLAND])
    assert np.abs(np.sort(corners, axis=0) - np.sort(expected, axis=0)).max() < 1e-8


def test_a_projected_shapefile_reads_as_lon_lat(tmp_path):
    shp = write_shapefile(tmp_path / "shp")
    assert_aguascalientes(read_named_polygons(shp))  # NAME (upper case) is the default name field
    assert_aguascalientes(read_named_polygons(zip_of(shp, tmp_path / "ags.zip")))
    by_code = read_named_polygons(shp, name_field="cve")  # any case
    assert list(by_code) == ["1", "2", "3"]
    assert region_of(LON, LAT, by_code).tolist() == ["1", OUTSIDE, "3", "2", OUTSIDE]
    assert [p.name for p in polygon_file_parts(shp)] == ["ags.shp", "ags.dbf", "ags.prj", "ags.shx"]
    # clipping picks by name, case-insensitively; both "Centro" features
    assert len(read_polygons(shp, ["centro"])) == 2 and len(read_polygons(shp)) == 3
    assert len(read_polygons(shp, ["2"], name_field="CVE")) == 1
    with pytest.raises(StarsError, match=r"no feature named \['norte'\].*fields: NAME, CVE"):
        read_polygons(shp, ["Centro", "Norte"])


def test_a_shapefile_without_prj(tmp_path):
    shp = write_shapefile(tmp_path / "projected", prj=None)
    with pytest.raises(StarsError, match=r"ags\.shp: the coordinates look projected, not lon/lat degrees "
                                         r"\(x 7\d\d,\d\d\d to .*names no coordinate system: put the shapefile's \.prj"):
        read_named_polygons(shp)
    with pytest.raises(StarsError, match=r"ags\.zip: the coordinates look projected.*\.prj"):
        read_named_polygons(zip_of(shp, tmp_path / "ags.zip"))
    # lon/lat coordinates need no .prj
    assert_aguascalientes(read_named_polygons(write_shapefile(tmp_path / "lonlat", prj=None, project=False)))
    # the taxi zones still need theirs
    with pytest.raises(StarsError, match=r"no ags\.prj beside the \.shp"):
        read_taxi_zones(tmp_path / "lonlat" / "ags.shp")


def test_shapefile_errors_name_the_file_and_the_fields(tmp_path):
    shp = write_shapefile(tmp_path / "shp")
    with pytest.raises(StarsError, match=r"ags\.shp: feature 0 has no 'zona' property.*fields: NAME, CVE"):
        read_named_polygons(shp, name_field="zona")
    (tmp_path / "shp" / "ags.dbf").unlink()
    with pytest.raises(StarsError, match=r"ags\.shp: no ags\.dbf beside the \.shp"):
        read_named_polygons(shp)
    (tmp_path / "shp" / "ags.shp").unlink()
    with pytest.raises(StarsError, match="does not exist"):
        read_named_polygons(shp)
    # no field that names regions by default: the error lists the fields there are
    w = shapefile.Writer(str(tmp_path / "codes"), shapeType=shapefile.POLYGON)
    w.field("CVEGEO", "C", 10)
    w.poly([CENTRO.tolist()])
    w.record("01001")
    w.close()
    with pytest.raises(StarsError, match=r"codes\.shp: no property names every feature.*fields: CVEGEO.*name_field"):
        read_named_polygons(tmp_path / "codes.shp")
    assert list(read_named_polygons(tmp_path / "codes.shp", "CVEGEO")) == ["01001"]
    w = shapefile.Writer(str(tmp_path / "points"), shapeType=shapefile.POINT)
    w.field("name", "C", 10)
    w.point(-102.27, 21.87)
    w.record("x")
    w.close()
    with pytest.raises(StarsError, match=r"points\.shp: shape type POINT is not a polygon"):
        read_named_polygons(tmp_path / "points.shp")


@pytest.mark.parametrize("crs", [{"type": "name", "properties": {"name": "EPSG:32613"}},
                                 {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32613"}},
                                 {"type": "EPSG", "properties": {"code": 32613}}])
def test_a_geojson_in_utm_with_a_crs_member(tmp_path, crs):
    assert_aguascalientes(read_named_polygons(write_geojson(tmp_path / "ags.geojson", crs)))
    assert_aguascalientes(read_named_polygons(write_geojson(tmp_path / "ags.geojson.gz", crs)))


def test_geojson_coordinate_systems_and_their_errors(tmp_path):
    # lon/lat, with or without a crs naming it
    assert_aguascalientes(read_named_polygons(write_geojson(tmp_path / "plain.geojson", None, project=False)))
    crs84 = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}
    assert_aguascalientes(read_named_polygons(write_geojson(tmp_path / "crs84.json", crs84, project=False)))
    with pytest.raises(StarsError, match=r"utm\.geojson: the coordinates look projected.*add a \"crs\" member "
                                         r"naming its EPSG code.*ogr2ogr"):
        read_named_polygons(write_geojson(tmp_path / "utm.geojson", None))
    bad = {"type": "name", "properties": {"name": "EPSG:99999999"}}
    with pytest.raises(StarsError, match=r"bad\.geojson: the crs member is not a coordinate system pyproj reads"):
        read_named_polygons(write_geojson(tmp_path / "bad.geojson", bad))
    link = {"type": "link", "properties": {"href": "http://example.com/crs"}}
    with pytest.raises(StarsError, match=r"link\.geojson: the crs member .* does not name a coordinate system"):
        read_named_polygons(write_geojson(tmp_path / "link.geojson", link))
    assert list(read_named_polygons(write_geojson(tmp_path / "a.geojson", None, project=False), "cve")) == ["1", "2"]


# --- the shared NYC files ----------------------------------------------------------------------

LANDMARKS = {"Central Park": (-73.9665, 40.7812), "JFK Airport": (-73.7781, 40.6413),
             "Newark Airport": (-74.1745, 40.6895), "Freshkills Park": (-74.1860, 40.5766),
             "Pelham Bay Park": (-73.8080, 40.8650)}


@pytest.mark.slow
@pytest.mark.realdata
def test_taxi_zones_as_regions_by_borough_and_by_zone(shared_data):
    path = require(shared_data, "zones/taxi_zones.zip")
    zones = read_taxi_zones(path)
    by_borough = read_named_polygons(path)  # borough comes before zone among the default fields
    assert list(by_borough) == ["EWR", "Queens", "Bronx", "Manhattan", "Staten Island", "Brooklyn"]
    assert read_named_polygons(path, "borough").keys() == by_borough.keys()
    assert sum(len(p) for p in by_borough.values()) == sum(len(z["polygons"]) for z in zones)
    lon, lat = np.array(list(LANDMARKS.values())).T
    assert region_of(lon, lat, by_borough).tolist() == ["Manhattan", "Queens", "EWR", "Staten Island", "Bronx"]
    by_zone = read_named_polygons(path, "zone")
    # 263 records, 260 names: Governor's Island/Ellis Island/Liberty Island thrice, Corona twice
    assert len(by_zone) == len({z["zone"] for z in zones}) == 260
    assert len(by_zone["Corona"]) == sum(len(z["polygons"]) for z in zones if z["zone"] == "Corona")
    assert region_of(lon, lat, by_zone).tolist() == list(LANDMARKS)
    # the same shapefile reader as the taxi zones: the same vertices
    np.testing.assert_array_equal(by_zone["Newark Airport"][0][0], zones[0]["polygons"][0][0])
    assert len(read_named_polygons(path, "OBJECTID")) == 263  # (LocationID repeats 56 and 103: 260)


@pytest.mark.slow
@pytest.mark.realdata
def test_nyc_borough_geojson_by_its_fields(shared_data):
    path = require(shared_data, "boundaries/borough.geojson.gz")
    assert list(read_named_polygons(path)) == ["Manhattan", "Bronx", "Brooklyn", "Queens", "Staten Island"]
    upper = read_named_polygons(path, "borough")
    assert list(upper) == ["MANHATTAN", "BRONX", "BROOKLYN", "QUEENS", "STATEN ISLAND"]
    assert list(read_named_polygons(path, "borough_code")) == ["1", "2", "3", "4", "5"]
    lon, lat = np.array(list(LANDMARKS.values())).T
    assert region_of(lon, lat, upper).tolist() == ["MANHATTAN", "QUEENS", OUTSIDE, "STATEN ISLAND", "BRONX"]


# --- the synthetic city: clipping and reports with regions from a zipped UTM shapefile, no NYC data


def synthetic_halves(tmp_path: Path) -> Path:
    """A zipped shapefile in UTM 18N (EPSG:32618) of two rectangles over the synthetic city, split at
    its middle longitude: "West" and "East"."""
    net = manhattan_grid()
    lo_lon, hi_lon, mid = net.lon.min() - 0.01, net.lon.max() + 0.01, float(np.median(net.lon))
    lo_lat, hi_lat = net.lat.min() - 0.01, net.lat.max() + 0.01
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32618", always_xy=True)
    folder = tmp_path / "halves"
    folder.mkdir()
    w = shapefile.Writer(str(folder / "halves"), shapeType=shapefile.POLYGON)
    w.field("region", "C", 10)
    for name, (a, b) in (("West", (lo_lon, mid)), ("East", (mid, hi_lon))):
        ring = box(a, b, lo_lat, hi_lat)
        w.poly([np.column_stack(to_utm.transform(ring[:, 0], ring[:, 1])).tolist()])
        w.record(name)
    w.close()
    (folder / "halves.prj").write_text(CRS.from_epsg(32618).to_wkt("WKT1_ESRI"))
    out = tmp_path / "halves.zip"
    with zipfile.ZipFile(out, "w") as z:
        for part in folder.iterdir():
            z.write(part, part.name)
    return out


def test_clip_the_synthetic_city_to_a_shapefile_region(tmp_path):
    net = manhattan_grid()
    regions = synthetic_halves(tmp_path)
    west = clip_network(net, read_polygons(regions, ["west"]))
    assert 0 < west.n_nodes < net.n_nodes
    assert points_in_polygons(west.lon, west.lat, read_named_polygons(regions)["West"]).all()


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory) -> Path:
    from starsplus.config import load_config
    from starsplus.run.scenario import run_scenario

    cfg, base = load_config(None, ["demand.n_requests=300", "fleet.size=15", "demand.duration_s=900"])
    _, out = run_scenario(cfg, base, tmp_path_factory.mktemp("synthetic") / "run")
    return out


@pytest.mark.slow
def test_report_of_a_synthetic_run_by_region_without_nyc_data(synthetic_run, tmp_path, monkeypatch):
    from starsplus.analysis.report.html import write_comparison, write_report

    monkeypatch.setenv("STARSPLUS_DATA", str(tmp_path / "no-data"))  # an empty data folder: no NYC file
    (tmp_path / "no-data").mkdir()
    regions = synthetic_halves(tmp_path)
    page = write_report(synthetic_run, tmp_path / "r.html", regions=regions).read_text()
    assert "By region of origin" in page and ">West<" in page and ">East<" in page
    page = write_report(synthetic_run, tmp_path / "field.html", regions=regions, region_field="REGION").read_text()
    assert ">West<" in page
    plain = write_report(synthetic_run, tmp_path / "plain.html").read_text()
    assert "By region of origin" not in plain and "<h2>Metrics</h2>" in plain
    page = write_comparison([synthetic_run, synthetic_run], tmp_path / "c.html", regions=regions).read_text()
    assert "By region of origin" in page and ">East<" in page
    with pytest.raises(StarsError, match=r"halves\.zip: feature 0 has no 'zone' property.*fields: region"):
        write_report(synthetic_run, tmp_path / "bad.html", regions=regions, region_field="zone")


def test_a_grid_names_its_regions_file_and_field_as_strings(tmp_path):
    from starsplus.analysis.experiments import load_grid

    (tmp_path / "g.toml").write_text('name = "g"\nbase = "default"\nregions = "r.zip"\nregion_field = 3\n'
                                     '[axes]\n"fleet.size" = [8]\n')
    with pytest.raises(StarsError, match=r"g\.toml: 'region_field' must be a string"):
        load_grid(str(tmp_path / "g.toml"))
