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
    done = [m for m in said if m.strip().startswith("done:")]  # each with the count so far and the time left
    assert [m.split("(")[-1].split(" runs")[0] for m in done] == ["1/4", "2/4", "3/4", "4/4"], done
    assert all(" left)" in m for m in done[:3]) and done[3].endswith("4/4 runs)")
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


def test_pace_says_the_time_left():
    from starsplus.analysis.experiments import _duration

    assert [_duration(s) for s in (12.4, 600, 7500)] == ["12 s", "10 min", "2 h 05 min"]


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


@pytest.mark.slow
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


def test_suite_of_grids_with_a_variant_axis(tmp_path: Path):
    """A suite runs each grid in its own folder and writes one report; ``variant`` only labels cells."""
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "a.toml").write_text(
        'name = "a"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct"]\npaper = "strategies"\n'
        '[set]\n"dispatch.strategy" = "stars+"\n'
        '[axes]\nvariant = [{ value = "paper" }, { value = "no-rebalancing", set = { "rebalance.strategy" = "none" } }]\n')
    (tmp_path / "b.toml").write_text('name = "b"\nbase = "tiny.toml"\ncolumns = ["vmt_mi"]\n'
                                     '[axes]\n"fleet.size" = [5]\n')
    (tmp_path / "s.toml").write_text('name = "s"\nsuite = ["a.toml", "b.toml"]\ndescription = "two tables"\n')
    grid, _ = load_grid(str(tmp_path / "a.toml"))
    cells = cells_of(grid)
    assert [c.key for c in cells] == ["variant=paper", "variant=no-rebalancing"]
    assert not any(o.startswith("variant=") for c in cells for o in c.overrides)
    assert 'rebalance.strategy="none"' in cells[1].overrides
    report = run_experiment(str(tmp_path / "s.toml"), tmp_path / "out", jobs=1, say=lambda _m: None)
    text = report.read_text()
    assert report == tmp_path / "out" / "s.md"
    assert text.startswith("# s\n") and "two tables" in text and "## a" in text and "## b" in text
    assert (tmp_path / "out" / "a" / "cells" / "variant=paper" / "metrics.json").exists()
    assert (tmp_path / "out" / "b" / "b.md").exists()
    from starsplus.analysis.experiments import experiment_table

    table = experiment_table(str(tmp_path / "s.toml"), tmp_path / "out")
    assert list(table.index) == ["a/variant=paper", "a/variant=no-rebalancing", "b/size=5"]
    assert "service_rate_pct (paper)" in table.columns  # the grid's [set] strategy finds the paper's row


def test_tables_only_tabulate_the_finished_cells(tmp_path: Path):
    """``run=False`` (``--tables-only``) runs nothing and tabulates the cells already finished."""
    from starsplus.analysis.experiments import experiment_table

    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "a.toml").write_text('name = "a"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct"]\n'
                                     '[axes]\n"fleet.size" = [5, 10]\n')
    (tmp_path / "b.toml").write_text('name = "b"\nbase = "tiny.toml"\ncolumns = ["vmt_mi"]\n'
                                     '[axes]\n"fleet.capacity" = [2]\n')
    (tmp_path / "s.toml").write_text('name = "s"\nsuite = ["a.toml", "b.toml"]\n')
    with pytest.raises(StarsError, match="no finished cell"):
        run_experiment(str(tmp_path / "a.toml"), tmp_path / "out" / "a", say=lambda _m: None, run=False)
    run_experiment(str(tmp_path / "a.toml"), tmp_path / "out" / "a", only=["fleet.size=5"], jobs=1,
                   say=lambda _m: None)
    said: list[str] = []
    text = run_experiment(str(tmp_path / "a.toml"), tmp_path / "out" / "a", say=said.append, run=False).read_text()
    assert text.count("\n| ") == 2 and "not run (tables only): size=10" in "\n".join(said)
    assert not (tmp_path / "out" / "a" / "cells" / "size=10").exists()
    report = run_experiment(str(tmp_path / "s.toml"), tmp_path / "out", say=lambda _m: None, run=False).read_text()
    assert "## a" in report and "## b\n\n(no cell run yet)" in report
    table = experiment_table(str(tmp_path / "s.toml"), tmp_path / "out", done_only=True)
    assert list(table.index) == ["a/size=5"]


def test_builtin_paper_suite_loads():
    grid, folder = load_grid("paper")
    for member in grid["suite"]:
        sub, _ = load_grid(member)
        assert cells_of(sub)


