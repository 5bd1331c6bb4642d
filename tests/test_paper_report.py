"""The paper report (a suite with ``report = "paper"``): Markdown, HTML and JSON from the same cells,
the readings' distances, the gaps over the bars with their causes, every paper item's status."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from starsplus.analysis.experiments import run_experiment
from starsplus.analysis.paper.readings import by_reading, column_distance, distance
from starsplus.analysis.paper.report import items

SCENARIO = """
name = "tiny"
seed = 3
[network]
format = "synthetic"
n_avenues = 6
n_streets = 10
[demand]
format = "synthetic"
n_requests = 500
duration_s = 1800
[fleet]
size = 15
"""
GRIDS = {
    "strat.toml": """name = "strat"\nbase = "tiny.toml"\nsection = "strategies"\npaper = "strategies"
columns = ["service_rate_pct", "t_wait_s", "t_total_s", "t_extra_s", "vmt_mi", "t_exe_s"]\nseeds = [1, 2]
description = "The strategies."\n[axes]\n"dispatch.strategy" = ["stars+", "wstars+"]\n""",
    "reb.toml": """name = "reb"\nbase = "tiny.toml"\nsection = "rebalancing"\npaper = "rebalancing"
columns = ["service_rate_pct", "vmt_mi"]\n[axes]\n"rebalance.strategy" = ["none", "stars+"]\n""",
    "read.toml": """name = "read"\nbase = "tiny.toml"\nsection = "readings"\npaper = "strategies"
reading = "dispatch.insertion"\ncolumns = ["service_rate_pct", "t_wait_s"]\ndescription = "A quoted sentence."
[set]\n"dispatch.strategy" = "stars+"\n[axes]\n"dispatch.insertion" = ["two-stage", "joint"]\n""",
    "strand.toml": """name = "strand"\nbase = "tiny.toml"\nsection = "stranding"\ncolumns = ["service_rate_pct"]
[axes]\nvariant = [{ value = "none", set = { "rebalance.strategy" = "none" } }, { value = "stars+" }]\n""",
    "city.toml": """name = "nyc"\nbase = "tiny.toml"\nsection = "cityscale"\npaper = "nyc"\ntitle = "The city"
fleet_use = true\nreport_figures = ["service_rate_pct"]\ncolumns = ["service_rate_pct", "t_wait_s", "w_pick_m"]\n[axes]\n"constraints.max_walk_m" = [0]
"fleet.size" = [1000, 2000]\n""",
    "suite.toml": """name = "mini"\nreport = "paper"\nsuite = ["strat.toml", "reb.toml", "read.toml", "strand.toml", "city.toml"]
