"""Run directories are written whole or not at all (:mod:`starsplus.rundir.atomic`).

A run killed (SIGKILL, a real subprocess) in the middle of writing over an earlier run leaves the
earlier run untouched; a folder missing a file, or holding a file of another run, is refused by
the reader with one line naming the file, and the audit fails its ``files as written`` check.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from starsplus.audit.report import FILES
from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.diskcache import file_sha256
from starsplus.errors import StarsError
from starsplus.rundir import atomic
from starsplus.rundir.digest import run_digests
from starsplus.rundir.read import RunDir
from starsplus.run.scenario import run_scenario

ROOT = Path(__file__).resolve().parents[1]
LIGHT = ["demand.n_requests=300", "fleet.size=40", "demand.duration_s=1800"]

# writes a run over sys.argv[1], pausing (forever) after the second file, once it says so
KILLED = """
import sys, time
from starsplus.config import load_config
from starsplus.rundir import write
from starsplus.run.scenario import run_scenario
real, n = write._write, [0]
def slow(df, path):
    real(df, path)
    n[0] += 1
    if n[0] == 2:
        print("writing", flush=True)
        time.sleep(600)
write._write = slow
cfg, base = load_config(None, sys.argv[2:])
run_scenario(cfg, base, sys.argv[1])
"""


pytestmark = pytest.mark.usefixtures("module_cache")


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    cfg, base = load_config(None, LIGHT)
    _, out = run_scenario(cfg, base, tmp_path_factory.mktemp("atomic") / "run")
    return out


def _copy(src: Path, tmp: Path) -> Path:
    dst = tmp / "run"
    shutil.copytree(src, dst)
    return dst


def test_run_json_lists_every_file_and_nothing_is_left_beside(earlier):
    files = json.loads((earlier / "run.json").read_text())["files"]
    assert sorted(files) == sorted(p.name for p in earlier.iterdir() if p.name != "run.json")
    for name, entry in files.items():
        assert entry["bytes"] == (earlier / name).stat().st_size
        assert entry["sha256"] == file_sha256(earlier / name)
    assert [p.name for p in earlier.parent.iterdir()] == ["run"]  # no partial or old sibling
    RunDir(earlier)  # complete: accepted


@pytest.mark.slow
def test_a_run_killed_while_writing_leaves_the_earlier_run_untouched(earlier, tmp_path):
    target = _copy(earlier, tmp_path)
    before = run_digests(target)
    mtimes = {p.name: p.stat().st_mtime_ns for p in target.iterdir()}
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(target), *LIGHT, "fleet.size=41"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT))
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "writing", proc.stderr.read() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert run_digests(target) == before
    assert {p.name: p.stat().st_mtime_ns for p in target.iterdir()} == mtimes
    RunDir(target)
    partial = [p for p in tmp_path.iterdir() if p.name.startswith(".run.partial-")]
    assert len(partial) == 1  # what the killed run left, beside the target, never in it
    cfg, base = load_config(None, [*LIGHT, "fleet.size=41"])
    run_scenario(cfg, base, target)  # the next run replaces the folder and sweeps the dead one's partial
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert json.loads((target / "run.json").read_text())["config"]["fleet"]["size"] == 41


def test_a_failed_write_leaves_nothing_behind(earlier, tmp_path, monkeypatch):
    from starsplus.run.tables import run_tables
    from starsplus.rundir import write
    from starsplus.sim.pipeline import simulate_scenario

    target = _copy(earlier, tmp_path)
    before = run_digests(target)
    tables = run_tables(simulate_scenario(*load_config(None, LIGHT)))

    def boom(df, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(write, "_write", boom)
    with pytest.raises(OSError, match="No space left"):
        write.write_tables(target, tables)
    assert run_digests(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_missing_file_is_refused_in_one_line(earlier, tmp_path):
    target = _copy(earlier, tmp_path)
    (target / "stops.parquet").unlink()
    with pytest.raises(StarsError, match=r"incomplete or mixed run directory \(missing: stops.parquet\)"):
        RunDir(target)
    with pytest.raises(StarsError, match="stops.parquet"):
        audit_run(target)


def test_a_file_of_another_run_is_refused_and_fails_the_audit(earlier, tmp_path):
    target = _copy(earlier, tmp_path)
    other = run_scenario(*load_config(None, [*LIGHT, "fleet.size=30"]), tmp_path / "other")[1]
    shutil.copy(other / "metrics.json", target / "metrics.json")
    shutil.copy(other / "requests.parquet", target / "requests.parquet")
    with pytest.raises(StarsError, match="not of this run: "):
        RunDir(target)
    report = audit_run(target)
    msgs = report.check(FILES).violations
    assert any(m.startswith("metrics.json: not the file this run wrote") for m in msgs), msgs
    assert any(m.startswith("requests.parquet: not the file") for m in msgs), msgs


def test_an_unlisted_run_file_is_refused(earlier, tmp_path):
    target = _copy(earlier, tmp_path)
    shutil.copy(target / "stops.parquet", target / "batches.parquet")
    with pytest.raises(StarsError, match="not listed in run.json: batches.parquet"):
        RunDir(target)


def test_a_folder_that_is_not_a_run_is_never_replaced(tmp_path):
    keep = tmp_path / "notes"
    keep.mkdir()
    (keep / "thesis.tex").write_text("years of work")
    with pytest.raises(StarsError, match="not a run directory"):
        run_scenario(*load_config(None, LIGHT), keep)
    assert (keep / "thesis.tex").read_text() == "years of work"


def test_replace_without_the_atomic_exchange(tmp_path, monkeypatch):
    monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)  # systems without renameat2
    target = tmp_path / "t"
    target.mkdir()
    (target / "run.json").write_text("old")
    new = atomic.partial_dir(target)
    (new / "run.json").write_text("new")
    atomic.replace_dir(new, target)
    assert (target / "run.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]
