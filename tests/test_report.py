"""``starsplus report`` and ``compare``: time series from the stop log, the HTML pages, the CLI, a browser."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from starsplus.analysis.report import series as S
from starsplus.analysis.report.html import METRICS, write_comparison, write_report
from starsplus.cli import app
from starsplus.rundir.read import RunDir, load_runs

# --------------------------------------------------------------------------------------------
# time series on a hand-made stop log


def _stops(rows):
    cols = ["vehicle_id", "seq", "node", "arrival_time", "departure_time", "kind", "request_id", "passengers", "hold_s"]
    return pd.DataFrame(rows, columns=cols)


HAND = _stops([
    # vehicle 0: starts, drives empty to a pickup, holds 20 s for the walker, carries to the dropoff, idles
    (0, 0, 1, 0.0, 10.0, "start", None, 0, 0.0),
    (0, 1, 2, 50.0, 70.0, "pickup", 7, 1, 20.0),
    (0, 2, 3, 130.0, 130.0, "dropoff", 7, -1, 0.0),
    (0, 3, 4, 160.0, np.nan, "idle", None, 0, 0.0),
    # vehicle 1: starts, goes offline from 100 s to 200 s, then stays until the end
    (1, 0, 5, 0.0, 40.0, "start", None, 0, 0.0),
    (1, 1, 6, 100.0, 200.0, "deactivate", None, 0, 0.0),
    (1, 2, 7, 250.0, np.nan, "idle", None, 0, 0.0),
])


def test_state_intervals_follow_the_state_machine():
    iv = S.state_intervals(HAND, horizon_s=300.0)
    v0 = iv[iv["vehicle_id"] == 0]
    got = [(r.t0, r.t1, S.STATES[r.state], r.onboard) for r in v0.itertuples()]
    assert got == [(0.0, 10.0, "For-hire", 0), (10.0, 50.0, "For-hire", 0), (50.0, 70.0, "Transition-hold", 0),
                   (70.0, 130.0, "For-share", 1), (130.0, 160.0, "For-hire", 0), (160.0, 300.0, "For-hire", 0)]
    v1 = iv[iv["vehicle_id"] == 1]
    assert [(r.t0, r.t1, S.STATES[r.state]) for r in v1.itertuples()] == [
        (0.0, 40.0, "For-hire"), (40.0, 100.0, "For-hire"), (100.0, 200.0, "offline"), (200.0, 250.0, "For-hire"),
        (250.0, 300.0, "For-hire")]


def test_fleet_states_and_riders_at_sample_times():
    iv = S.state_intervals(HAND, horizon_s=300.0)
    times = np.array([0.0, 60.0, 100.0, 150.0, 299.0])
    fs = S.fleet_states(iv, times)
    assert fs[list(S.STATES)].sum(axis=1).tolist() == [2, 2, 2, 2, 2]  # every vehicle in exactly one state
    assert fs["Transition-hold"].tolist() == [0, 1, 0, 0, 0]
    assert fs["For-share"].tolist() == [0, 0, 1, 0, 0]
    assert fs["offline"].tolist() == [0, 0, 1, 1, 0]
    assert S.riders_on_board(iv, times).tolist() == [0, 0, 1, 0, 0]


def test_requests_per_period_counts_every_request():
    rq = pd.DataFrame({"request_time": [0.0, 10.0, 899.0, 900.0, 1799.0],
                       "status": ["served", "rejected", "served", "served", "rejected"]})
    per = S.requests_per_period(rq, horizon_s=1800.0, step_s=900.0)
    assert per["requests"].tolist() == [3, 2] and per["served"].tolist() == [2, 1]
    assert per["rejected"].sum() == 2
    assert per["service_rate_pct"].round(3).tolist() == [66.667, 50.0]


# --------------------------------------------------------------------------------------------
# real run directories from the simulator (the synthetic city: RP and RPMP)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    from starsplus.config import load_config
    from starsplus.run.scenario import run_scenario

    base_tmp = tmp_path_factory.mktemp("report")
    out = {}
    for name, walk in (("rp", 0), ("rpmp", 300)):
        cfg, base = load_config(None, ["demand.n_requests=1500", "fleet.size=40", "demand.duration_s=3600",
                                       f"constraints.max_walk_m={walk}"])
        _, out[name] = run_scenario(cfg, base, base_tmp / name)
    return out


def test_states_of_a_simulated_run_cover_the_fleet(runs):
    run = RunDir(runs["rpmp"])
    iv = S.state_intervals(run.stops, run.horizon_s)
    fs = S.fleet_states(iv, S.sample_times(run.horizon_s, 60.0))
    assert (fs[list(S.STATES)].sum(axis=1) == len(run.vehicles)).all()
    assert fs["Transition-hold"].max() >= 1  # riders walk, vehicles hold for them
    # riders on board never exceed the seats, and match the served requests' rides on average
    riders = S.riders_on_board(iv, S.sample_times(run.horizon_s, 60.0))
    assert riders.max() <= run.vehicles["capacity"].sum()
    served = run.requests[run.requests["status"] == "served"]
    ride_s = float(((served["dropoff_time"] - served["pickup_time"]) * served["passengers"]).sum())
    iv_ride = float(((iv["t1"] - iv["t0"]) * iv["onboard"]).sum())
    assert iv_ride == pytest.approx(ride_s, rel=1e-6)


def _images(page: str) -> list[str]:
    return re.findall(r'<img alt="([a-z_]+)" src="data:image/png;base64,', page)


@pytest.mark.slow
def test_report_is_self_contained_and_deterministic(runs, tmp_path):
    path = write_report(runs["rpmp"], tmp_path / "a.html")
    page = path.read_text()
    assert _images(page) == ["distributions", "requests", "fleet_states", "occupancy", "vmt", "map_pickups",
                             "map_walks"]
    assert not re.search(r'(src|href)="(http|//)', page)  # nothing fetched from the web
    for name in _images(page):
        assert (tmp_path / "a_files" / f"{name}.png").stat().st_size > 1000
    metrics = json.loads((runs["rpmp"] / "metrics.json").read_text())
    assert f"{metrics['service_rate_pct']:,.2f}" in page
    again = write_report(runs["rpmp"], tmp_path / "b.html")
    assert again.read_bytes() == path.read_bytes()


@pytest.mark.slow
def test_a_report_replaces_its_chart_folder_whole_or_not_at_all(runs, tmp_path, monkeypatch):
    from starsplus.analysis.report import html as H

    out = tmp_path / "r.html"
    write_report(runs["rpmp"], out)
    folder = tmp_path / "r_files"
    (folder / "stale.png").write_bytes(b"from an earlier version")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    page = out.read_bytes()

    real = H._figure
    calls = []

    def dies_after_two(fig, where, name):  # a report that fails half-way through its charts
        calls.append(name)
        if len(calls) > 2:
            raise OSError(28, "No space left on device")
        return real(fig, where, name)

    monkeypatch.setattr(H, "_figure", dies_after_two)
    with pytest.raises(OSError):
        write_report(runs["rp"], out)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before and out.read_bytes() == page
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html", "r_files"]  # no partial folder left
    monkeypatch.setattr(H, "_figure", real)
    write_report(runs["rp"], out)
    assert "stale.png" not in {p.name for p in folder.iterdir()}  # replaced as one folder, not file by file


def test_rp_report_has_no_walk_maps(runs):
    page = write_report(runs["rp"]).read_text()  # default place: inside the run directory
    assert (runs["rp"] / "report.html").exists()
    assert "map_walks" not in _images(page)


@pytest.mark.slow
def test_comparison_marks_differences(runs, tmp_path):
    path = write_comparison([runs["rp"], runs["rpmp"]], tmp_path / "cmp" / "c.html")
    page = path.read_text()
    assert "constraints.max_walk_m" in page  # the setting that differs
    assert page.count("class='better'") + page.count('class="better"') >= 1
    assert 'class="worse"' in page  # RPMP riders walk: worse walks than RP
    assert "map_walks" in _images(page)
    # labels: the same scenario name twice -> the folder names
    assert [r.label for r in load_runs([runs["rp"], runs["rpmp"]])] == ["rp", "rpmp"]
    assert {k for k, *_ in METRICS} >= {"service_rate_pct", "t_wait_s", "vmt_mi"}


@pytest.mark.slow
def test_cli_report_and_compare(runs, tmp_path):
    cli = CliRunner()
    res = cli.invoke(app, ["report", str(runs["rp"]), "--out", str(tmp_path / "r.html")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "r.html").exists()
    res = cli.invoke(app, ["compare", str(runs["rp"]), str(runs["rpmp"]), "--out", str(tmp_path / "c.html"),
                           "--label", "RP", "--label", "RPMP"])
    assert res.exit_code == 0, res.output
    assert "<b>RP</b>, <b>RPMP</b>" in (tmp_path / "c.html").read_text()


def test_bad_run_directory_is_a_clear_error(runs, tmp_path):
    from starsplus.errors import StarsError

    with pytest.raises(StarsError, match="not a run directory"):
        write_report(tmp_path / "nothing")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "run.json").write_text(json.dumps({"config": {"name": "x"}}))
    with pytest.raises(StarsError, match="metrics.json: file missing"):
        write_report(broken)
    with pytest.raises(StarsError, match="2 labels for 1"):
        load_runs([runs["rp"]], ["a", "b"])


# --------------------------------------------------------------------------------------------
# in a real browser (Debian's headless Chromium)


@pytest.mark.slow
def test_report_renders_in_chromium(runs, tmp_path):
    from starsplus.analysis.report import browser

    if browser.unavailable():
        pytest.skip(browser.unavailable())
    path = write_comparison([runs["rp"], runs["rpmp"]], tmp_path / "c.html")
    with browser.open_page(path) as (page, errors):
        widths = page.evaluate("Array.from(document.images).map(i => i.complete ? i.naturalWidth : 0)")
        assert len(widths) == 7 and min(widths) > 300  # every chart decoded
        assert page.evaluate("document.querySelectorAll('table').length") >= 3
    assert errors == []


# --------------------------------------------------------------------------------------------
# a real Manhattan run


@pytest.mark.slow
@pytest.mark.realdata
def test_report_of_a_real_manhattan_run(shared_data, tmp_path):
    from starsplus.config import load_config
    from starsplus.run.scenario import run_scenario

    cfg, base = load_config("manhattan_sunday",
                            ["demand.start=08:00", "demand.end=08:30", "fleet.size=300",
                             "constraints.max_walk_m=300"])
    _, out = run_scenario(cfg, base, tmp_path / "run")
    page = write_report(out).read_text()
    assert len(_images(page)) == 7
    assert "RPMP (meeting points)" in page and "2013-09-01" in page