description = "A tiny suite."\n""",
}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("suite")
    (tmp / "tiny.toml").write_text(SCENARIO)
    for name, text in GRIDS.items():
        (tmp / name).write_text(text)
    md = run_experiment(str(tmp / "suite.toml"), tmp / "out", jobs=2, say=lambda _m: None)
    return tmp / "out", md


@pytest.mark.slow
def test_the_report_has_every_section_in_three_forms(report):
    out, md = report
    assert md == out / "mini.md"
    text = md.read_text()
    for heading in ("## The strategy table", "## The rebalancing table", "## Readings of the paper",
                    "### read: `dispatch.insertion`", "## No rebalancing: what strands the fleet",
                    "## The city", "### nyc: fleet use and service by hour of the day",
                    "## Differences over the bars", "## Every table and figure of the paper"):
        assert heading in text, heading
    assert "A quoted sentence." in text and "ours (2 seeds)" in text
    page = (out / "mini.html").read_text()
    assert page.startswith("<!doctype html>") and "data:image/png;base64," in page  # the figure, embedded
    twin = json.loads((out / "mini.json").read_text())
    assert twin["made"]["machine"]["cores"] >= 1 and twin["made"]["seeds"] == [1, 2, 3]
    assert set(twin["members"]) == {"strat", "reb", "read", "strand", "nyc"}
    # the city-scale member: the paper's NYC rows beside ours, its fleet sizes not run named by mode
    assert "/ 21.74" in text and "nyc_served_by_hour.png" in text and "nyc_service_rate_pct.png" in text
    status = {it["id"]: it["status"] for it in twin["items"]}
    assert "not run: RP 3,000 vehicles" in status["table:fiveboroughs-RP"]
    assert status["table:fiveboroughs-RPMP"] == "not run"  # no RPMP cell at all
    rows = twin["members"]["strat"]["rows"]
    assert [r["n_seeds"] for r in rows] == [2, 2]
    for r in rows:  # each row is the mean of its own cells' metrics.json
        vals = [json.loads((out / "strat" / "cells" / c / "metrics.json").read_text())["service_rate_pct"]
                for c in r["cells"]]
        assert r["service_rate_pct"] == pytest.approx(sum(vals) / len(vals))
        assert r["service_rate_pct min"] == min(vals) and r["service_rate_pct max"] == max(vals)
    from starsplus.config import DispatchConfig

    assert twin["members"]["read"]["readings"]["default"] == DispatchConfig.model_fields["insertion"].default
    assert len(twin["members"]["strand"]["stranding"]) == 2
    ids = [it["id"] for it in twin["items"]]
    assert ids == [it["id"] for it in items()["item"]] and "table:STARS vs PNAS" in ids
    for g in twin["gaps"]:  # every gap is over its bar and listed in the Markdown
        assert abs(g["difference"]) > (2.0 if g["column"] == "service_rate_pct" else 15.0)
        assert f"| {g['table']} | {g['mode']} | {g['row']} | {g['column']} |" in text


def test_distance_is_scaled_by_the_bars():
    assert column_distance("service_rate_pct", 63.0, 66.0) == pytest.approx(1.0)
    assert column_distance("t_total_s", 400.0, 430.0) == pytest.approx(2.0)
    assert column_distance("vmt_mi", 220.0, 200.0) == pytest.approx(1.0)  # 10 % of the paper's value
    rows = [{"r": "a", "service_rate_pct": 63.0, "service_rate_pct (paper)": 66.0, "t_exe_s": 9.0,
             "t_exe_s (paper)": 1.0},
            {"r": "b", "service_rate_pct": 66.0, "service_rate_pct (paper)": 66.0, "t_wait_s": None,
             "t_wait_s (paper)": 200.0}]
    d = distance(rows, ["service_rate_pct", "t_exe_s", "t_wait_s"])
    assert d["values"] == 2 and d["distance"] == pytest.approx(0.5)  # timings and missing values left out
    assert d["service_mae_pts"] == pytest.approx(1.5) and d["delay_mae_s"] is None
    best = [x["reading"] for x in by_reading(rows, "r", ["service_rate_pct"]) if x["best"]]
    assert best == ["b"]


def test_every_paper_item_has_a_status_and_a_reason():
    for it in items()["item"]:
        assert it["status"] in ("reproduced", "partly", "not", "method", "computed"), it["id"]
        assert it["why"] and it["where"] and it["kind"] in ("table", "figure")
    for g in items()["gap"]:
        assert g["table"] in ("strategies", "rebalancing", "nyc") and g["mode"] in ("RP", "RPMP") and g["cause"]
        assert g.get("explained", "yes") in ("yes", "partly", "no")


def test_every_member_of_the_paper_suite_names_a_section_of_the_report():
    from starsplus.analysis.grid import _suite_member, load_grid
    from starsplus.analysis.paper.report import SECTIONS

    suite, folder = load_grid("paper")
    for ref in suite["suite"]:
        grid, _ = load_grid(_suite_member(ref, folder))
        assert grid.get("section") in SECTIONS, grid["name"]


@pytest.mark.slow
def test_kept_cells_restore_and_give_the_same_report(report, tmp_path):
    """The cells' summaries (docs/paper/cells) stand for the run folders: restored into an empty
    folder they count as done (nothing runs again) and the report's twin is the same."""
    from starsplus.analysis.paper.keep import archive_cells, restore_cells

    out, _ = report
    suite = str(out.parent / "suite.toml")
    kept = tmp_path / "kept"
    n = archive_cells(suite, out, kept)
    assert n == len(list(out.glob("*/cells/*/metrics.json"))) and archive_cells(suite, out, kept) == 0
    assert not list(kept.rglob("*.parquet")) and list(kept.rglob("stranding.json"))
    assert len(list(kept.glob("nyc/*/cityscale.json"))) == 2  # the city-scale member's fleet use
    again = tmp_path / "again"
    assert restore_cells(suite, kept, again) == n
    said: list[str] = []
    run_experiment(suite, again, jobs=1, say=said.append, run=False)
    assert not any("  done:" in s for s in said)  # nothing ran
    a, b = (json.loads((d / "mini.json").read_text()) for d in (out, again))
    for twin in (a, b):
        twin.pop("made")
    assert a == b
