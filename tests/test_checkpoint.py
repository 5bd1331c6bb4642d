"""Checkpoints (``output.checkpoint_s``): a run killed on the way resumes from its last checkpoint and
writes the same run directory, byte for byte, as one that ran through."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from starsplus.config import load_config
from starsplus.run.scenario import checkpoint_of, run_scenario

BASE = ["demand.n_requests=900", "fleet.size=25", "demand.duration_s=1800", "output.checkpoint_s=1e-9"]
SAME = ["requests.parquet", "stops.parquet", "vehicles.parquet", "metrics.json"]


@pytest.fixture(scope="module", autouse=True)
def oracle_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STARSPLUS_CACHE", str(tmp_path_factory.mktemp("oracle-cache")))
        yield


class Killed(Exception):
    """Stands for the process being killed in the middle of the loop."""


def _kill_at(tick: int):
    seen = {"n": 0}

    def progress(done: int, total: int, t_s: float) -> None:
        seen["n"] += 1
        if seen["n"] == tick:
            raise Killed

    return progress


@pytest.mark.parametrize("extra", [
    pytest.param([], id="greedy"),
    pytest.param(['dispatch.strategy="wstars+"', "constraints.max_walk_m=200"], id="wstars+-carry-over-rpmp",
                 marks=pytest.mark.slow),
    pytest.param(['rebalance.strategy="stars"'], id="random-rebalancer", marks=pytest.mark.slow),
    pytest.param(['dispatch.strategy="ilp"', 'rebalance.strategy="lp"', "demand.n_requests=250"], id="ilp",
                 marks=pytest.mark.slow),
])
def test_a_run_killed_resumes_to_the_same_run_directory(tmp_path: Path, extra: list[str]):
    cfg, base = load_config(None, BASE + extra)
    _, through = run_scenario(cfg, base, tmp_path / "through")
    assert not checkpoint_of(through).exists()  # removed once the run directory is written
    killed = tmp_path / "killed"
    with pytest.raises(Killed):
        run_scenario(cfg, base, killed, progress=_kill_at(23))
    assert checkpoint_of(killed).is_file() and not killed.exists()
    said: list[str] = []
    _, resumed = run_scenario(cfg, base, killed, log=said.append)
    assert any("resumed from" in line and "interval 22" in line for line in said), said
    for name in SAME:
        assert (resumed / name).read_bytes() == (through / name).read_bytes(), name
    info = json.loads((resumed / "run.json").read_text())
    assert info["timings_s"]["resumed_at_tick"] == 22
    assert not checkpoint_of(resumed).exists()


@pytest.mark.slow
def test_a_checkpoint_of_another_run_is_not_resumed(tmp_path: Path):
    cfg, base = load_config(None, BASE)
    out = tmp_path / "run"
    with pytest.raises(Killed):
        run_scenario(cfg, base, out, progress=_kill_at(5))
    other, _ = load_config(None, [*BASE, "fleet.size=26"])  # another config: its checkpoint does not apply
    said: list[str] = []
    run_scenario(other, base, out, log=said.append)
    assert not any("resumed" in line for line in said)
    checkpoint_of(out).write_bytes(b"not a checkpoint")  # nor does a damaged file: the run starts afresh
    _, again = run_scenario(cfg, base, out, log=said.append)
    assert not any("resumed" in line for line in said) and (again / "metrics.json").exists()


def test_an_interrupted_experiment_cell_keeps_its_checkpoint(tmp_path: Path):
    from starsplus.analysis.experiments import _clear_cell

    cell = tmp_path / "cells" / "a=1"
    (cell / "partial").mkdir(parents=True)
    (cell / "partial" / "requests.parquet").write_bytes(b"half")
    checkpoint_of(cell / "partial").write_bytes(b"state")
    (tmp_path / "cells" / "a=1.done").mkdir()
    _clear_cell(cell)
    assert sorted(p.name for p in cell.iterdir()) == ["partial.checkpoint"]
    assert not (tmp_path / "cells" / "a=1.done").exists()
