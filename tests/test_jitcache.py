"""numba's cache, kept consistent with the sources without deleting anything, safe for parallel starts.

The subprocess tests compile one tiny kernel (``walking._heap_push``) so that they stay quick on 2 cores.
"""

from __future__ import annotations

import ast
import fcntl
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from starsplus._compile import cache as _jitcache

SRC = Path(__file__).resolve().parents[1] / "src" / "starsplus"

KERNEL = """
import numpy as np
from starsplus._compile.cache import kernel_cache_dir
from starsplus.oracle.walking import _heap_push
hk, hv = np.full(4, 9.0), np.zeros(4, np.int64)
print("size", _heap_push(hk, hv, 0, 1.5, 3), hk[0], hv[0])
print("dir", kernel_cache_dir())
print("path", _heap_push.stats.cache_path)
"""


def _env(tmp: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}  # numba's defaults
    env["STARSPLUS_CACHE"] = str(tmp)
    env.update(extra)
    return env


def _start(code: str, env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=str(SRC.parents[1]))


def _finish(proc: subprocess.Popen) -> str:
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    return out


def _value(out: str, name: str) -> str:
    return next(line.split(" ", 1)[1] for line in out.splitlines() if line.startswith(name + " "))


def test_import_has_no_side_effects(tmp_path):
    code = ("import sys, starsplus\n"
            "print('loaded', sorted(m for m in sys.modules if m.startswith(('starsplus', 'numba'))))\n")
    out = _finish(_start(code, _env(tmp_path / "cache")))
    assert _value(out, "loaded") == "['starsplus']"  # no numba, no hashing, nothing else
    assert not (tmp_path / "cache").exists()


def test_every_kernel_module_takes_njit_from_the_compile_package():
    """A module with cached kernels must register the locator before its decorators run."""
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        if path.parent.name == "_compile":
            continue
        tree = ast.parse(path.read_text())
        cached = any(isinstance(d, ast.Call) and any(k.arg == "cache" for k in d.keywords)
                     for node in ast.walk(tree) if isinstance(node, ast.FunctionDef) for d in node.decorator_list)
        ours = any(isinstance(n, ast.ImportFrom) and n.module == "starsplus._compile.cache"
                   and any(a.name in ("njit", "njit_borrowing") for a in n.names) for n in ast.walk(tree))
        numbas = any(isinstance(n, ast.ImportFrom) and n.module == "numba" and any(a.name in ("njit", "jit") for a in n.names)
                     for n in ast.walk(tree))
        if (cached and not ours) or numbas:
            bad.append(str(path.relative_to(SRC)))
    assert not bad, f"import njit from starsplus._compile.cache, not numba: {bad}"


