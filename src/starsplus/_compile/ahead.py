"""Compile the kernels a run calls later in a second process while this one compiles those it calls first.

On the first run of a version numba compiles each kernel on its first call, one after the other, so
a new user waits for all of them (about 20 s for the default scenario). The dispatcher's kernels
are the longest chain and come first; the others (bringing the fleet up to date, the rebalancer,
the candidate grid, the last vehicles' runs, the distances of the vehicle table) do not depend on
them. When those kernels are not in the on-disk cache yet, :func:`compile_ahead` forks a child
that runs the caller's *stages* in order: each calls some kernels once on the child's
copy-on-write copy of the state, or compiles them by signature, which puts them into the shared
cache (numba writes its cache files by atomic rename); the parent compiles the dispatcher
meanwhile and loads the rest from the cache. The child reports each stage on a pipe as it is done,
so the parent waits only for the kernels it is about to call. On two cores this takes their
compile time off the first run.

This module knows no kernel: the simulation loop (:func:`starsplus.sim.simulate.simulate`) passes
its stages, and a dispatcher adds its own first through its ``warmup`` hook
(:meth:`starsplus.dispatch.protocol.DispatcherBase.warmup`): STaRS+ compiles by signature the
insertion kernel its parent reaches after about 7 s of compiling (the child needs about 6 s, so it
is forked before the initial vehicle grid is built). When the parent gets to a kernel first it
compiles it itself: the same result, only slower.

The child writes nothing but cache files and ends with :func:`os._exit`; its output goes to
``/dev/null`` and any error in it is ignored (the parent then compiles those kernels itself, as it
would without the child). So results are the same whether or not the child ran. There is no child
where ``os.fork`` is missing, inside a child, or when the kernels are cached already (the warm
runs). ``STARSPLUS_COMPILE_AHEAD=0`` turns it off.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time
import warnings
from collections.abc import Callable, Sequence

from numba.core import event
from numba.core.compiler_lock import global_compiler_lock

from starsplus._compile.cache import helper_compiled

__all__ = ["CompileAhead", "Stage", "compile_ahead", "is_cached"]

#: How long the parent waits for the child (seconds) before it kills it and compiles by itself.
WAIT_S = 120.0
#: One stage of the child's work: a name the parent waits for, and what the child runs.
Stage = tuple[str, Callable[[], object]]
_IN_CHILD = False


def is_cached(kernel: object) -> bool:
    """True when numba has an on-disk cache index for ``kernel`` (or no cache to speak of)."""
    cache = getattr(kernel, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    return index is None or os.path.exists(index)


class CompileAhead:
    """The child compiling ahead (``pid`` None when there is none); :meth:`wait` before using its kernels.

    The child reports each stage it is done with (:attr:`stages`, in that order) on a pipe, so the
    parent waits only for the kernels it is about to call and runs on while the child compiles
    those of the run's end.
    """

    def __init__(self, stages: Sequence[str] = (), pid: int | None = None, report_fd: int | None = None) -> None:
        self.stages = tuple(stages)
        self.pid, self.report_fd = pid, report_fd
        self._done: set[str] = set()
        self._buf = b""

    def wait(self, stage: str | None = None, timeout_s: float = WAIT_S) -> None:
        """Wait until the child is done with ``stage`` (one of :attr:`stages`; None: until it ends).

        Then that stage's kernels, and the earlier stages', are in the cache. A child still at work
        after ``timeout_s`` seconds is killed (the parent then compiles what is left by itself).
        """
        if stage is not None and stage not in self.stages:  # a misspelt stage would wait for the whole child
            raise ValueError(f"unknown compile-ahead stage {stage!r}; expected one of {self.stages}")
        if self.pid is None or stage in self._done:
            return
        deadline = time.monotonic() + timeout_s
        try:
            while stage not in self._done:
                left = deadline - time.monotonic()
                if left <= 0 or not self._read(min(left, 0.05)):
                    self._end(kill=left <= 0)
                    return
        except BaseException:  # interrupted: the child must not outlive the run
            self._end(kill=True)
            raise

    def _read(self, timeout_s: float) -> bool:
        """Read what the child reported within ``timeout_s``; False once it closed the pipe (it ended)."""
        if self.report_fd is None:  # no reports to read: only whether the child ended
            if self.pid is not None and os.waitpid(self.pid, os.WNOHANG)[0] != 0:
                self.pid = None  # reaped
                return False
            time.sleep(timeout_s)
            return True
        if not select.select([self.report_fd], [], [], timeout_s)[0]:
            return True
        data = os.read(self.report_fd, 4096)
        if not data:
            return False
        *lines, self._buf = (self._buf + data).split(b"\n")
        for line in lines:
            words = line.decode().split()
            if words[:1] == ["stage"]:
                self._done.add(words[1])
            elif words[:1] == ["compiled"] and len(words) == 3:
                helper_compiled(int(words[1]), float(words[2]))
        return True

    def _end(self, kill: bool) -> None:
        pid, self.pid = self.pid, None
        if pid is not None:
            if kill:
                _kill(pid)
            else:
                os.waitpid(pid, 0)
        if self.report_fd is not None:
            os.close(self.report_fd)
            self.report_fd = None

    def __enter__(self) -> CompileAhead:
        return self

    def __exit__(self, *exc: object) -> None:
        self._end(kill=True)


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except OSError:
        pass


def compile_ahead(stages: Sequence[Stage], needed: bool = True) -> CompileAhead:
    """Fork a child that runs ``stages`` in order, compiling their kernels into the cache (module docstring).

    Parameters
    ----------
    stages : sequence of (str, callable)
        Each stage's name (what :meth:`CompileAhead.wait` takes) and what the child runs for it: calls
        of kernels on the child's copy of the state, or compilations by signature. An error ends
        the child quietly (the parent compiles what is left).
    needed : bool
        False when every kernel of the stages is cached already: no child then.

    Returns
    -------
    CompileAhead
        Use it as a context manager around the run; call ``wait(name)`` before calling a stage's
        kernels and ``wait()`` before leaving the context (which kills a child still at work).
    """
    names = [name for name, _ in stages]
    if _IN_CHILD or not needed or not hasattr(os, "fork") or os.environ.get("STARSPLUS_COMPILE_AHEAD", "1") == "0":
        return CompileAhead(names)
    read_fd, write_fd = os.pipe()
    try:
        # numba's compiler lock, held across the fork, guarantees no other thread is compiling
        # (its copy would stay locked in the child); Python >= 3.12 warns about fork with threads
        with global_compiler_lock, warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
    except OSError:
        os.close(read_fd)
        os.close(write_fd)
        return CompileAhead(names)
    if pid == 0:
        os.close(read_fd)
        _child(stages, write_fd)  # never returns
    os.close(write_fd)
    return CompileAhead(names, pid, read_fd)


def _child(stages: Sequence[Stage], report_fd: int) -> None:
    global _IN_CHILD
    _IN_CHILD = True
    try:
        null = os.open(os.devnull, os.O_RDWR)
        os.dup2(null, 1)
        os.dup2(null, 2)
        # fresh objects: another thread of the parent (a progress bar) may have held the old ones' locks
        sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (the process ends with os._exit)
        warnings.simplefilter("ignore")
        counter = _Counter()
        event.register("numba:compile", counter)
        t0 = time.perf_counter()
        for name, run in stages:
            run()
            os.write(report_fd, f"stage {name}\n".encode())
        os.write(report_fd, f"compiled {counter.n} {time.perf_counter() - t0:.3f}\n".encode())
    except BaseException:  # noqa: BLE001,S110 (a failed child changes nothing: the parent compiles)
        pass
    finally:
        os._exit(0)


class _Counter(event.Listener):
    """A numba event listener counting top-level compilations (``n``)."""

    def __init__(self) -> None:
        self.n = self.depth = 0

    def on_start(self, ev: event.Event) -> None:
        self.n += self.depth == 0
        self.depth += 1

    def on_end(self, ev: event.Event) -> None:
        self.depth -= 1
