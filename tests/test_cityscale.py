"""City-scale outputs of an experiment (:mod:`starsplus.analysis.cityscale`) on a tiny grid: fleet
use, the demand by region beside the paper's borough table, the paper's split figures."""

from __future__ import annotations

import pandas as pd
import pytest
from test_experiments import SCENARIO
from test_regions import EAST, WEST, feature, geojson

from starsplus.analysis.cityscale import fleet_use
from starsplus.analysis.experiments import run_experiment
from starsplus.analysis.grid import toml_value


@pytest.mark.slow
def test_fleet_use_boroughs_and_split_figures(tmp_path):
    # "Manhattan" the west half, "Queens" the east: the split's names
    regions = geojson(tmp_path / "r.geojson", [feature("Manhattan", {"type": "Polygon", "coordinates": [WEST]}),
                                                feature("Queens", {"type": "Polygon", "coordinates": [EAST]})])
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text(
        f'name = "g"\nbase = "tiny.toml"\nregions = "{regions}"\nregion_groups = {{ "Other boroughs" = ["Queens"] }}\n'
        'fleet_use = true\nborough_table = true\nsplit_figures = ["t_wait_s", "service_rate_pct"]\n'
        '[axes]\nvariant = [{ value = "city" }, { value = "manhattan", set = { "fleet.seed" = 5 } }]\n'
        '"fleet.capacity" = [2, 4]\n"fleet.size" = [8, 12]\n')
    said: list[str] = []
    run_experiment(str(tmp_path / "grid.toml"), tmp_path / "out", jobs=1, say=said.append)
    out = tmp_path / "out"
    for name in ("g_fleet_use.md", "g_served_by_hour.png", "g_boroughs.md", "g_split_t_wait_s.png",
                 "g_split_service_rate_pct.png"):
        assert (out / name).exists() and (out / name).stat().st_size > 100, name
    assert sum("city scale:" in s for s in said) == 5
    # the fleet-use table: every cell, its never-used share from the vehicles' own counts
    cell = out / "cells" / "variant=city__capacity=2__size=8"
    use = fleet_use(cell)
    vehicles = pd.read_parquet(cell / "vehicles.parquet")
    assert use["vehicles"] == 8 and use["never_used_pct"] == 100.0 * (vehicles["served_requests"] == 0).mean()
    hours = [h for h in use["served_by_hour_pct"] if h is not None]
    assert hours and all(0 <= h <= 100 for h in hours)
    table = (out / "g_fleet_use.md").read_text()
    assert table.count("\n| city |") + table.count("\n| manhattan |") == 8
    # the demand by region beside the paper's table (2015-09-07): its Manhattan row and ours
    boroughs = (out / "g_boroughs.md").read_text()
    assert "| Manhattan |" in boroughs and "246,029" in boroughs and "| all |" in boroughs
    # kept as summaries (analysis.paper.keep), the run directories' tables gone: the same outputs
    import json
    import shutil

    from starsplus.analysis.cityscale import KEPT, city_summary
    from starsplus.analysis.grid import grid_cells, load_grid
    from starsplus.inputs.clip import read_named_polygons

    grid, _ = load_grid(str(tmp_path / "grid.toml"))
    before = {n: (out / n).read_text() for n in ("g_fleet_use.md", "g_boroughs.md", "g_by_region.md")}
    for c in grid_cells(grid):
        d = out / "cells" / c.key
        (d / KEPT).write_text(json.dumps(city_summary(grid, d, read_named_polygons(regions))))
        for f in d.glob("*.parquet"):
            f.unlink()
    shutil.rmtree(out / ".runs")
    run_experiment(str(tmp_path / "grid.toml"), out, jobs=1, say=said.append, run=False)
    assert {n: (out / n).read_text() for n in before} == before


def test_toml_value_writes_tables_inline():
    assert toml_value({"Manhattan": 246029, "Staten Island": 3}) == '{"Manhattan" = 246029, "Staten Island" = 3}'
    assert toml_value([1, "a", {"b": True}]) == '[1, "a", {"b" = true}]'
    assert toml_value(3.5) == "3.5"
