"""What a dispatcher written in plain Python needs, in a few calls on the simulation state.

A dispatcher is any object with ``dispatch_window(sim, lo, hi, t_grid)`` (and optionally
``close(sim)``, ``batches``, ``iterations``: :class:`~starsplus.dispatch.protocol.DispatcherBase`
has the defaults); pass an instance to :func:`starsplus.api.simulate` (``dispatcher=``). The
state ``sim`` is arrays updated in place (:class:`~starsplus.dispatch.protocol.SimState`); these
helpers read it and make the only two decisions a dispatcher makes, to assign a request to a
vehicle or to reject it, with the simulator's own kernels, so the vehicles then drive, log and get
audited exactly as with the built-in dispatchers. Slower than a compiled dispatcher, not less
correct: every served request still passes the audit's constraints.
"""

from __future__ import annotations

import numpy as np

from starsplus.dispatch.greedy import apply_insertion, reject
from starsplus.dispatch.protocol import DispatcherBase, SimState
from starsplus.model.fleet import K_ROAM
from starsplus.model.layouts import P_CRUN
from starsplus.oracle.query import travel_times
from starsplus.types import RejectReason

__all__ = ["DispatcherBase", "RejectReason", "assign", "decision_time", "idle_vehicles", "reject_request",
           "times_to"]


def decision_time(sim: SimState, r: int) -> float:
    """When request ``r`` is decided: its request time plus the computation delay C_run (seconds)."""
    return float(sim.rq.time[r] + sim.params[P_CRUN])


def idle_vehicles(sim: SimState) -> np.ndarray:
    """The active vehicles with no rider to serve (int64 ids): an empty stop list, or only a
    rebalancing trip (which :func:`assign` overrides where the vehicle is)."""
    f = sim.fleet
    roaming = (f.n_stops == 1) & (f.s_kind[:, 0] == K_ROAM)
    return np.flatnonzero(((f.n_stops == 0) | roaming) & (f.active == 1))


def times_to(sim: SimState, vehicles: np.ndarray, node: int, t_now: float) -> np.ndarray:
    """When each of ``vehicles`` (idle ones) can be at ``node``, leaving at ``t_now`` at the earliest (s)."""
    f = sim.fleet
    target = np.full(vehicles.shape[0], node, dtype=f.loc.dtype)
    return np.maximum(f.t_loc[vehicles], t_now) + travel_times(sim.time_to, f.loc[vehicles], target)


def assign(sim: SimState, r: int, v: int, t_now: float, pickup_at: int = 0, dropoff_at: int = 0) -> None:
    """Give request ``r`` to vehicle ``v`` at ``t_now``: its pickup inserted at position ``pickup_at``
    of the vehicle's stop list and its dropoff at ``dropoff_at`` (positions in the list before the
    insertion; ``0, 0`` for an idle vehicle: go there now). The dispatcher has checked the
    constraints; the audit checks them again."""
    apply_insertion(sim.fleet, sim.rq, int(v), int(pickup_at), int(dropoff_at), int(r), float(t_now))


def reject_request(sim: SimState, r: int, reason: RejectReason = RejectReason.NO_VEHICLE_IN_RANGE) -> None:
    """Reject request ``r`` with ``reason`` (``requests.parquet``'s ``reject_reason``)."""
    reject(sim.rq, int(r), int(reason))
