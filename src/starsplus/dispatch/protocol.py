"""The dispatcher interface: what the simulation loop asks of every dispatcher, and what it hands them.

* :class:`SimState`: the simulation state a dispatcher (or a rebalancer) reads and updates in place.
  :class:`starsplus.sim.simulate.Simulation` satisfies it; it is a protocol here because the
  simulation loop sits above the dispatchers in the flow.
* :class:`Dispatcher`: ``dispatch_window`` for each rebalancing interval, ``close`` at the end of
  the day, and the per-batch records ``batches`` and times ``iterations`` the run reports.
* :class:`DispatcherBase`: the optional parts with their defaults (nothing to settle, no records),
  so a dispatcher that needs none of them writes ``dispatch_window`` only.

The dispatchers by name are in :mod:`starsplus.dispatch.registry`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from starsplus.dispatch.candidates import Grid
from starsplus.model.fleet import Fleet, RequestState
from starsplus.oracle.protocol import NextHops, TravelTimes
from starsplus.oracle.walking import MeetingPoints


class SimState(Protocol):
    """The simulation state dispatchers and rebalancers receive (arrays updated in place).

    Attributes
    ----------
    fleet : Fleet
        The vehicles (struct of arrays, :mod:`starsplus.model.fleet`).
    rq : RequestState
        The requests' state (status, assigned vehicle, times).
    time_to, next_hop_to : TravelTimes, NextHops
        The oracle's kernel views.
    node_x, node_y : np.ndarray
        Projected node coordinates, metres (float64, ``(n_nodes,)``).
    grid : Grid
        The vehicles bucketed by grid cell (rebuilt after every interval).
    params : np.ndarray
        Scenario scalars, float64, layout :data:`starsplus.model.layouts.PARAM_NAMES`.
    stats : np.ndarray
        Dispatch counters, int64, layout :data:`starsplus.model.layouts.STAT_NAMES`.
    cand : np.ndarray
        Scratch space for candidate vehicle ids, int32 ``(fleet size,)``.
    meeting_points : MeetingPoints
        The meeting-point sets of every node.
    """

    fleet: Fleet
    rq: RequestState
    time_to: TravelTimes
    next_hop_to: NextHops
    node_x: np.ndarray
    node_y: np.ndarray
    grid: Grid
    params: np.ndarray
    stats: np.ndarray
    cand: np.ndarray
    meeting_points: MeetingPoints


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

    def dispatch_window(self, sim: SimState, lo: int, hi: int, t_grid: float) -> None:
        """Assign or reject requests ``lo .. hi-1`` (see :class:`Dispatcher`)."""
        raise NotImplementedError

    def close(self, sim: SimState) -> None:
        """Nothing is held back: nothing to settle."""
