"""Faults of real processes: an experiment killed with SIGKILL resumes to the same table, and
Ctrl-C stops a run at once with status 130, one line, and nothing half-written."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_experiments import SCENARIO  # the tiny synthetic city of the experiment tests

from starsplus.diskcache import file_sha256
from starsplus.rundir.digest import run_digests

ROOT = Path(__file__).resolve().parents[1]
CLI = "import sys; from starsplus.cli import main; sys.argv = ['starsplus', *sys.argv[1:]]; main()"
GRID = ('name = "k"\nbase = "tiny.toml"\ncolumns = ["service_rate_pct", "vmt_mi", "t_wait_s"]\n'
        '[axes]\n"fleet.size" = [8, 12, 16]\n')

pytestmark = pytest.mark.usefixtures("module_cache")


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    return subprocess.Popen([sys.executable, "-c", CLI, *args], cwd=str(cwd), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _finish(proc: subprocess.Popen, timeout: float = 600) -> str:
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out[-3000:]
    return out


def _done(cells: Path) -> int:
    """Cells finished: in place, or run and audited but not yet moved there (``KEY.done``)."""
    if not cells.is_dir():
        return 0
    return sum((p / "metrics.json").exists() and not p.name.startswith(".") for p in cells.iterdir())


@pytest.mark.slow
def test_an_experiment_killed_with_sigkill_resumes_to_the_same_table(tmp_path):
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text(GRID)
    whole = _finish(_start("experiment", "grid.toml", "--out", "whole", "--jobs", "1", cwd=tmp_path))
    assert "3 cells, 0 already done" in whole
    cells = tmp_path / "killed" / "cells"
    proc = _start("experiment", "grid.toml", "--out", "killed", "--jobs", "1", cwd=tmp_path)
    deadline = time.monotonic() + 300
    while _done(cells) == 0 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the experiment and its worker processes, mid-way
    proc.communicate(timeout=60)
    done = _done(cells)
    assert 1 <= done < 3, "the kill came too late to test anything"
    resumed = _finish(_start("experiment", "grid.toml", "--out", "killed", "--jobs", "1", cwd=tmp_path))
    assert f"3 cells, {done} already done" in resumed
    table = (tmp_path / "killed" / "k.md").read_text()
    assert table == (tmp_path / "whole" / "k.md").read_text().replace("`whole/cells`", "`killed/cells`")
    assert run_digests(tmp_path / "killed" / "cells") == run_digests(tmp_path / "whole" / "cells")
    leftovers = [p.name for p in cells.iterdir() if p.name.startswith(".")]
    assert leftovers == [], leftovers  # the killed cell's partial folder was swept when it ran again


@pytest.mark.slow
def test_ctrl_c_stops_a_parallel_experiment_at_once_and_it_resumes(tmp_path):
    """Ctrl-C to the experiment alone (as ``kill -INT``; a terminal's reaches the workers too):
    the queued cells are cancelled and the running ones ended, not waited for."""
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    (tmp_path / "grid.toml").write_text(GRID.replace("[8, 12, 16]", "[8, 12, 16, 20, 24, 28]"))
    proc = _start("experiment", "grid.toml", "--out", "x", "--jobs", "2", cwd=tmp_path)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.strip().startswith("done:"):
            break
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    waited = time.monotonic() - t0
    out = proc.stdout.read()
    assert proc.returncode == 130 and out.strip().splitlines()[-1] == "interrupted", out[-3000:]
    # "at once" is the point, so a bound stays: the queued cells are checked by count below (done
    # < 6); 15 s (5x the 3 s this bound was) holds on a loaded 2-core machine, where starting the
    # interpreter's exit, ending the workers and joining the pool's manager can take seconds
    assert waited < 15, f"{waited:.1f} s from Ctrl-C to exit"
    time.sleep(0.5)
    left = subprocess.run(["ps", "-o", "pid=,stat=,args=", "--sid", str(proc.pid)], capture_output=True, text=True).stdout
    assert not [x for x in left.splitlines() if x.split()[1][0] != "Z"], left  # no worker left running
    done = _done(tmp_path / "x" / "cells")
    assert done < 6, "every cell was run: nothing was stopped"
    resumed = _finish(_start("experiment", "grid.toml", "--out", "x", "--jobs", "2", cwd=tmp_path))
    assert f"6 cells, {done} already done" in resumed
    assert (tmp_path / "x" / "k.md").read_text().count("\n| ") == 7  # header + 6 cells


@pytest.mark.slow
def test_ctrl_c_exits_at_once_with_130_and_leaves_the_run_directory_as_it_was(tmp_path):
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    _finish(_start("run", "tiny.toml", "--out", "run", "--no-progress", cwd=tmp_path))
    before = run_digests(tmp_path / "run")
    # a run long enough to be interrupted in the middle of simulating
    proc = _start("run", "tiny.toml", "--out", "run", "--no-progress", "--set", "demand.n_requests=200000",
                  "--set", "demand.duration_s=86400", "--set", "fleet.size=300", cwd=tmp_path)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("oracle:"):
            break  # the simulation starts next
    time.sleep(1.0)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    t0 = time.monotonic()
    os.kill(proc.pid, signal.SIGINT)
    proc.wait(timeout=60)
    waited = time.monotonic() - t0
    out = proc.stdout.read()  # not communicate(): with a timeout it skips what the loop above buffered
    assert proc.returncode == 130, out[-3000:]
    assert out.strip().splitlines()[-1] == "interrupted"
    assert "Traceback" not in out
    # about a tenth of a second on an idle machine; the run itself (200,000 requests over a day) is
    # far longer, and its files unchanged (below) say it was stopped before writing any. "At once"
    # is the point, so a bound stays, with a margin for a loaded machine: 25 s, 5x the former 5 s
    assert waited < 25, f"{waited:.1f} s from Ctrl-C to exit"
    assert run_digests(tmp_path / "run") == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "tiny.toml"]


@pytest.mark.slow
def test_ctrl_c_in_the_middle_of_a_matrix_build_exits_at_once(tmp_path, shared_data):
    """The all-pairs build is scipy and numba calls of a fraction of a second each, so Ctrl-C is
    answered between two of them, not when the whole matrix is done."""
    scenario = ROOT / "src" / "starsplus" / "scenarios" / "manhattan_sunday.toml"
    env_cache = tmp_path / "cache"  # a cold oracle cache: the 4,091-node matrix is built (seconds)
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, "run", str(scenario), "--out", "run", "--no-progress",
         "--data-dir", str(shared_data), "--set", "demand.end=00:10"],
        cwd=str(tmp_path), env=dict(os.environ, PYTHONPATH=str(ROOT / "src"), STARSPLUS_CACHE=str(env_cache)),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert proc.stdout is not None
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if line.startswith("demand:"):
            break  # the oracle is built next
    time.sleep(0.5)
    t0 = time.monotonic()
    os.kill(proc.pid, signal.SIGINT)
    proc.wait(timeout=60)
    waited = time.monotonic() - t0
    out = "".join(seen) + proc.stdout.read()
    assert not any(x.startswith("oracle:") for x in out.splitlines()), "the matrix was done before Ctrl-C"
    assert proc.returncode == 130, out[-3000:]
    assert out.strip().splitlines()[-1] == "interrupted" and "Traceback" not in out
    print(f"Ctrl-C answered in {waited:.2f} s")
    # a fraction of a second on an idle machine: "at once" is the point (that the matrix was not
    # done is checked above by its missing "oracle:" line), so a bound stays, with a margin for a
    # loaded machine: 25 s, 5x the former 5 s
    assert waited < 25, f"{waited:.1f} s from Ctrl-C to exit"
    assert not (tmp_path / "run").exists()


SOLVE = """
import sys, threading, time
import highspy, numpy as np
from starsplus import cli
from starsplus.dispatch import highs
rng = np.random.default_rng(0)
n_col, n_row = 60000, 3000  # a set-packing MIP that HiGHS works on for its whole time limit
rows = np.concatenate([rng.choice(n_row, 3, replace=False) for _ in range(n_col)])
lp = highs.column_lp(rng.random(n_col) - 0.5, rows, np.arange(0, 3 * n_col + 1, 3),
                     np.full(n_row, -highspy.kHighsInf), np.ones(n_row), integer=True)
h = highs.solver(1, time_limit=60.0)
h.passModel(lp)
try:
    print("solving", flush=True)
    highs.run(h)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    running = any(t.name == highs.SOLVE_THREAD for t in threading.enumerate())
    cli._leave(130 if running else 3)  # 3: the solve had ended
sys.exit(4)
"""


@pytest.mark.slow
def test_ctrl_c_in_the_middle_of_a_highs_solve_exits_at_once(tmp_path):
    """A solve runs in a thread the main thread waits for in short joins: Ctrl-C is answered
    at once, and the CLI leaves without waiting for the abandoned solve."""
    proc = subprocess.Popen([sys.executable, "-c", SOLVE], cwd=str(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT / "src")))
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "solving"
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    waited = time.monotonic() - t0
    out = proc.stdout.read()
    assert proc.returncode == 130, out  # the solve was still running, and the CLI's exit did not wait for it
    assert out.strip() == "interrupted", out
    # the exit status already says the CLI left while the solve ran on; a CLI that waited for the
    # solve would take its whole 60 s limit, so a bound of 15 s (5x the former 3 s, for a loaded
    # machine) still tells the two apart
    assert waited < 15, f"{waited:.1f} s from Ctrl-C to exit (the solve's limit is 60 s)"


def _line(log: str, start: str) -> str:
    return next((x for x in log.splitlines() if x.startswith(start)), "")


@pytest.mark.slow
def test_processes_started_at_once_on_a_cold_machine_pay_each_cache_once(tmp_path):
    """Four runs at once on an empty cache folder (oracle, meeting points and numba's kernels): all
    succeed, each cache is built by one of them, and the same scenario gives the same files."""
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(STARSPLUS_CACHE=str(tmp_path / "cold"), PYTHONPATH=str(ROOT / "src"))
    runs = {"rp1": [], "rp2": [], "mp1": ["--set", "constraints.max_walk_m=150"],
            "mp2": ["--set", "constraints.max_walk_m=150"]}
    procs = {name: subprocess.Popen([sys.executable, "-c", CLI, "run", "tiny.toml", "--out", name, "--no-progress",
                                     *extra], cwd=str(tmp_path), env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
             for name, extra in runs.items()}
    logs = {name: _finish(p, timeout=900) for name, p in procs.items()}
    oracle = [name for name, log in logs.items() if "computed in" in _line(log, "oracle:")]
    assert len(oracle) == 1, logs  # one built the matrix, three waited and loaded it
    mps = [name for name in ("mp1", "mp2") if "(computed in" in _line(logs[name], "meeting points:")]
    assert len(mps) == 1, logs
    assert run_digests(tmp_path / "rp1") == run_digests(tmp_path / "rp2")
    assert run_digests(tmp_path / "mp1") == run_digests(tmp_path / "mp2")
    again = _finish(subprocess.Popen([sys.executable, "-c", CLI, "run", "tiny.toml", "--out", "again",
                                      "--no-progress", *runs["mp1"]], cwd=str(tmp_path), env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    assert "compiling" not in again and "from cache" in again and "(from cache)" in again  # every cache valid
    assert run_digests(tmp_path / "again") == run_digests(tmp_path / "mp1")


@pytest.mark.slow
def test_a_truncated_cache_file_is_rebuilt_and_said_once(tmp_path):
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    _finish(_start("run", "tiny.toml", "--out", "first", "--no-progress", cwd=tmp_path))
    cache = Path(os.environ["STARSPLUS_CACHE"])
    times = sorted(cache.glob("oracle/*/time_to.npy"), key=lambda p: p.stat().st_mtime)[-1]
    times.write_bytes(times.read_bytes()[:-100])  # cut short behind the cache's back
    out = _finish(_start("run", "tiny.toml", "--out", "second", "--no-progress", cwd=tmp_path))
    notes = [x for x in out.splitlines() if x.startswith("note: cache entry")]
    assert len(notes) == 1 and "truncated" in notes[0], out
    assert "computed in" in _line(out, "oracle:") and "Traceback" not in out
    assert run_digests(tmp_path / "first") == run_digests(tmp_path / "second")


def _cover_files(cache: Path) -> dict[str, str]:
    """Digests of the cover cache's entry files (the manifest and the build time aside)."""
    entries = [p for p in (cache / "cover").iterdir() if p.is_dir() and not p.name.endswith(".work")]
    assert len(entries) == 1, entries
    out = {p.name: file_sha256(p) for p in sorted(entries[0].iterdir()) if p.suffix != ".json"}
    facts = json.loads((entries[0] / "cache.json").read_text())
    del facts["build_s"]  # the one timing
    return {**out, "cache.json": json.dumps(facts, sort_keys=True)}


#: the CLI with each cover partition slowed by 50 ms, so a kill lands mid-build on a small network
SLOW_CLI = ("import sys, time\nfrom starsplus.oracle.cover import store\nbuild = store.build_partition\n"
            "def slow(*a):\n    time.sleep(0.05)\n    return build(*a)\nstore.build_partition = slow\n" + CLI)


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGINT"])
def test_an_oracle_build_killed_or_interrupted_resumes_to_the_same_cache(tmp_path, sig):
    """SIGKILL to the whole group; SIGINT to the builder alone (its pool ends the worker at once)."""
    (tmp_path / "tiny.toml").write_text(SCENARIO)
    args = ["oracle", "tiny.toml", "--no-progress", "--set", 'network.oracle="cache"', "--set",
            "network.cache_partition_size=6", "--set", "network.cache_jobs=1"]
    whole = tmp_path / "whole"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))

    def start(cache: Path) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", SLOW_CLI, *args, "--set",
                                 f"network.cache_dir={json.dumps(str(cache))}"],
                                cwd=str(tmp_path), env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)

    _finish(start(whole))
    killed = tmp_path / "killed"
    proc = start(killed)
    deadline = time.monotonic() + 300
    while len(list(killed.glob("cover/*.work/*.npz"))) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    if sig == "SIGKILL":
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        proc.send_signal(signal.SIGINT)
    said, _ = proc.communicate(timeout=60)
    if sig == "SIGINT":
        assert proc.returncode == 130 and said.strip().splitlines()[-1] == "interrupted", said[-2000:]
    done = len(list(killed.glob("cover/*.work/*.npz")))
    assert done >= 2, "the kill came too late to test anything"
    if sig == "SIGINT":  # the event, not the clock: the queued partitions were cancelled, not built
        partitions = json.loads(next(whole.glob("cover/*/cache.json")).read_text())["partitions"]
        assert done < partitions, f"Ctrl-C waited for the queued partitions ({done} of {partitions} built)"
    out = _finish(start(killed))
    assert _cover_files(killed) == _cover_files(whole)
    assert not list(killed.glob("cover/*.work")), out  # the scratch is gone once the entry is complete


def _nap(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_a_stopped_pool_leaves_no_manager_thread_for_the_exit_hook():
    """After :func:`starsplus._pool.stop` the pool's manager thread has ended, so CPython 3.11's
    exit hook cannot race it for the wake-up pipe (the "Bad file descriptor" after "interrupted")."""
    from starsplus._pool import process_pool

    with pytest.raises(KeyboardInterrupt):
        with process_pool(1) as pool:
            first = [pool.submit(_nap, 0.05) for _ in range(20)][0]
            first.result()
            raise KeyboardInterrupt
    manager = getattr(pool, "_executor_manager_thread", None)
    assert manager is None or not manager.is_alive()
