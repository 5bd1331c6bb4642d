"""Compile the kernels of the rest of a run in a second process while this one compiles the dispatcher's.

On the first run of a version numba compiles each kernel on its first call, one after the other, so
a new user waits for all of them (about 20 s for the default scenario). The dispatcher's kernels
are the longest chain and come first; the others (bringing the fleet up to date, the rebalancer,
the candidate grid, the last vehicles' runs, the distances of the vehicle table) do not depend on
them. When those kernels are not in the on-disk cache yet, :func:`compile_ahead` forks a child
that calls each of them once on its copy-on-write copy of the state, which compiles them into the
shared cache (numba writes its cache files by atomic rename); the parent compiles the dispatcher
meanwhile and loads the rest from the cache. The child reports each stage (:data:`STAGES`) on a
pipe as it is done, so the parent waits only for the kernels it is about to call: the rebalancer's
and the fleet update's after the first interval's dispatch, the last vehicles' runs and the
vehicle table's at the end, which the child compiles while the parent simulates. On two cores this
takes their compile time off the first run.

The child first compiles, by signature (``Dispatcher.compile``, nothing is run), the two dispatcher
kernels the parent reaches last: STaRS+'s ``insert_pairs`` (reached after about 7 s of compiling,
the child needs about 6 s, so the child is forked before the initial vehicle grid is built, and
:func:`starsplus.dispatch.greedy.pair_insertion_types` gives the types of the dispatcher's call)
and ``apply_insertion``. When the parent gets there first it compiles the kernel itself: the same
result, only slower.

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
from typing import TYPE_CHECKING

from numba import typeof, types
from numba.core import event
from numba.core.compiler_lock import global_compiler_lock

from starsplus._jitcache import helper_compiled
from starsplus.dispatch.candidates import build_grid
from starsplus.dispatch.greedy import apply_insertion, pair_insertion_types
from starsplus.dispatch.insertion import insert_pairs
from starsplus.model.fleet import (
    advance_all,
    finish,
    leg_lengths,
    log_order,
    vehicle_legs,
)

if TYPE_CHECKING:
    from starsplus.dispatch.protocol import SimState
    from starsplus.sim.rebalance import Rebalancer
    from starsplus.types import Network

#: How long the parent waits for the child (seconds) before it kills it and compiles by itself.
WAIT_S = 120.0
#: What the child compiles, in this order, each reported on the pipe once done: the rebalancer's
#: kernels, the fleet update (``advance_all``: after the rebalancer, so that the parent's dispatcher,
#: which compiles ``advance`` early, has most likely put it in the cache by then), the last vehicles'
#: runs (``finish``) and the vehicle table's distances.
STAGES = ("rebalance", "advance", "finish", "legs")
_IN_CHILD = False


def _cached(kernel: object) -> bool:
    """True when numba has an on-disk cache index for ``kernel`` (or no cache to speak of)."""
    cache = getattr(kernel, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    return index is None or os.path.exists(index)


class CompileAhead:
    """The child compiling ahead (``pid`` None when there is none); :meth:`wait` before using its kernels.

    The child reports each stage it is done with (:data:`STAGES`, in that order) on a pipe, so the
    parent waits only for the kernels it is about to call and runs on while the child compiles
    those of the run's end.
    """

    def __init__(self, pid: int | None = None, report_fd: int | None = None) -> None:
        self.pid, self.report_fd = pid, report_fd
        self._done: set[str] = set()
        self._buf = b""

    def wait(self, stage: str | None = None, timeout_s: float = WAIT_S) -> None:
        """Wait until the child is done with ``stage`` (one of :data:`STAGES`; None: until it ends).

        Then that stage's kernels, and the earlier stages', are in the cache. A child still at work
        after ``timeout_s`` seconds is killed (the parent then compiles what is left by itself).
        """
        if stage is not None and stage not in STAGES:  # a misspelt stage would wait for the whole child
            raise ValueError(f"unknown compile-ahead stage {stage!r}; expected one of {STAGES}")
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


def compile_ahead(sim: SimState, rebalancer: Rebalancer, net: Network, t_first: float,
                  greedy: bool = False) -> CompileAhead:
    """Fork a child that compiles the fleet, rebalancer, grid and vehicle-table kernels (module docstring).

    Parameters
    ----------
    sim : SimState
        The state before the first interval (the child works on its copy).
    rebalancer : Rebalancer
        The run's rebalancer (its kernels are compiled by one call on the copy).
    net : Network
        The network (its edges, for the vehicle table's distances).
    t_first : float
        End of the first interval (seconds): the time the child brings its copy up to.
    greedy : bool
        The run dispatches with STaRS+ greedy: the child first compiles the insertion kernel that
        the parent's dispatcher reaches after about 7 s of compiling (by its signature, not a call).

    Returns
    -------
    CompileAhead
        Use it as a context manager around the run; call ``wait("advance")`` before the first fleet
        update and rebalancing, ``wait("finish")`` before the last vehicles' runs and ``wait()``
        before leaving the context (which kills a child still at work).
    """
    if (_IN_CHILD or not hasattr(os, "fork") or os.environ.get("STARSPLUS_COMPILE_AHEAD", "1") == "0"
            or (_cached(advance_all) and _cached(leg_lengths) and (not greedy or _cached(insert_pairs)))):
        return CompileAhead()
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
        return CompileAhead()
    if pid == 0:
        os.close(read_fd)
        _child(sim, rebalancer, net, t_first, greedy, write_fd)  # never returns
    os.close(write_fd)
    return CompileAhead(pid, read_fd)


def _child(sim: SimState, rebalancer: Rebalancer, net: Network, t_first: float, greedy: bool,
           report_fd: int) -> None:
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
        f, rq = sim.fleet, sim.rq
        # first what the parent's dispatcher reaches late (by signature: compiled, not run), in the
        # order it reaches them; then the rest, on the copy of the state
        if greedy and not _cached(insert_pairs):
            insert_pairs.compile(pair_insertion_types(f, rq, sim.time_to, sim.cand))
        if not _cached(apply_insertion):
            i64 = types.int64
            apply_insertion.compile((typeof(f), typeof(rq), i64, i64, i64, i64, types.float64))
        start, items = build_grid(sim.node_x, sim.node_y, f.loc, sim.grid.geom)
        sim.grid = sim.grid._replace(start=start, items=items)  # the parent builds its own after the fork
        # a few requests of the first interval count as unserved, so the rebalancer has targets
        rebalancer.rebalance(sim, t_first, 0, min(rq.time.shape[0], 16))
        os.write(report_fd, b"stage rebalance\n")
        advance_all(f, rq, sim.time_to, sim.next_hop_to, t_first)
        build_grid(sim.node_x, sim.node_y, f.loc, sim.grid.geom)
        os.write(report_fd, b"stage advance\n")
        finish(f, rq, sim.time_to, sim.next_hop_to)
        os.write(report_fd, b"stage finish\n")
        vehicle_legs(f, sim.next_hop_to, net.indptr, net.indices, net.length_m, log_order(f))
        os.write(report_fd, f"stage legs\ncompiled {counter.n} {time.perf_counter() - t0:.3f}\n".encode())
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
