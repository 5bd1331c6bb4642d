"""Keep numba's on-disk cache consistent with the sources, safely when many processes start at once.

numba's ``cache=True`` keys a cached kernel on the file that defines it, not on the files of the
kernels it calls and inlines: after an edit of ``model/fleet.py`` the cached ``greedy_window``
(defined in ``dispatch/greedy.py``) would silently keep running the old ``advance``. So the
package's kernels are cached in a folder keyed by a digest of *all* the package's sources::

    <cache root>/numba/<digest>/<sub-package>/      (cache root: starsplus.diskcache.cache_root)
    $NUMBA_CACHE_DIR/starsplus/<digest>/...          when the user set NUMBA_CACHE_DIR

An edit means a fresh folder, so nothing has to be deleted to stay consistent, and numba writes
its index and data files by atomic rename: processes that start at once share the folder safely.
Old folders (about 5 MB each) are pruned so that they do not pile up while one edits: each process
holds a shared lock (``fcntl.flock``) on ``<digest>.lock`` beside its folder for its whole life,
and a folder of other sources is removed only when it is not among the :data:`KEEP` most recently
used ones and its lock can be taken exclusively, i.e. when no process is using it.

The folder is chosen by a numba cache locator (:class:`PackageLocator`) that this module puts
first in numba's list when it is imported. Every module of the package that defines
``@njit(cache=True)`` kernels imports ``njit`` from here (``from starsplus._compile.cache import njit``,
which is numba's own ``njit``), so the locator is in place before its decorators run; ``import
starsplus`` does nothing. The digest is computed once per process, when the first cached kernel is
decorated. Files outside the package keep numba's usual locators.

Kernels that allocate nothing and are called per candidate or per stop (the insertion search, the
fleet's state updates) are decorated with :func:`njit_borrowing`: numba's ``njit`` without its
reference counting (NRT). A compiled call increfs every array argument on entry and decrefs it on
return (and an inlined helper does the same for the arrays passed to it, in its caller's loop):
atomic operations that were a quarter of a meeting-point run's time. Such a kernel borrows its
arrays from its caller, which keeps them alive; numba refuses to compile one that allocates.

Where the cache root cannot be written (a read-only home or ``$STARSPLUS_CACHE``), the kernels are
cached in a private temporary folder of the process, removed at exit: they compile once per process
and the run goes on. With ``NUMBA_CACHE_LOCATOR_CLASSES`` set, numba uses the user's list and
this module stays out of the way.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import functools
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from numba import njit
from numba.core import caching
from numba.core import config as numba_config

from starsplus.diskcache import cache_root, make_key

__all__ = ["PackageLocator", "compile_notice", "helper_compiled", "kernel_cache_dir", "njit", "njit_borrowing",
           "sources_digest"]

_ROOT = Path(__file__).resolve().parents[1]  # the package (this module is in starsplus/_compile)
_FORMAT = "numba-sources-v1"
KEEP = 8  #: folders of other sources kept (the most recently used), besides those in use
_IN_USE: list[int] = []  # the shared locks this process holds (the kernel releases them at exit)


def njit_borrowing(**options) -> Callable:
    """``njit(**options)`` without numba's reference counting, for kernels that allocate nothing
    (module docstring). ``_nrt`` is numba's own target option (``numba.core.options``); a kernel
    that needs the runtime fails to compile with it, so a wrong use cannot go unnoticed."""
    return njit(_nrt=False, **options)  # type: ignore[call-overload]


def sources_digest(root: Path = _ROOT) -> str:
    """A digest of every ``.py`` file under ``root``: their paths and their bytes.

    Parameters
    ----------
    root : Path
        The package folder (default: this package).

    Returns
    -------
    str
        16 hex digits (64 bits); it changes when any source file is edited, added or removed.
    """
    parts: list[bytes] = []
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).as_posix().encode()
        parts += [len(rel).to_bytes(4, "little"), rel, p.stat().st_size.to_bytes(8, "little"), p.read_bytes()]
    return make_key(_FORMAT, *parts, length=16)


@functools.cache
def kernel_cache_dir() -> Path:
    """The folder of this package's numba cache for the sources as they are (computed once per process).

    Returns
    -------
    Path
        ``$NUMBA_CACHE_DIR/starsplus/<digest>`` when numba's cache folder is set, else
        ``<cache root>/numba/<digest>`` (see :func:`starsplus.diskcache.cache_root`).
    """
    user_dir = getattr(numba_config, "CACHE_DIR", "")  # NUMBA_CACHE_DIR (set when numba's config is read)
    base = Path(user_dir) / "starsplus" if user_dir else cache_root() / "numba"
    digest = sources_digest()
    try:
        if _hold(base, digest):
            _prune(base, digest)
    except OSError:
        pass  # a cache root that cannot be written: the locator falls back to a private folder
    return base / digest


def _hold(base: Path, digest: str) -> bool:
    """Take a shared lock on ``<base>/<digest>.lock`` for the rest of the process; False without locks."""
    base.mkdir(parents=True, exist_ok=True)
    lock = base / f"{digest}.lock"
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False  # a pruner removed this lock file while we waited for it: take the new one
        except OSError:
            os.close(fd)
            return False  # no locks on this file system: never prune
        if same:
            break
        os.close(fd)
    os.utime(lock)  # the last use, which orders the folders for pruning
    _IN_USE.append(fd)
    return True


def _prune(base: Path, digest: str) -> None:
    """Remove the folders of other sources beyond the :data:`KEEP` most recently used, unless in use."""
    locks = [p for p in base.glob("*.lock") if p.stem != digest and re.fullmatch("[0-9a-f]{16}", p.stem)]
    locks.sort(key=lambda p: p.stat().st_mtime if p.exists() else 0.0, reverse=True)
    for lock in locks[KEEP:]:
        try:
            fd = os.open(lock, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # fails while any process holds it shared
            if os.fstat(fd).st_ino == os.stat(lock).st_ino:
                shutil.rmtree(base / lock.stem, ignore_errors=True)
                lock.unlink()  # while still locked: a process waiting on it sees the inode change
        except OSError:
            pass  # in use (or gone): keep it
        finally:
            os.close(fd)


@functools.cache
def _private_dir() -> Path:
    """A temporary folder of this process only, for when the cache root cannot be written."""
    path = Path(tempfile.mkdtemp(prefix="starsplus-numba-"))
    atexit.register(shutil.rmtree, path, True)
    return path


class PackageLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba cache locator for the kernels of this package: the digest-keyed folder (module docstring).

    Parameters
    ----------
    py_func : function
        The kernel's Python function.
    py_file : str
        Its source file.
    cache_path : str
        The folder its index (``.nbi``) and data (``.nbc``) files go to.
    """

    def __init__(self, py_func, py_file: str, cache_path: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = cache_path

    def get_cache_path(self) -> str:
        """The folder of this kernel's cache files."""
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file: str) -> PackageLocator | None:
        """The locator for a kernel of this package, or None (numba then tries its own locators)."""
        try:
            sub = Path(py_file).resolve().parent.relative_to(_ROOT)
        except (OSError, ValueError):
            return None  # not one of ours
        for base in (kernel_cache_dir, _private_dir):
            try:
                self = cls(py_func, py_file, str(base() / sub))
                self.ensure_cache_path()  # creates it and checks that it can be written
            except OSError:
                continue
            return self
        return None


