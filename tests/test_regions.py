"""Regions: GeoJSON polygons (clipping, boroughs), points in regions, metrics by region of origin."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from starsplus.errors import StarsError
from starsplus.inputs.clip import read_named_polygons, read_polygons
from starsplus.inputs.polygons import points_in_polygons
from starsplus.rundir.metrics import ALL, OUTSIDE, metrics_by_region, region_of

# the synthetic city spans lon -74.013..-73.967, lat 40.732..40.768: a west and an east half
WEST = [[-74.02, 40.72], [-73.99, 40.72], [-73.99, 40.78], [-74.02, 40.78], [-74.02, 40.72]]
EAST = [[-73.99, 40.72], [-73.96, 40.72], [-73.96, 40.78], [-73.99, 40.78], [-73.99, 40.72]]
HOLE = [[-74.01, 40.74], [-74.00, 40.74], [-74.00, 40.75], [-74.01, 40.75], [-74.01, 40.74]]


def geojson(path: Path, features: list[dict]) -> Path:
    text = json.dumps({"type": "FeatureCollection", "features": features})
    if path.suffix == ".gz":
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


def feature(name: str, geometry: dict, **props) -> dict:
    return {"type": "Feature", "properties": {"name": name, **props}, "geometry": geometry}


@pytest.fixture
def halves(tmp_path) -> Path:
    return geojson(tmp_path / "halves.geojson.gz", [
        feature("West", {"type": "Polygon", "coordinates": [WEST, HOLE]}, borough="WEST SIDE"),
        feature("East", {"type": "MultiPolygon", "coordinates": [[EAST]]}),
        feature("A line", {"type": "LineString", "coordinates": WEST}),  # not a polygon: ignored
    ])


def test_named_polygons_and_holes(halves):
    named = read_named_polygons(halves)
    assert list(named) == ["West", "East"]
    lon = np.array([-74.015, -74.005, -73.97, -73.90, np.nan])
    lat = np.array([40.745, 40.745, 40.745, 40.745, 40.745])
    assert points_in_polygons(lon[:4], lat[:4], named["West"]).tolist() == [True, False, False, False]  # the hole is out
    assert region_of(lon, lat, named).tolist() == ["West", OUTSIDE, "East", OUTSIDE, OUTSIDE]
    # picking by name or borough property, case-insensitive
    assert len(read_polygons(halves, ["west side"])) == 1 and len(read_polygons(halves)) == 2
    with pytest.raises(StarsError, match=r"no feature named \['north'\]"):
        read_polygons(halves, ["West", "North"])


def test_bad_polygon_files(tmp_path):
    with pytest.raises(StarsError, match="does not exist"):
        read_named_polygons(tmp_path / "none.geojson")
    (tmp_path / "bad.geojson").write_text("{not json")
    with pytest.raises(StarsError, match="bad.geojson: not a readable GeoJSON"):
        read_named_polygons(tmp_path / "bad.geojson")
    path = geojson(tmp_path / "lines.geojson", [feature("x", {"type": "Point", "coordinates": [0, 0]})])
    with pytest.raises(StarsError, match="no Polygon or MultiPolygon"):
        read_polygons(path)
    (tmp_path / "list.geojson").write_text("[1, 2]")
    with pytest.raises(StarsError, match="list.geojson: expected a GeoJSON object"):
        read_polygons(tmp_path / "list.geojson")
    path = geojson(tmp_path / "empty.geojson", [feature("x", {"type": "Polygon", "coordinates": [[]]})])
    with pytest.raises(StarsError, match="feature 0: bad polygon coordinates"):
        read_named_polygons(path)


def test_overlapping_regions_take_the_first():
    square = [[[np.array([[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]], float)]]]
    regions = {"first": square[0], "second": square[0]}
    assert region_of(np.array([1.0]), np.array([1.0]), regions).tolist() == ["first"]


def test_metrics_by_region_account_for_every_request():
    rq = pd.DataFrame({"status": ["served", "rejected", "served", "served"],
                       "wait_s": [10.0, np.nan, 30.0, 50.0], "extra_s": [1.0, np.nan, 2.0, 3.0],
                       "total_delay_s": [11.0, np.nan, 32.0, 53.0], "walk_pickup_m": [0.0, np.nan, 100.0, 0.0],
                       "walk_dropoff_m": [0.0, np.nan, 0.0, 0.0]})
    t = metrics_by_region(rq, np.array(["B", "B", OUTSIDE, "A"], dtype=object)).set_index("region")
    assert t.index.tolist() == ["A", "B", OUTSIDE, ALL]
    assert t.loc["B", "n_requests"] == 2 and t.loc["B", "service_rate_pct"] == 50.0
    assert t.loc[ALL, "n_requests"] == t.drop(ALL)["n_requests"].sum() == 4
    assert t.loc[ALL, "t_wait_s"] == pytest.approx(30.0) and t.loc[OUTSIDE, "w_pick_m"] == 100.0
    # names that look like the special rows stay regions of their own
    t = metrics_by_region(rq, np.array(["all", "outside", "all", "all"], dtype=object)).set_index("region")
    assert t.loc["all", "n_requests"] == 3 and t.loc[ALL, "n_requests"] == 4


SCENARIO = """
name = "tiny"
seed = 3
[network]
format = "synthetic"
n_avenues = 6
n_streets = 10
[demand]
format = "synthetic"
n_requests = 400
duration_s = 1200
[fleet]
size = 12
"""


@pytest.mark.slow
def test_report_and_experiment_split_by_region(halves, tmp_path):
    from starsplus.analysis.experiments import run_experiment
    from starsplus.analysis.report.html import write_report

    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text(f'name = "g"\nbase = "tiny.toml"\nregions = "{halves}"\n'
                                        '[axes]\n"fleet.size" = [8, 12]\n')
    run_experiment(str(tmp_path / "grid.toml"), tmp_path / "out", jobs=1, say=lambda _: None)
    text = (tmp_path / "out" / "g_by_region.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith(("| 8 ", "| 12 "))]
    assert len(rows) == 2 * 3 and all(" West " in r or " East " in r or f" {ALL} " in r for r in rows)
    # the report of one cell: a table by region of origin
    cell = next((tmp_path / "out" / "cells").iterdir())
    page = write_report(cell, tmp_path / "r.html", regions=halves).read_text()
    assert "By region of origin" in page and ">West<" in page and ">East<" in page
    assert "By region of origin" not in write_report(cell, tmp_path / "plain.html").read_text()  # not clipped


@pytest.mark.realdata
def test_nyc_boroughs(shared_data):
    path = shared_data / "boundaries" / "borough.geojson.gz"
    if not path.exists():
        pytest.skip(f"real data file missing: {path}")
    named = read_named_polygons(path)
    assert sorted(named) == ["Bronx", "Brooklyn", "Manhattan", "Queens", "Staten Island"]
    # Times Square, Prospect Park, JFK, Yankee Stadium, the Staten Island ferry terminal, Hoboken (NJ)
    lon = np.array([-73.9855, -73.9690, -73.7781, -73.9262, -74.0726, -74.0324])
    lat = np.array([40.7580, 40.6602, 40.6413, 40.8296, 40.6437, 40.7440])
    assert region_of(lon, lat, named).tolist() == ["Manhattan", "Brooklyn", "Queens", "Bronx", "Staten Island",
                                                   OUTSIDE]
