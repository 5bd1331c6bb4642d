"""The built-in ``synthetic`` grid: an experiment on the synthetic city that needs no data files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from starsplus.analysis.experiments import (
    builtin_grids,
    cells_of,
    load_grid,
    tabulate_regions,
)

AXES = ["fleet.size", "constraints.max_walk_m"]


def test_the_grid_is_built_in_and_small():
    assert "synthetic" in builtin_grids()
    grid, _ = load_grid("synthetic")
    assert grid["base"] == "default" and "regions" not in grid  # the synthetic city: no data at all
    assert list(grid["axes"]) == AXES and len(cells_of(grid)) == 4


@pytest.fixture(scope="module")
def finished(tmp_path_factory, module_cache) -> tuple[object, Path]:
    """The grid run once into a fresh folder, with STARSPLUS_DATA an empty folder: no data reachable."""
    from starsplus.api import experiment

    empty = tmp_path_factory.mktemp("no-data")
    out = tmp_path_factory.mktemp("synthetic") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STARSPLUS_DATA", str(empty))
        table = experiment("synthetic", out, jobs=1, log=None)
    return table, out


@pytest.mark.slow
def test_the_grid_runs_without_data_and_tabulates(finished):
    table, out = finished
    assert len(table) == 4
    assert sorted(zip(table["fleet.size"], table["constraints.max_walk_m"])) == [(20, 0), (20, 200), (40, 0),
                                                                                (40, 200)]
    rates = table["service_rate_pct"].tolist()
    assert all(math.isfinite(r) and 0 < r <= 100 for r in rates)
    for _, row in table.iterrows():  # the table holds each cell's own metrics
        m = json.loads((out / "cells" / row.name / "metrics.json").read_text())
        assert row["service_rate_pct"] == pytest.approx(m["service_rate_pct"])
        assert m["n_requests"] == 800
    by = table.set_index(AXES)["service_rate_pct"]
    assert by[(40, 0)] > by[(20, 0)] and by[(40, 200)] > by[(20, 200)]  # more vehicles serve more
    md = (out / "synthetic.md").read_text()
    assert md.count("\n| 20 |") + md.count("\n| 40 |") == 4 and "synthetic demand" in md
    assert (out / "synthetic_service_rate_pct.png").is_file()


@pytest.mark.slow
def test_reports_and_region_tables_of_the_grid(finished, tmp_path):
    from starsplus.analysis.report.html import write_report

    _, out = finished
    grid, _ = load_grid("synthetic")
    cell = out / "cells" / cells_of(grid)[0].key
    page = write_report(cell, tmp_path / "r.html").read_text()
    assert "<h2>Metrics</h2>" in page and "By region of origin" not in page
    # a regions file given afterwards: the grid's cells by region of origin
    west = [[-74.03, 40.72], [-73.99, 40.72], [-73.99, 40.78], [-74.03, 40.78], [-74.03, 40.72]]
    path = tmp_path / "west.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"district": "West"},
         "geometry": {"type": "Polygon", "coordinates": [west]}}]}))
    text = tabulate_regions(grid, cells_of(grid), out, path)
    assert text.count(" West ") == 4