def _register() -> None:
    names = vars(caching)
    impl = names.get("CacheImpl") or names["_CacheImpl"]  # the latter: its name before numba 0.61
    if PackageLocator not in impl._locator_classes:
        impl._locator_classes.insert(0, PackageLocator)


_register()


_HELPER = {"n": 0, "spent": 0.0}  # compilations reported by helper processes (starsplus._compile.ahead)


def helper_compiled(n: int, spent_s: float) -> None:
    """Count ``n`` kernels that a helper process compiled into the cache in ``spent_s`` seconds."""
    _HELPER["n"] += n
    _HELPER["spent"] += spent_s


@contextlib.contextmanager
def compile_notice(say: Callable[[str], None], every_s: float = 4.0) -> Iterator[None]:
    """Say so when numba compiles kernels inside the block (the first run after an install or an edit).

    A kernel loaded from the disk cache is not a compilation, so a warm run says nothing. The first
    compilation prints one line at once, so the pause that follows is explained; while compiling
    goes on, a line at most every ``every_s`` seconds names the kernel being compiled and the time so
    far; the end of the block prints how many kernels were compiled (here and in a helper process,
    :mod:`starsplus._compile.ahead`) and how long it took.
    """
    from numba.core import event

    pid = os.getpid()
    state = {"depth": 0, "n": 0, "t0": 0.0, "spent": 0.0, "first": 0.0, "said": 0.0}
    helper0 = dict(_HELPER)

    class _Listener(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            if os.getpid() != pid:
                return  # a forked helper: it prints nothing
            now = time.perf_counter()
            if state["depth"] == 0:
                if state["n"] == 0:
                    say("compiling the simulation kernels (numba; the first run of this version only, "
                        "later runs load them from the cache) ...")
                    state["first"] = state["said"] = now
                state["t0"] = now
                state["n"] += 1
            elif now - state["said"] >= every_s:
                name = getattr(getattr(ev.data.get("dispatcher"), "py_func", None), "__name__", "?")
                say(f"  ... compiling {name} ({now - state['first']:.0f} s so far)")
                state["said"] = now
            state["depth"] += 1

        def on_end(self, ev: event.Event) -> None:
            if os.getpid() != pid:
                return
            state["depth"] -= 1
            if state["depth"] == 0:
                state["spent"] += time.perf_counter() - state["t0"]

    listener = _Listener()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)
        if state["n"]:
            n_helper = _HELPER["n"] - helper0["n"]
            total = state["n"] + n_helper
            kernels = "kernel" if total == 1 else "kernels"
            helper_s = _HELPER["spent"] - helper0["spent"]
            helper = f", {n_helper} of them in a second process ({helper_s:.1f} s)" if n_helper else ""
            say(f"compiled {total} {kernels} in {state['spent']:.1f} s{helper} (cached for later runs)")
