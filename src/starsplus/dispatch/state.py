"""The simulation state dispatchers and rebalancers receive: the protocol and the loop's implementation.

:class:`SimState` is what a dispatcher or a rebalancer may read and update (arrays, in place); the
simulation loop (:func:`starsplus.sim.simulate.simulate`) keeps a :class:`Simulation`, which
satisfies it and adds what only the loop and the run's tables use (the vehicles' initial nodes,
timings, the per-batch records). Both stand here, below the loop, so that dispatchers can name
the state they are handed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from starsplus.dispatch.candidates import Grid
from starsplus.model.fleet import Fleet, RequestState
from starsplus.oracle.protocol import NextHops, TravelTimes
from starsplus.oracle.walking import MeetingPoints

__all__ = ["SimState", "Simulation"]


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


@dataclass
class Simulation:
    """Everything the kernels need, in one place (what dispatchers and rebalancers receive: it
    satisfies :class:`SimState`)."""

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
    initial_node: np.ndarray
    meeting_points: MeetingPoints
    timings: dict[str, Any] = field(default_factory=dict)
    rebalanced: int = 0
    batch_log: list[dict[str, Any]] = field(default_factory=list)  # per-batch records of dispatchers that keep them (ILP)
    limits_from: dict[str, float] | None = None  # the dispatcher's, when the limits count from its decisions
