"""The Python API: scenarios and their overrides, ``simulate`` -> ``Result``, ``save`` writes what
``starsplus run`` writes (byte for byte), ``load`` reads it back equal, experiments as DataFrames,
progress that does not draw a bar outside a terminal, the README's example as written, and the
package's built-in scenarios and grids working from an installed wheel outside the repository."""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from starsplus.analysis.experiments import builtin_grids, cells_of, load_grid
from starsplus.api import (
    Result,
    Scenario,
    builtin_scenarios,
    experiment,
    load,
    simulate,
)
from starsplus.config import load_config, scenario_file
from starsplus.errors import StarsError
from starsplus.run import progress

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"fleet.size": 10, "demand.n_requests": 200, "demand.duration_s": 600}
TABLES = ("requests", "stops", "vehicles", "nodes", "edges")
FILES = ["edges.parquet", "metrics.json", "nodes.parquet", "requests.parquet", "run.json", "stops.parquet",
         "vehicles.parquet"]


@pytest.fixture(scope="module", autouse=True)
def oracle_cache(tmp_path_factory):
    """Keep the oracle's disk cache out of the home folder (subprocesses inherit it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STARSPLUS_CACHE", str(tmp_path_factory.mktemp("oracle-cache")))
        yield


@pytest.fixture(scope="module")
def small() -> Result:
    return simulate(Scenario.default(overrides=SMALL), progress=False)


def without_timings(run_json: Path) -> dict:
    info = json.loads(run_json.read_text())
    assert info.pop("timings_s")["total"] > 0
    return info


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "120"}
    return subprocess.run([sys.executable, "-m", "starsplus.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300, check=False)


# ------------------------------------------------------------------------------------------ scenarios


def test_scenarios_overrides_and_builtins(tmp_path):
    default = Scenario.default()
    assert default.config == load_config(None)[0] and default.base == Path.cwd()
    as_dict = Scenario.default(overrides={"fleet.size": 7, "constraints.max_wait_s": 120.5, "name": "x y",
                                          "dispatch.pruning": False, "demand.start": "00:10"})
    as_set = load_config(None, ["fleet.size=7", "constraints.max_wait_s=120.5", "name=x y",
                                "dispatch.pruning=false", 'demand.start="00:10"'])[0]
    assert as_dict.config == as_set  # a mapping and --set strings give the same scenario
    assert Scenario.default(overrides=["fleet.size=7"]).config.fleet.size == 7
    changed = as_dict.with_overrides({"fleet.size": 9})
    assert changed.config.fleet.size == 9 and as_dict.config.fleet.size == 7  # a copy, never in place
    assert changed.config.constraints.max_wait_s == 120.5
    assert Scenario.from_dict(default.config.model_dump(mode="json")).config == default.config
    assert Scenario.from_dict({"network": {"format": "synthetic"}, "demand": {"format": "synthetic"},
                               "fleet": {"size": 5}}).config.fleet.size == 5

    assert {"default", "manhattan_sunday", "nyc_dimacs", "dimacs_ny"} <= set(builtin_scenarios())
    assert Scenario.builtin("default").config == default.config
    manhattan = Scenario.builtin("manhattan_sunday", {"fleet.size": 300}, data_dir=tmp_path)
    assert manhattan.config.network.format == "wallar" and manhattan.config.fleet.size == 300
    assert manhattan.config.data_dir == str(tmp_path)  # what --data-dir does
    assert Scenario.load("manhattan_sunday").config == Scenario.builtin("manhattan_sunday").config
    path = tmp_path / "mine.toml"
    path.write_text(builtin_scenarios()["default"].read_text())
    mine = Scenario.from_toml(path, {"fleet.capacity": 2})
    assert mine.config.fleet.capacity == 2 and mine.base == tmp_path.resolve()
    assert Scenario.load(path).config == default.config  # a path, as `starsplus run PATH`


def test_scenario_errors_name_the_key_or_the_choices():
    with pytest.raises(StarsError, match=r"default scenario: fleet\.sise: unknown key"):
        Scenario.default(overrides={"fleet.sise": 3})
    with pytest.raises(StarsError, match=r"fleet\.size.*'many'"):
        Scenario.default().with_overrides({"fleet.size": "many"})
    with pytest.raises(StarsError, match="built-in ones: .*manhattan_sunday"):
        Scenario.builtin("no_such_city")
    with pytest.raises(StarsError, match="config file not found .*manhattan_sunday"):
        Scenario.load("no_such_city")
    with pytest.raises(StarsError, match="is not a section"):
        Scenario.default(overrides={"name.x": 1})


def test_builtin_grids_name_builtin_scenarios():
    for name in builtin_grids():
        grid, folder = load_grid(name)
        if "suite" in grid:  # a suite names grids, each checked here on its own
            assert all(member in builtin_grids() for member in grid["suite"]), name
            continue
        base = scenario_file(grid["base"], base=folder)
        assert base in builtin_scenarios().values(), (name, grid["base"])
        cfg, _ = load_config(base, cells_of(grid)[0].overrides)
        assert cfg.name


# --------------------------------------------------------------------------------- simulate and save


@pytest.mark.slow
def test_save_writes_what_the_cli_writes(small, tmp_path):
    r = cli("run", *[x for k, v in SMALL.items() for x in ("--set", f"{k}={v}")], "--out", str(tmp_path / "cli"),
            "--no-progress", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = small.save(tmp_path / "api")
    assert out == tmp_path / "api"
    assert sorted(p.name for p in out.iterdir()) == FILES
    for name in FILES:
        if name != "run.json":
            assert (out / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    assert without_timings(out / "run.json") == without_timings(tmp_path / "cli" / "run.json")
    printed = json.loads(r.stdout)
    assert printed.pop("t_exe_s") >= 0 and printed == small.metrics


def test_load_gives_back_an_equal_result(small, tmp_path):
    out = small.save(tmp_path / "run")
    back = load(out)
    assert back == small
    assert (back != small) is False
    for name in TABLES:
        pd.testing.assert_frame_equal(getattr(back, name), getattr(small, name))
    assert back.metrics == small.metrics and back.config == small.config and back.batches is None
    info = {k: v for k, v in small.run_info.items() if k != "timings_s"}
    assert {k: v for k, v in back.run_info.items() if k != "timings_s"} == info
    assert small.metrics["n_requests"] == len(small.requests) == 200
    assert "served" in repr(small) and str(small.metrics["n_served"]) in repr(small)
    again = back.save(tmp_path / "again")  # a loaded result saves the same files
    for name in FILES:
        if name != "run.json":
            assert (again / name).read_bytes() == (out / name).read_bytes(), name
    other = Result(**{**vars(small), "metrics": {**small.metrics, "n_served": -1}})
    assert other != small


def test_save_defaults_to_the_configs_output_dir(small, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert small.save() == Path.cwd() / small.config.output.dir  # as `starsplus run` without --out
    assert (tmp_path / small.config.output.dir / "requests.parquet").is_file()


def test_load_names_what_is_missing(tmp_path):
    with pytest.raises(StarsError, match="not a run directory"):
        load(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(StarsError, match="run.json"):
        load(tmp_path / "empty")


# ------------------------------------------------------------------------------------------- progress


def test_progress_callable_and_no_bar_off_a_terminal(capsys):
    calls: list[tuple] = []
    result = simulate(Scenario.default(overrides=SMALL), progress=lambda *a: calls.append(a))
    assert calls and calls[-1][0] == calls[-1][1] == 200
    assert all(b[0] >= a[0] for a, b in itertools.pairwise(calls))  # requests done never go back
    capsys.readouterr()
    again = simulate(Scenario.default(overrides=SMALL))  # "auto" off a terminal: nothing for a short run
    assert capsys.readouterr().err == ""
    assert again == result
    with pytest.raises(StarsError, match="progress must be"):
        simulate(Scenario.default(overrides=SMALL), progress="yes")


def test_plain_progress_lines(capsys):
    lines = progress.Lines("simulating", every_s=0.0)
    lines(50, 200, 3720.0)
    lines(200, 200, 7200.0)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "\x1b" not in "".join(err)  # plain text, no terminal codes
    assert err[0].startswith("simulating: 50 / 200 (25%), sim 01:02,") and "req/s" in err[0]
    quiet = progress.Lines("simulating", every_s=3600.0)
    quiet(1, 200, 0.0)
    quiet(200, 200, 10.0)  # nothing printed before: nothing to close either
    assert capsys.readouterr().err == ""


def test_a_bar_on_a_terminal(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr(sys, "stderr", Tty())
    with progress.reporter("auto", "simulating", sim_clock=True) as on_progress:
        assert on_progress is not None and not isinstance(on_progress, progress.Lines)
        on_progress(10, 20, 60.0)
    assert "simulating" in sys.stderr.getvalue()
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    with progress.reporter("auto", "simulating", sim_clock=True) as on_progress:
        assert isinstance(on_progress, progress.Lines)
    with progress.reporter(False, "simulating", sim_clock=True) as on_progress:
        assert on_progress is None


# ----------------------------------------------------------------------------------------- experiments

TINY = """
name = "tiny"
seed = 3
[network]
format = "synthetic"
n_avenues = 6
n_streets = 10
[demand]
format = "synthetic"
n_requests = 300
duration_s = 900
[fleet]
size = 15
"""


@pytest.mark.slow
def test_experiment_returns_its_table(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY)
    grid = tmp_path / "grid.toml"
    grid.write_text('name = "g"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct", "vmt_mi"]\n'
                    '[axes]\n"fleet.size" = [10, 20]\n')
    said: list[str] = []
    table = experiment(grid, tmp_path / "out", jobs=2, overrides={"demand.n_requests": 250}, log=said.append)
    assert list(table.columns) == ["fleet.size", "service_rate_pct", "vmt_mi"]
    assert list(table.index) == ["size=10", "size=20"] and table.index.name == "cell"
    assert table["fleet.size"].tolist() == [10, 20]
    for cell, row in table.iterrows():
        m = json.loads((tmp_path / "out" / "cells" / str(cell) / "metrics.json").read_text())
        assert m["n_requests"] == 250  # the overrides reached every cell
        assert row["service_rate_pct"] == m["service_rate_pct"] and row["vmt_mi"] == m["vmt_mi"]
    markdown = Path(table.attrs["markdown"])
    assert markdown == tmp_path / "out" / "g.md" and table.attrs["name"] == "g"
    rows = [line.strip("|").split("|") for line in markdown.read_text().splitlines() if line.startswith("| ")][1:]
    assert [[float(v.replace(",", "")) for v in r[1:]] for r in rows] == [
        [round(v, 2) for v in vals] for vals in table[["service_rate_pct", "vmt_mi"]].to_numpy().tolist()]
    said.clear()
    again = experiment(grid, tmp_path / "out", overrides={"demand.n_requests": 250}, log=said.append)
    assert "2 already done" in said[0]  # resumed
    pd.testing.assert_frame_equal(again, table)


@pytest.mark.slow
def test_cli_resolves_builtin_scenario_names(tmp_path):
    r = cli("oracle", "default", "--no-progress", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "full matrix" in r.stdout
    bad = cli("run", "no_such_city", cwd=tmp_path)
    lines = bad.stderr.strip().splitlines()
    assert bad.returncode == 2 and len(lines) == 1 and "manhattan_sunday" in lines[0], bad.stderr


# ------------------------------------------------------------------------------ README and installed


def readme_example(heading: str = "Python API") -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index(f"\n## {heading}\n"):]
    match = re.search(r"```python\n(.*?)```", section, re.DOTALL)
    assert match, f"no ```python block after '## {heading}' in README.md"
    return match.group(1)


@pytest.mark.slow
def test_readme_example_runs_as_written(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(readme_example())
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=600,
                       check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.search(r"service rate: \d+\.\d %", r.stdout) and "read back" in r.stdout, r.stdout
    assert "\x1b" not in r.stderr  # no terminal codes (a bar) when not on a terminal


@pytest.mark.slow
def test_readme_custom_dispatcher_runs_as_written(tmp_path):
    """The dispatcher written in plain Python in the README: passed to simulate, audited."""
    script = tmp_path / "mine.py"
    script.write_text(readme_example("Your own dispatcher"))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=900,
                       check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    mine, stars = map(float, re.findall(r"(\d+\.\d) %", r.stdout))
    assert 0 < mine < stars, r.stdout  # it serves, and no pooling serves fewer than STaRS+
    info = json.loads((tmp_path / "runs" / "nearest-idle" / "run.json").read_text())
    assert info["dispatcher"] == "__main__.NearestIdle"


INSTALLED_CHECK = """
import json, sys
from importlib.resources import files
import starsplus
from starsplus.analysis.experiments import load_grid
from starsplus.api import Scenario, builtin_grids, builtin_scenarios
from starsplus.config import load_config, scenario_file
assert starsplus.__file__.startswith(sys.argv[1]), starsplus.__file__
out = {"scenarios": {n: Scenario.builtin(n).config.name for n in builtin_scenarios()}, "grids": {}}
for name in builtin_grids():
    grid, folder = load_grid(name)
    out["grids"][name] = load_config(scenario_file(grid["base"], base=folder))[0].name if "base" in grid else "suite"
