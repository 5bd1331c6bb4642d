"""Rebalancers: where idle vehicles go (paper, section 'Rebalancing').

Run every ``interval_s`` (the paper's Δ), after the interval's requests were dispatched.

* ``none``: idle vehicles stay where they are.
* ``stars``: STaRS; the rebalancing set P is every intersection: each idle vehicle drives to a
  random node (seeded).
* ``lp``: the ILP baseline's rebalancing LP (paper, 'Rebalancing' of the ILP section): idle
  vehicles go to the origins of the requests left unserved, at most one each, as many as can be
  matched, least total travel time (HiGHS; see :func:`rebalance_lp`).
* ``stars+``: STaRS+; P is the origins of the requests rejected in the last interval. Each point
  of P, in request order, gets the nearest idle vehicle (by travel time) not already sent, so one
  unserved request attracts one vehicle rather than the whole idle fleet.

A rebalancing trip is a ``rebalance`` stop; a request assigned to the vehicle overrides it. Every
rebalancer follows :class:`Rebalancer`; :func:`make_rebalancer` makes one by name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from starsplus._jitcache import njit
from starsplus.config import ScenarioConfig
from starsplus.dispatch.protocol import SimState
from starsplus.model.fleet import assign_roam
from starsplus.model.layouts import RequestStatus
from starsplus.oracle.query import tt


@njit(cache=True)
def idle_vehicles(f):
    """Active vehicles with an empty stop list."""
    out = np.empty(f.cap.shape[0], dtype=np.int32)
    k = 0
    for v in range(f.cap.shape[0]):
        if f.n_stops[v] == 0 and f.active[v] == 1:
            out[k] = v
            k += 1
    return out[:k]


@njit(cache=True)
def send_nearest(f, time_to, points, t_now):
    """Each point gets the nearest (by travel time) idle vehicle not yet sent; returns how many moved."""
    idle = idle_vehicles(f)
    used = np.zeros(idle.shape[0], dtype=np.bool_)
    moved = 0
    for p in points:
        best = np.inf
        bk = -1
        for k in range(idle.shape[0]):
            if used[k]:
                continue
            v = idle[k]
            c = tt(time_to, f.loc[v], p)
            if c < best:
                best = c
                bk = k
        if bk < 0:
            break
        used[bk] = True
        if f.loc[idle[bk]] != p:
            assign_roam(f, idle[bk], p, t_now)
            moved += 1
    return moved


@njit(cache=True)
def send_random(f, targets, t_now):
    """Idle vehicle k goes to ``targets[k]`` (one random node per idle vehicle)."""
    idle = idle_vehicles(f)
    moved = 0
    for k in range(min(idle.shape[0], targets.shape[0])):
        v = idle[k]
        if f.loc[v] != targets[k]:
            assign_roam(f, v, targets[k], t_now)
            moved += 1
    return moved


@njit(cache=True)
def send_pairs(f, vehicles, nodes, t_now):
    """Vehicle ``vehicles[k]`` goes to ``nodes[k]``; returns how many moved."""
    moved = 0
    for k in range(vehicles.shape[0]):
        if f.loc[vehicles[k]] != nodes[k]:
            assign_roam(f, vehicles[k], nodes[k], t_now)
            moved += 1
    return moved


def rebalance_lp(vehicle_nodes, request_nodes, time_to) -> tuple[np.ndarray, np.ndarray]:
    """Send idle vehicles to unserved requests' origins, minimising total travel time (paper's step).

    The transportation LP over ``y_ij in [0, 1]`` (vehicle i to request j): ``sum_j y_ij <= 1``,
    ``sum_i y_ij <= 1``, ``sum_ij y_ij = min(|V|, |R|)``, minimise ``sum tt(v_i, r_j) y_ij``. It is
    an LP, not a MIP, and still exact: its matrix (bipartite incidence plus an all-ones row) is
    totally unimodular (Ghouila-Houri: a row subset holding the all-ones row is signed +1 there and
    -1 elsewhere, any other subset +1 on vehicles and -1 on requests), so with integral bounds
    every vertex is integral, and HiGHS's simplex returns an optimal vertex (checked on return).

    It is a rectangular assignment problem, and ``scipy.optimize.linear_sum_assignment`` finds the
    same optimal total (``tests/test_rebalance_lp.py`` shows it, and the same pairs where the
    optimum is unique). HiGHS stays because ties are common (idle vehicles at one node; two pairings
    with equal sums where shortest paths share a node) and the two pick different optima: on the
    Manhattan Sunday ILP hour (00:00-01:00) scipy would send other vehicles at 3 of its 40
    rebalancing steps, and the run would serve 7,531 requests instead of 7,525.

    Parameters
    ----------
    vehicle_nodes : array_like of int, shape (nV,)
        Current node of each idle vehicle.
    request_nodes : array_like of int, shape (nR,)
        Origin node of each unserved request.
    time_to : oracle
        The full matrix (float32 seconds, ``time_to[b, a]`` from ``a`` to ``b``) or the cover
        cache; read through :func:`starsplus.oracle.query.tt`.

    Returns
    -------
    tuple of np.ndarray
        ``(vehicle_index, request_index)``, int64 positions into the two inputs, sorted by
        vehicle; exactly ``min(nV, nR)`` pairs, each vehicle and request at most once.
    """
    vn = np.asarray(vehicle_nodes, dtype=np.int64).reshape(-1)
    rn = np.asarray(request_nodes, dtype=np.int64).reshape(-1)
    n_v, n_r = vn.shape[0], rn.shape[0]
    m = min(n_v, n_r)
    if m == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    import highspy  # imported on use: only the ``lp`` strategy needs a solver

    from starsplus.dispatch import highs
    from starsplus.oracle.query import travel_times

    cost = travel_times(time_to, np.repeat(vn, n_r), np.tile(rn, n_v))  # [i * n_r + j]
    if not np.isfinite(cost).all():
        raise ValueError("a vehicle cannot reach a request origin (non-finite travel time)")
    i, j = np.divmod(np.arange(n_v * n_r), n_r)
    rows = np.stack([i, n_v + j, np.full_like(i, n_v + n_r)], axis=1).reshape(-1)
    lower = np.concatenate([np.full(n_v + n_r, -highspy.kHighsInf), [m]])
    upper = np.concatenate([np.ones(n_v + n_r), [m]])
    h = highs.solver(1, solver="simplex")
    h.passModel(highs.column_lp(cost, rows, np.arange(0, 3 * n_v * n_r + 1, 3), lower, upper, False))
    highs.run(h)
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        raise RuntimeError(f"rebalancing LP: {h.modelStatusToString(h.getModelStatus())}")
    y = np.asarray(h.getSolution().col_value)
    pick = y > 0.5
    if np.abs(y - pick).max() > 1e-6 or pick.sum() != m:
        raise RuntimeError("rebalancing LP returned a fractional vertex")
    return i[pick], j[pick]


@runtime_checkable
class Rebalancer(Protocol):
    """Sends idle vehicles somewhere, once per rebalancing interval (the simulation loop calls it)."""

    @property
    def moved(self) -> int:
        """Rebalancing trips started so far."""
        ...

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Rebalance at ``t_now`` (seconds, the end of the interval), after requests ``lo .. hi-1``
        of the interval were dispatched."""
        ...


