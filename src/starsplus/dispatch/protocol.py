"""The dispatcher interface: what the simulation loop asks of every dispatcher, and what it hands them.

* :class:`SimState`: the simulation state a dispatcher (or a rebalancer) reads and updates in place
  (:mod:`starsplus.dispatch.state`, with :class:`~starsplus.dispatch.state.Simulation`, the state
  the loop keeps, which satisfies it).
* :class:`Dispatcher`: ``dispatch_window`` for each rebalancing interval, ``close`` at the end of
  the day, and the per-batch records ``batches`` and times ``iterations`` the run reports.
* :class:`DispatcherBase`: the optional parts with their defaults (nothing to settle, no records),
  so a dispatcher that needs none of them writes ``dispatch_window`` only.

The dispatchers by name are in :mod:`starsplus.dispatch.registry`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

from starsplus.dispatch.state import SimState


@runtime_checkable
class Dispatcher(Protocol):
    """Assigns (or rejects) requests, one rebalancing interval at a time."""

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """Assign or reject requests ``lo .. hi-1``, whose decision times fall in the interval that
        started at ``t_grid`` (seconds)."""
        ...

    def close(self, sim: SimState) -> None:
        """End of the day: settle the requests still held back (batch carry-over)."""
        ...

    @property
    def batches(self) -> Sequence[dict[str, Any]]:
        """One record per batch (counts, step times in ``*_s``, ``ilp_status``, ``mip_gap``), for
        ``batches.parquet``; empty for dispatchers that keep none."""
        ...

    @property
    def iterations(self) -> Sequence[float]:
        """Computation time of each batch, seconds (the paper's t_iteration); empty for
        dispatchers that do not batch."""
        ...


class DispatcherBase:
    """Defaults of the optional parts of :class:`Dispatcher`: no requests held back, no records.

    Subclasses write ``dispatch_window``; those that keep records assign lists to ``batches`` or
    ``iterations`` in ``__init__`` (the empty tuples here are shared, so never appended to).
    """

    batches: Sequence[dict[str, Any]] = ()
    iterations: Sequence[float] = ()
    #: optional: the requests (index range ``lo, hi``) the last ``dispatch_window`` decided, when they are
    #: not that interval's own (a batch decided one interval late); the rebalancer reads what they left
    #: unserved. None: the interval's own requests
    decided: tuple[int, int] | None = None
    #: optional: where the requests' pickup and total-delay limits count from when not from their request
    #: time, for run.json (``resolved.limits_from``) and the audit: ``{"interval_s", "compute_delay_s",
    #: "intervals"}``, the limits counting from ``(floor((t + compute_delay_s) / interval_s) + intervals) *
    #: interval_s`` for a request made at ``t``. None: from the request time
    limits_from: dict[str, float] | None = None

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """Assign or reject requests ``lo .. hi-1`` (see :class:`Dispatcher`)."""
        raise NotImplementedError

    def close(self, sim: SimState) -> None:
        """Nothing is held back: nothing to settle."""

    def warmup(self, sim: SimState) -> Callable[[], object] | None:
        """What a second process may compile for this dispatcher while the first compiles as it goes.

        Called once, before the first interval, on a run whose kernels are not all in numba's cache
        yet: the job returned runs in a forked child (:mod:`starsplus._compile.ahead`), first, on
        its copy of ``sim``; it should compile, by signature, the kernels this dispatcher reaches
        last. Optional (the loop calls it only where it exists); None: nothing to compile ahead
        (the default, and a dispatcher whose kernels are cached).
        """
        return None


__all__ = ["Dispatcher", "DispatcherBase", "SimState"]
