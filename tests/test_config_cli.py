"""Scenario configuration (errors name the file and the dotted key) and the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import pytest

from starsplus.config import apply_override, load_config, parse_config, read_toml
from starsplus.errors import StarsError

SMALL = ["--set", "demand.n_requests=200", "--set", "fleet.size=10", "--set", "demand.duration_s=600"]


def default_text() -> str:
    return files("starsplus").joinpath("scenarios/default.toml").read_text()


def default_data() -> dict:
    return load_config(None)[0].model_dump()


def write_config(tmp: Path, text: str, name: str = "scenario.toml") -> Path:
    p = tmp / name
    p.write_text(text)
    return p


# ----------------------------------------------------------------------------------------------
# config


def test_default_scenario_loads():
    cfg, base = load_config(None)
    assert cfg.network.format == "synthetic" and cfg.demand.format == "synthetic"
    assert cfg.fleet.size == 150 and cfg.fleet.capacity == 4
    assert cfg.fleet_seed == cfg.seed == 0
    assert base == Path.cwd()


@pytest.mark.parametrize("key, named", [("fleet.sise", "fleet.sise"), ("constraints.max_wait", "constraints.max_wait"),
                                        ("colour", "colour"), ("dispatch.cost.drive", "dispatch.cost")])
def test_unknown_key_names_the_dotted_key(key, named):
    with pytest.raises(StarsError) as exc:
        load_config(None, [f"{key}=3"])
    msg = str(exc.value)
    assert msg.startswith(f"default scenario: {named}: ") and "unknown key" in msg, msg


def test_unknown_key_in_a_file_names_file_and_key(tmp_path):
    p = write_config(tmp_path, default_text().replace("capacity = 4", "capacity = 4\ncapacty = 3"))
    with pytest.raises(StarsError) as exc:
        load_config(p)
    msg = str(exc.value)
    assert str(p) in msg and "fleet.capacty" in msg and "unknown key" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("override, key, shown", [
    ("fleet.size=abc", "fleet.size", "'abc'"),
    ("fleet.size=-3", "fleet.size", "-3"),
    ("fleet.capacity=2.5", "fleet.capacity", "2.5"),
    ("constraints.max_wait_s=fast", "constraints.max_wait_s", "'fast'"),
    ("rebalance.trigger=sometimes", "rebalance.trigger", "'sometimes'"),  # strategy names: tests/test_registry.py
    ("dispatch.pruning=maybe", "dispatch.pruning", "'maybe'"),
])
def test_wrong_value_names_key_and_value(override, key, shown):
    with pytest.raises(StarsError) as exc:
        load_config(None, [override])
    msg = str(exc.value)
    assert key in msg and shown in msg, msg
    assert msg.startswith("default scenario: ")


def test_cross_field_rules():
    with pytest.raises(StarsError, match="compute_delay_s must be smaller than max_wait_s"):
        load_config(None, ["constraints.compute_delay_s=300"])
    data = default_data()
    data["fleet"]["shifts"] = [{"vehicles": 3, "start_s": 100, "end_s": 50}]
    with pytest.raises(StarsError, match=r"fleet\.shifts\.0.*end_s must be after start_s"):
        parse_config(data, "x.toml")
    data["fleet"]["shifts"] = [{"vehicles": 3, "start_s": 100, "end_s": 500, "drivers": 2}]
    with pytest.raises(StarsError, match=r"x\.toml: fleet\.shifts\.0\.drivers: unknown key"):
        parse_config(data, "x.toml")
    data = default_data()
    data["network"] = {"format": "graphml"}
    with pytest.raises(StarsError, match="network.path is required"):
        parse_config(data)


def test_missing_file_names_it(tmp_path):
    p = tmp_path / "nowhere" / "scenario.toml"
    for fn in (read_toml, load_config):
        with pytest.raises(StarsError) as exc:
            fn(p)
        assert str(p) in str(exc.value) and "not found" in str(exc.value)


def test_malformed_toml_names_the_file(tmp_path):
    p = write_config(tmp_path, "[fleet\nsize = 3\n", "broken.toml")
    with pytest.raises(StarsError) as exc:
        load_config(p)
    msg = str(exc.value)
    assert str(p) in msg and "not valid TOML" in msg and "line 1" in msg


def test_override_values_are_parsed_as_toml():
    d: dict = {}
    apply_override(d, "a.int=3")
    apply_override(d, "a.float=2.5")
    apply_override(d, "a.exp=1e3")
    apply_override(d, "a.word=hello")
    apply_override(d, 'a.quoted="42"')
    apply_override(d, "a.flag=true")
    apply_override(d, "a.spaced=two words")
    apply_override(d, "b.c.d=-7")
    apply_override(d, "top=x=y")  # only the first '=' splits
    assert d == {"a": {"int": 3, "float": 2.5, "exp": 1000.0, "word": "hello", "quoted": "42", "flag": True,
                       "spaced": "two words"}, "b": {"c": {"d": -7}}, "top": "x=y"}
    assert type(d["a"]["int"]) is int and type(d["a"]["float"]) is float
    with pytest.raises(StarsError, match="section.key=value"):
        apply_override(d, "no-equals-sign")
    with pytest.raises(StarsError, match="is not a section"):
        apply_override(d, "top.x=1")


def test_overrides_reach_the_config(tmp_path):
    cfg, _ = load_config(None, ["fleet.size=7", "constraints.max_wait_s=120.5", "name=my-run",
                                "constraints.max_extra_s=90", "dispatch.pruning=false", "rebalance.strategy=none",
                                "seed=3", "fleet.seed=11"])
    assert cfg.fleet.size == 7 and cfg.constraints.max_wait_s == 120.5 and cfg.name == "my-run"
    assert cfg.constraints.max_extra_s == 90 and cfg.dispatch.pruning is False
    assert cfg.rebalance.strategy == "none" and cfg.seed == 3 and cfg.fleet_seed == 11
    # overrides also apply on top of a file, and paths are relative to the file's folder
    p = write_config(tmp_path, default_text())
    cfg, base = load_config(p, ["fleet.capacity=2"])
    assert cfg.fleet.capacity == 2 and base == tmp_path.resolve()


# ----------------------------------------------------------------------------------------------
# command line


def cli(*args: str, cwd: Path | None = None, env_extra: dict | None = None, timeout: float = 300):
    # 300 s: a first run in a fresh cache folder compiles every kernel, which on a loaded 2-core CI
    # machine took over 120 s
    env = {**os.environ, **(env_extra or {})}
    env.setdefault("STARSPLUS_CACHE", str((cwd or Path.cwd()) / ".oracle-cache"))
    env["COLUMNS"] = "120"
    return subprocess.run([sys.executable, "-m", "starsplus.cli", *args], check=False, capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=timeout)


@pytest.mark.slow
def test_run_help_lists_options_and_config_keys(tmp_path):
    r = cli("run", "--help", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for opt in ("--out", "--set", "--seed", "--data-dir", "--json", "--no-progress"):
        assert opt in r.stdout
    for key in ("max_wait_s", "max_total_delay_s", "n_requests", "capacity", "shifts", "cost_drive", "pruning",
                "interval_s"):
        assert key in r.stdout
    top = cli("--help", cwd=tmp_path)
    assert top.returncode == 0 and "run" in top.stdout and "audit" in top.stdout


@pytest.mark.slow
def test_run_help_names_the_config_sections(tmp_path):
    r = cli("run", "--help", cwd=tmp_path)
    for section in ("[network]", "[demand]", "[fleet]", "[constraints]", "[dispatch]", "[rebalance]", "[output]"):
        assert section in r.stdout


BAD_CONFIGS = {
    "unknown key": ("capacity = 4", "capacity = 4\ncapacty = 3", "fleet.capacty"),
    "wrong type": ("size = 150", 'size = "many"', "fleet.size"),
    "bad toml": ("[fleet]", "[fleet", "not valid TOML"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(BAD_CONFIGS))
def test_bad_config_exits_2_with_one_line(tmp_path, case):
    old, new, expect = BAD_CONFIGS[case]
    p = write_config(tmp_path, default_text().replace(old, new))
    r = cli("run", str(p), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error:") and str(p) in lines[0] and expect in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("args, expect", [
    (["run", "missing.toml"], "config file not found"),
    (["run", "--set", "fleet.size=abc"], "fleet.size"),
    (["run", "--set", "fleetsize"], "section.key=value"),
    (["run", "[/x].toml"], "[/x].toml"),  # rich markup in a message is printed as it is
    (["run", "latin1.toml"], "not UTF-8"),
    (["run", "."], "config file not found"),
])
def test_other_user_errors_exit_2(tmp_path, args, expect):
    (tmp_path / "latin1.toml").write_bytes("name = 'caf\u00e9'\n".encode("latin-1"))
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and expect in lines[0], r.stderr


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    out = tmp / "run"
    r = cli("run", *SMALL, "--out", str(out), "--no-progress", cwd=tmp)
    return r, out, tmp


@pytest.mark.slow
def test_run_prints_the_metrics_table(cli_run):
    r, out, _ = cli_run
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    for label in ("Service rate (%)", "t_wait (s)", "VMT per vehicle (mi)", "BPH", "served / requests"):
        assert label in r.stdout
    assert "/ 200" in r.stdout and f"run directory: {out}" in r.stdout.replace("\n", "")
    metrics = json.loads((out / "metrics.json").read_text())
    assert f"{metrics['service_rate_pct']:.2f}" in r.stdout
    for name in ("requests.parquet", "stops.parquet", "vehicles.parquet", "nodes.parquet", "edges.parquet",
                 "metrics.json", "run.json"):
        assert (out / name).is_file()


@pytest.mark.slow
def test_run_json_and_seed(cli_run):
    _, out, tmp = cli_run
    r = cli("run", *SMALL, "--seed", "0", "--out", str(tmp / "again"), "--no-progress", "--json", cwd=tmp)
    assert r.returncode == 0, r.stderr
    printed = json.loads(r.stdout)
    assert printed.pop("t_exe_s") >= 0
    assert printed == json.loads((out / "metrics.json").read_text())
    assert (tmp / "again" / "stops.parquet").read_bytes() == (out / "stops.parquet").read_bytes()


@pytest.mark.slow
def test_audit_of_a_run_directory(cli_run):
    import starsplus.audit.runner  # noqa: F401  (an import error must fail, not skip)
    r, out, tmp = cli_run
    assert r.returncode == 0
    a = cli("audit", str(out), cwd=tmp)
    assert a.returncode == 0, (a.stdout, a.stderr)
    assert "audit passed" in a.stdout and "Traceback" not in a.stderr
    missing = cli("audit", str(tmp / "no-such-run"), cwd=tmp)
    assert missing.returncode == 2 and "Traceback" not in missing.stderr  # bad input, not a failed audit
    lines = missing.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "no-such-run" in lines[0], missing.stderr


def test_explicit_data_dir_wins_over_the_environment(tmp_path, monkeypatch):
    from starsplus.datadir import data_dir

    mine, other = tmp_path / "mine", tmp_path / "other"
    mine.mkdir()
    other.mkdir()
    monkeypatch.setenv("STARSPLUS_DATA", str(other))
    assert data_dir(mine) == mine.resolve()
    assert data_dir() == other.resolve()
    monkeypatch.setenv("STARSPLUS_DATA", str(tmp_path / "nowhere"))
    assert data_dir(mine) == mine.resolve()  # a wrong variable does not spoil a right --data-dir
    with pytest.raises(StarsError, match="STARSPLUS_DATA"):
        data_dir()


def test_the_insertion_search_formerly_named_paper_is_two_stage():
    from starsplus.config import load_config

    cfg, _ = load_config(None, ['dispatch.insertion="paper"'])
    assert cfg.dispatch.insertion == "two-stage"
    with pytest.raises(StarsError, match="dispatch.insertion"):
        load_config(None, ['dispatch.insertion="both"'])


@pytest.mark.slow
def test_demand_compose_refuses_a_scenario_that_is_not_composite(tmp_path):
    r = cli("demand", "compose", "default", "--out", str(tmp_path / "day.csv"), cwd=tmp_path)
    assert r.returncode == 2 and "not 'composite': nothing to compose" in r.stderr
    assert not (tmp_path / "day.csv").exists()