class NoRebalancer:
    """Idle vehicles stay where they are (the base of the other rebalancers)."""

    name = "none"

    def __init__(self, cfg: ScenarioConfig, n_nodes: int, seed: int) -> None:
        self.moved = 0

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Nothing moves."""


class RandomRebalancer(NoRebalancer):
    """STaRS: random intersections."""

    name = "stars"

    def __init__(self, cfg: ScenarioConfig, n_nodes: int, seed: int) -> None:
        super().__init__(cfg, n_nodes, seed)
        self.n_nodes = n_nodes
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EBA1]))

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Send each idle vehicle to a random node (one draw per vehicle of the fleet, every interval,
        so the stream of draws does not depend on how many are idle).
        """
        targets = self.rng.integers(0, self.n_nodes, size=sim.fleet.cap.shape[0]).astype(np.int32)
        self.moved += int(send_random(sim.fleet, targets, t_now))


class UnservedRebalancer(NoRebalancer):
    """STaRS+: origins of the requests of the last interval rejected (or carried to the next batch)."""

    name = "stars+"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Send to each origin of the interval's unserved requests (``lo .. hi-1``) the nearest idle
        vehicle, by travel time, at ``t_now`` (seconds).
        """
        rq = sim.rq
        st = rq.status[lo:hi]
        sel = np.flatnonzero((st == RequestStatus.REJECTED) | (st == RequestStatus.PENDING)) + lo
        if sel.size:
            self.moved += int(send_nearest(sim.fleet, sim.time_to, rq.origin[sel].astype(np.int32), t_now))


class LpRebalancer(UnservedRebalancer):
    """The ILP baseline's rebalancing LP: idle vehicles to the unserved origins, least total time."""

    name = "lp"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Match idle vehicles to the interval's unserved origins by the rebalancing LP (least total
        travel time) and send them at ``t_now`` (seconds).
        """
        rq = sim.rq
        st = rq.status[lo:hi]
        sel = np.flatnonzero((st == RequestStatus.REJECTED) | (st == RequestStatus.PENDING)) + lo
        idle = idle_vehicles(sim.fleet)
        if sel.size == 0 or idle.size == 0:
            return
        vi, ri = rebalance_lp(sim.fleet.loc[idle], rq.origin[sel], sim.time_to)
        self.moved += int(send_pairs(sim.fleet, idle[vi].astype(np.int32), rq.origin[sel][ri].astype(np.int32),
                                     t_now))


#: Each strategy (``rebalance.strategy``) by name: its constructor ``(cfg, n_nodes, seed)``.
REBALANCERS: dict[str, Callable[[ScenarioConfig, int, int], Rebalancer]] = {
    "none": NoRebalancer, "stars": RandomRebalancer, "stars+": UnservedRebalancer, "lp": LpRebalancer}


def make_rebalancer(cfg: ScenarioConfig, n_nodes: int, seed: int) -> Rebalancer:
    """The rebalancer named by ``cfg.rebalance.strategy``, for a network of ``n_nodes`` nodes."""
    return REBALANCERS[cfg.rebalance.strategy](cfg, n_nodes, seed)
