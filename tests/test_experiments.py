"""Experiments: a grid runs in parallel, every cell audited and kept, resumes, tabulates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from starsplus.analysis.experiments import (
    builtin_grids,
    cells_of,
    load_grid,
    run_experiment,
)
from starsplus.errors import StarsError

SCENARIO = """
name = "tiny"
seed = 3
[network]
format = "synthetic"
n_avenues = 6
n_streets = 10
[demand]
format = "synthetic"
n_requests = 600
duration_s = 1800
[fleet]
size = 15
"""


def test_grid_runs_resumes_and_tabulates(tmp_path: Path):
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text('name = "g"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct", "vmt_mi"]\n'
                                        '[axes]\n"rebalance.strategy" = ["none", "stars+"]\n'
                                        '"constraints.max_walk_m" = [0, 200]\n')
    said: list[str] = []
    table = run_experiment(str(tmp_path / "grid.toml"), tmp_path / "out", jobs=2, say=said.append)
    text = table.read_text()
    assert text.count("\n| ") == 5  # header + 4 cells
    assert (tmp_path / "out" / "g_vmt_mi.png").exists()  # one figure per column
    cells = sorted(p.name for p in (tmp_path / "out" / "cells").iterdir())
    assert len(cells) == 4 and all((tmp_path / "out" / "cells" / c / "requests.parquet").exists() for c in cells)
    # every row holds its own cell's metrics.json values (to the table's 2 decimals)
    rows = [[v.strip() for v in line.strip().strip("|").split("|")] for line in text.splitlines() if line.startswith("| ")]
    assert rows[0] == ["strategy", "max_walk_m", "service_rate_pct", "vmt_mi"]
    by_axes = {(r[0], r[1]): [float(v.replace(",", "")) for v in r[2:]] for r in rows[1:]}
    grid, _ = load_grid(str(tmp_path / "grid.toml"))
    assert len(by_axes) == 4 == len(cells_of(grid))
    for cell in cells_of(grid):
        m = json.loads((tmp_path / "out" / "cells" / cell.key / "metrics.json").read_text())
        row = by_axes[(str(cell.values["rebalance.strategy"]), str(cell.values["constraints.max_walk_m"]))]
        assert row == pytest.approx([m["service_rate_pct"], m["vmt_mi"]], abs=0.0051), cell.key
    assert len({tuple(v) for v in by_axes.values()}) > 1  # the cells differ: not one run tabulated four times
    said.clear()
    run_experiment(str(tmp_path / "grid.toml"), tmp_path / "out", jobs=2, say=said.append)
    assert "4 already done" in said[0]  # resumed: nothing ran again


def test_builtin_grids_and_errors(tmp_path: Path):
    grids = builtin_grids()
    assert {"rebalancing", "strategies", "strategies-day", "fleet", "walk", "capacity", "constraints"} <= set(grids)
    grid, _ = load_grid("rebalancing")
    assert len(cells_of(grid)) == 6
    with pytest.raises(StarsError, match="built-in"):
        load_grid("no-such-experiment")
    (tmp_path / "bad.toml").write_text('name = "x"\nbase = "y.toml"\n')
    with pytest.raises(StarsError, match="axes"):
        load_grid(str(tmp_path / "bad.toml"))


def test_grid_on_a_dask_local_cluster(tmp_path: Path):
    distributed = pytest.importorskip("distributed")
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text('name = "d"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct"]\n'
                                        '[axes]\n"fleet.size" = [10, 20]\n')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        table = run_experiment(str(tmp_path / "grid.toml"), tmp_path / "out", cluster=lc.scheduler_address,
                               say=lambda _m: None)
    assert table.read_text().count("\n| ") == 3
    assert (tmp_path / "out" / "d_service_rate_pct.png").stat().st_size > 1000  # the figure (numeric axis)
    assert "Demand (first cell): 600 requests" in table.read_text()


def test_grid_fixed_settings_and_axis_values_with_their_own_settings():
    from starsplus.analysis.experiments import cells_of

    grid = {"name": "g", "base": "x.toml", "set": {"demand.start": "00:00"},
            "axes": {"constraints.max_walk_m": [0, 400],
                     "dispatch.strategy": ["stars+", {"value": "ilp", "set": {"rebalance.strategy": "lp"}}]}}
    cells = cells_of(grid)
    assert [c.key for c in cells] == ["max_walk_m=0__strategy=stars+", "max_walk_m=0__strategy=ilp",
                                      "max_walk_m=400__strategy=stars+", "max_walk_m=400__strategy=ilp"]
    ilp = cells[1]
    assert ilp.values == {"constraints.max_walk_m": 0, "dispatch.strategy": "ilp"}
    assert ilp.overrides == ['demand.start="00:00"', "constraints.max_walk_m=0", 'dispatch.strategy="ilp"',
                             'rebalance.strategy="lp"']
    assert 'rebalance.strategy="lp"' not in cells[0].overrides
