"""The first run's second compiling process (:mod:`starsplus._compile.ahead`) and the compile notice.

The child must never change results, never outlive the run, and be skipped on warm runs; the
subprocess test runs one cold first run (about half a minute on 2 cores) and a warm one, and
compares them.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

import pytest

from starsplus._compile import ahead, cache

ROOT = Path(__file__).resolve().parents[1]
LIGHT = ["demand.n_requests=300", "fleet.size=40", "demand.duration_s=1800"]

RUN = """
import json, sys
from starsplus._compile.cache import compile_notice
from starsplus.config import load_config
from starsplus.run.scenario import run_scenario
cfg, base = load_config(None, sys.argv[2:])
with compile_notice(print):
    metrics, out = run_scenario(cfg, base, sys.argv[1], log=print)
print("metrics", json.dumps(metrics, sort_keys=True))
"""


def ahead_stages() -> list[str]:
    return ["rebalance", "advance", "finish", "legs"]


def _fork(body) -> int:
    pid = os.fork()
    if pid == 0:
        try:
            body()
        finally:
            os._exit(0)
    return pid


def test_wait_kills_a_child_that_runs_past_the_timeout(tmp_path):
    ended = tmp_path / "ended"  # written by the child only if it lives to the end of its nap

    def body():
        time.sleep(60)
        ended.write_text("slept")

    pid = _fork(body)
    child = ahead.CompileAhead(ahead_stages(), pid)
    child.wait(timeout_s=0.2)
    assert child.pid is None
    with pytest.raises(ChildProcessError):  # reaped: no zombie left
        os.waitpid(pid, os.WNOHANG)
    # reaped, so it can write nothing any more: killed mid-nap, not waited for (no clock involved)
    assert not ended.exists()


def test_leaving_the_block_kills_a_child_never_waited_for():
    pid = _fork(lambda: time.sleep(60))
    with ahead.CompileAhead(ahead_stages(), pid):
        pass
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_wait_reads_the_childs_report_into_the_notice():
    read_fd, write_fd = os.pipe()
    pid = _fork(lambda: os.write(write_fd, b"stage rebalance\nstage advance\nstage finish\nstage legs\ncompiled 5 1.250\n"))
    os.close(write_fd)
    said: list[str] = []
    with cache.compile_notice(said.append, every_s=0.0):
        from numba import njit as plain_njit

        @plain_njit
        def inner(x):
            return x + 1

        @plain_njit
        def outer(x):
            return inner(x) * 2

        assert outer(1) == 4
        ahead.CompileAhead(ahead_stages(), pid, read_fd).wait()
    assert said[0].startswith("compiling the simulation kernels")
    assert any(line.startswith("  ... compiling inner") for line in said)  # progress names the kernel
    assert said[-1].startswith("compiled 6 kernels in ") and "5 of them in a second process" in said[-1]


def test_wait_for_a_stage_returns_while_the_child_works_on():
    read_fd, write_fd = os.pipe()

    def body():
        os.write(write_fd, b"stage rebal")  # a report may come in pieces
        time.sleep(0.1)
        os.write(write_fd, b"ance\nstage advance\n")
        time.sleep(60)

    pid = _fork(body)
    os.close(write_fd)
    with ahead.CompileAhead(ahead_stages(), pid, read_fd) as child:
        child.wait("advance")
        assert child.pid == pid  # not ended by the wait (a timeout would have killed and reaped it)
        assert os.waitpid(pid, os.WNOHANG) == (0, 0)  # and still at work on the later stages
        child.wait("advance")  # done already: no wait
        child.wait("finish", timeout_s=0.2)  # never comes: the child is killed and reaped
        assert child.pid is None
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_no_child_when_turned_off_or_not_needed(monkeypatch):
    stages = [(name, lambda: None) for name in ahead_stages()]
    monkeypatch.setenv("STARSPLUS_COMPILE_AHEAD", "0")
    assert ahead.compile_ahead(stages).pid is None
    monkeypatch.delenv("STARSPLUS_COMPILE_AHEAD")
    assert ahead.compile_ahead(stages, needed=False).pid is None


def test_the_child_runs_the_stages_in_order_and_reports_each(tmp_path):
    log = tmp_path / "log"

    def stage(name):
        return name, lambda: log.open("a").write(name + "\n")

    with ahead.compile_ahead([stage("one"), stage("two")]) as child:
        assert child.pid is not None
        child.wait("one")
        assert log.read_text().startswith("one\n")
        child.wait()
    assert log.read_text() == "one\ntwo\n"
    with pytest.raises(ValueError, match="unknown compile-ahead stage 'three'"):
        ahead.CompileAhead(["one", "two"]).wait("three")


def test_a_failing_stage_ends_the_child_quietly_and_the_rest_is_not_waited_for():
    def fail():
        raise RuntimeError("boom")

    with ahead.compile_ahead([("one", fail), ("two", lambda: None)]) as child:
        child.wait("two")  # the child ended without reporting it: no hang, no error
        assert child.pid is None


def test_the_greedy_dispatchers_warmup_names_its_late_kernels(monkeypatch):
    from starsplus.config import load_config
    from starsplus.dispatch import greedy

    d = greedy.GreedyDispatcher(load_config(None)[0])
    monkeypatch.setattr(greedy, "is_cached", lambda kernel: True)
    assert d.warmup(None) is None  # type: ignore[arg-type]  # nothing left to compile: no job, no child


def _run(tmp: Path, name: str, **env: str) -> tuple[str, dict]:
    e = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    e.update(STARSPLUS_CACHE=str(tmp / "cache"), PYTHONPATH=str(ROOT / "src"), **env)
    proc = subprocess.run([sys.executable, "-c", RUN, str(tmp / name), *LIGHT], env=e, capture_output=True,
                          text=True, timeout=600, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("metrics "))
    metrics = json.loads(line.split(" ", 1)[1])
    for key in [k for k in metrics if k.startswith("t_exe") or k.startswith("t_iteration")]:
        del metrics[key]  # wall-clock times
    return proc.stdout, metrics


@pytest.mark.slow
def test_a_cold_first_run_compiles_in_two_processes_and_gives_the_same_results(tmp_path):
    cold, m_cold = _run(tmp_path, "cold")
    assert "of them in a second process" in cold
    # the child compiled insert_pairs by the signature pair_insertion_types builds; had it not
    # been the dispatcher's, the parent would have compiled a second one
    (index,) = (tmp_path / "cache").rglob("insertion.insert_pairs-*.nbi")
    with open(index, "rb") as fh:
        pickle.load(fh)  # numba's version
        _stamp, overloads = pickle.loads(fh.read())
    assert len(overloads) == 1, list(overloads)
    warm, m_warm = _run(tmp_path, "warm")
    assert "compil" not in warm  # everything loaded from the cache, no child
    assert m_cold == m_warm