template = files("starsplus.analysis.report").joinpath("animate_page.html").read_text(encoding="utf-8")
out["template"] = "<html" in template.lower()
print(json.dumps(out))
"""


@pytest.mark.slow
def test_works_installed_from_a_wheel(tmp_path):
    """Build the wheel, install it elsewhere, and use the built-in scenarios and grids from outside
    the repository (what a plain `pip install` gives; about 10 s)."""
    proj = tmp_path / "proj"
    proj.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, proj / name)
    shutil.copytree(ROOT / "src", proj / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "wheels"), str(proj)],
                   check=True, capture_output=True, timeout=300)
    wheel = next((tmp_path / "wheels").glob("starsplus-*.whl"))
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True,
                   capture_output=True, timeout=300)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = subprocess.run([sys.executable, "-c", INSTALLED_CHECK, str(site)], capture_output=True, text=True,
                       cwd=elsewhere, env=env, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    found = json.loads(r.stdout)
    assert set(found["scenarios"]) == set(builtin_scenarios()) and found["scenarios"]["default"] == "synthetic-default"
    assert set(found["grids"]) == set(builtin_grids())
    assert found["grids"]["rebalancing"] == found["scenarios"]["manhattan_sunday"]
    assert found["grids"]["paper"] == "suite"
    assert found["template"] is True