def test_only_selects_a_slice_of_the_grid():
    from starsplus.analysis.experiments import grid_cells, select_cells

    grid, _ = load_grid("paper-ablation")
    cells = cells_of(grid)
    rp = select_cells(cells, ["max_walk_m=0"])
    assert len(rp) == len(cells) // 2 and all(c.values["constraints.max_walk_m"] == 0 for c in rp)
    assert [c.key for c in select_cells(cells, ["constraints.max_walk_m=400", "variant=defaults", "seed=43"])] == \
        ["max_walk_m=400__variant=defaults__seed=43"]
    without = select_cells(cells, ["variant!=defaults", "max_walk_m!=400"])
    assert without and all(c.values["variant"] != "defaults" and c.values["constraints.max_walk_m"] == 0
                           for c in without)
    assert len(without) == len(cells) // 2 - len(select_cells(rp, ["variant=defaults"]))
    with pytest.raises(StarsError, match="no axis"):
        select_cells(cells, ["fleet.size=10"])
    with pytest.raises(StarsError, match="no cell matches"):
        grid_cells(grid, ["variant=nothing"])
    # in a suite a member without the axis runs whole
    assert len(grid_cells(grid, ["fleet.size=10"], suite_member=True)) == len(cells)


def test_a_grid_with_seeds_repeats_each_cell_and_tabulates_the_mean_and_range(tmp_path: Path):
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text('name = "s"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct"]\nseeds = [1, 2]\n'
                                        '[axes]\n"rebalance.strategy" = ["none", { value = "stars+", seeds = [5] }]\n')
    grid, _ = load_grid(str(tmp_path / "grid.toml"))
    cells = cells_of(grid)
    assert [c.key for c in cells] == ["strategy=none__seed=1", "strategy=none__seed=2", "strategy=stars+__seed=5"]
    assert cells[1].overrides[-1] == "seed=2" and cells[1].values["seed"] == 2
    table = run_experiment(str(tmp_path / "grid.toml"), tmp_path / "out", jobs=2, say=lambda _m: None)
    runs = {c.key: json.loads((tmp_path / "out" / "cells" / c.key / "metrics.json").read_text())["service_rate_pct"]
            for c in cells}
    assert json.loads((tmp_path / "out" / "cells" / cells[1].key / "run.json").read_text())["config"]["seed"] == 2
    lines = [line for line in table.read_text().splitlines() if line.startswith("| ")]
    assert lines[0].startswith("| strategy | seeds | service_rate_pct |")
    a, b = runs["strategy=none__seed=1"], runs["strategy=none__seed=2"]
    assert a != b  # the seed moves the demand's jitter and the fleet's start
    assert lines[1] == f"| none | 2 | {(a + b) / 2:,.2f} [{min(a, b):,.2f}, {max(a, b):,.2f}] |"
    assert lines[2] == f"| stars+ | 1 | {runs['strategy=stars+__seed=5']:,.2f} |"


def test_a_grid_excludes_combinations():
    grid = {"name": "x", "base": "b", "axes": {"a": [0, 400], "variant": [{"value": "p"}, {"value": "q", "seeds": [1]}]},
            "seeds": [1, 2], "exclude": [{"a": 400, "variant": "q"}]}
    assert [c.key for c in cells_of(grid)] == ["a=0__variant=p__seed=1", "a=0__variant=p__seed=2",
                                               "a=0__variant=q__seed=1", "a=400__variant=p__seed=1",
                                               "a=400__variant=p__seed=2"]


def test_cells_that_are_the_same_run_run_once(tmp_path: Path):
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "a.toml").write_text('name = "a"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct"]\n[axes]\n'
                                     'variant = [{ value = "x", set = { "fleet.size" = 12 } }, '
                                     '{ value = "y", set = { "fleet.size" = 12 } }, { value = "z" }]\n')
    (tmp_path / "b.toml").write_text('name = "b"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct"]\n[axes]\n'
                                     '"fleet.size" = [12, 13]\n')
    (tmp_path / "s.toml").write_text('name = "s"\nsuite = ["a.toml", "b.toml"]\n')
    said: list[str] = []
    run_experiment(str(tmp_path / "s.toml"), tmp_path / "out", jobs=2, say=said.append)
    copied = [line for line in said if "copied" in line]
    assert len(copied) == 2, said  # a's y is a's x; b's size=12 is a's x too
    assert any("variant=y" in line for line in copied) and any("size=12" in line for line in copied)
    x = tmp_path / "out" / "a" / "cells" / "variant=x"
    for twin in (tmp_path / "out" / "a" / "cells" / "variant=y", tmp_path / "out" / "b" / "cells" / "size=12"):
        for f in ("requests.parquet", "stops.parquet", "metrics.json", "run.json"):
            assert (twin / f).read_bytes() == (x / f).read_bytes()
    assert (tmp_path / "out" / "b" / "cells" / "size=13" / "metrics.json").exists()