def test_sources_digest_follows_every_edit(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    first = _jitcache.sources_digest(tmp_path)
    assert first == _jitcache.sources_digest(tmp_path) and len(first) == 16
    (tmp_path / "sub" / "b.py").write_text("y = 3\n")
    edited = _jitcache.sources_digest(tmp_path)
    (tmp_path / "sub" / "c.py").write_text("")
    added = _jitcache.sources_digest(tmp_path)
    (tmp_path / "notes.txt").write_text("not a source")
    assert len({first, edited, added}) == 3 and _jitcache.sources_digest(tmp_path) == added


def _old_folders(base: Path, n: int) -> list[Path]:
    """``n`` folders of older sources, the first one the least recently used."""
    folders = []
    for i in range(n):
        folder = base / f"{i:016x}"
        (folder / "oracle").mkdir(parents=True)
        (folder / "oracle" / "walking._heap_push-68.py311.nbi").write_bytes(b"old")
        lock = base / f"{folder.name}.lock"
        lock.touch()
        os.utime(lock, (1e9 + i, 1e9 + i))
        folders.append(folder)
    return folders


@pytest.mark.slow
def test_processes_started_at_once_share_one_consistent_cache(tmp_path):
    root = tmp_path / "cache"
    old = _old_folders(root / "numba", _jitcache.KEEP + 3)
    # the least recently used folder is in use by another run (this test process holds its lock)
    fd = os.open(root / "numba" / f"{old[0].name}.lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_SH)
    try:
        procs = [_start(KERNEL, _env(root)) for _ in range(4)]
        outs = [_finish(p) for p in procs]
    finally:
        os.close(fd)
    assert {_value(o, "size") for o in outs} == {"1 1.5 3"}
    dirs = {_value(o, "dir") for o in outs}
    assert len(dirs) == 1
    digest_dir = Path(dirs.pop())
    # (the digest of the sources as the processes saw them: other edits may follow while the test runs)
    assert digest_dir.parent == root / "numba" and re.fullmatch("[0-9a-f]{16}", digest_dir.name)
    assert {_value(o, "path") for o in outs} == {str(digest_dir / "oracle")}
    index = sorted(p.name for p in (digest_dir / "oracle").glob("walking._heap_push-*.nbi"))
    assert len(index) == 1 and list((digest_dir / "oracle").glob("walking._heap_push-*.nbc"))
    # the folder in use survives; of the others, the KEEP most recently used ones stay
    assert (old[0] / "oracle" / "walking._heap_push-68.py311.nbi").read_bytes() == b"old"
    assert [f.exists() for f in old] == [True, False, False] + [True] * _jitcache.KEEP
    assert not (root / "numba" / f"{old[1].name}.lock").exists()
    assert not list(SRC.rglob("*.nbi"))  # nothing written into the package
    # a second round loads the compiled kernel instead of compiling it again
    outs = [_finish(p) for p in [_start(KERNEL, _env(root, NUMBA_DEBUG_CACHE="1")) for _ in range(2)]]
    if {_value(o, "dir") for o in outs} != {str(digest_dir)}:
        pytest.skip("the package sources changed during the test")
    for out in outs:
        assert "[cache] data loaded" in out and "[cache] data saved" not in out


def test_numba_cache_dir_is_respected_and_keyed_by_the_sources(tmp_path):
    code = "from starsplus._compile.cache import kernel_cache_dir; print('dir', kernel_cache_dir())"
    out = _finish(_start(code, _env(tmp_path / "cache", NUMBA_CACHE_DIR=str(tmp_path / "nb"))))
    assert Path(_value(out, "dir")).parent == tmp_path / "nb" / "starsplus"


@pytest.mark.slow
def test_unwritable_cache_root_still_runs(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("no folder can be made under a file, even by root")
    out = _finish(_start(KERNEL, _env(blocker / "cache")))
    assert _value(out, "size") == "1 1.5 3"
    assert Path(_value(out, "path")).name == "oracle" and "starsplus-numba-" in _value(out, "path")


def test_compile_notice_speaks_only_when_numba_compiles():
    from numba import njit as plain_njit

    from starsplus._compile.cache import compile_notice

    @plain_njit
    def twice(x):
        return 2 * x

    said: list[str] = []
    with compile_notice(said.append):
        assert twice(3) == 6
    assert len(said) == 2 and said[0].startswith("compiling the simulation kernels")
    assert said[1].startswith("compiled 1 kernel in ")
    said.clear()
    with compile_notice(said.append):
        assert twice(4) == 8  # compiled already: nothing to say
    assert said == []


def test_njit_borrowing_compiles_without_reference_counting():
    """A kernel of ``njit_borrowing`` touches no reference count (the point of it), computes what
    ``njit`` computes, and one that would allocate does not compile at all."""
    import numpy as np
    from numba.core.errors import NumbaError

    def total(a, b):
        s = 0.0
        for i in range(a.shape[0]):
            s += a[i] * b[i]
        return s

    plain, borrowing = _jitcache.njit(total), _jitcache.njit_borrowing()(total)
    a, b = np.arange(5.0), np.ones(5)
    assert borrowing(a, b) == plain(a, b) == 10.0
    ir = borrowing.inspect_llvm(borrowing.signatures[0])
    assert "NRT_incref" not in ir and "NRT_decref" not in ir

    @_jitcache.njit_borrowing()
    def allocates(n):
        return np.zeros(n)

    with pytest.raises(NumbaError):
        allocates(3)
