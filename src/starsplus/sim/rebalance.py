"""Rebalancers: where idle vehicles go (paper, section 'Rebalancing').

Run every ``interval_s`` (the paper's Δ), after the interval's requests were dispatched.

* ``none``: idle vehicles stay where they are.
* ``stars``: STaRS; the rebalancing set P is every intersection: each idle vehicle drives to a
  random node (seeded).
* ``lp``: the ILP baseline's rebalancing LP (paper, 'Rebalancing' of the ILP section): idle
  vehicles go to the origins of the requests left unserved, at most one each, as many as can be
  matched, least total travel time (HiGHS; see :func:`starsplus.dispatch.ilp.assign.rebalance_lp`).
* ``stars+``: STaRS+; P is the origins of the requests rejected in the last interval. Each point
  of P, in request order, gets the nearest idle vehicle (by travel time) not already sent, so one
  unserved request attracts one vehicle rather than the whole idle fleet.

A rebalancing trip is a ``rebalance`` stop; a request assigned to the vehicle overrides it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from starsplus.model.fleet import assign_roam
from starsplus.model.layouts import PENDING, REJECTED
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


class NoRebalancer:
    name = "none"

    def __init__(self, cfg, n_nodes: int, seed: int) -> None:
        self.moved = 0

    def rebalance(self, sim, t_now: float, lo: int, hi: int) -> None:
        return None


class RandomRebalancer(NoRebalancer):
    """STaRS: random intersections."""

    name = "stars"

    def __init__(self, cfg, n_nodes: int, seed: int) -> None:
        super().__init__(cfg, n_nodes, seed)
        self.n_nodes = n_nodes
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EBA1]))

    def rebalance(self, sim, t_now: float, lo: int, hi: int) -> None:
        targets = self.rng.integers(0, self.n_nodes, size=sim.fleet.cap.shape[0]).astype(np.int32)
        self.moved += int(send_random(sim.fleet, targets, t_now))


class UnservedRebalancer(NoRebalancer):
    """STaRS+: origins of the requests of the last interval rejected (or carried to the next batch)."""

    name = "stars+"

    def rebalance(self, sim, t_now: float, lo: int, hi: int) -> None:
        rq = sim.rq
        st = rq.status[lo:hi]
        sel = np.flatnonzero((st == REJECTED) | (st == PENDING)) + lo
        if sel.size:
            self.moved += int(send_nearest(sim.fleet, sim.time_to, rq.origin[sel].astype(np.int32), t_now))


class LpRebalancer(UnservedRebalancer):
    """The ILP baseline's rebalancing LP: idle vehicles to the unserved origins, least total time."""

    name = "lp"

    def rebalance(self, sim, t_now: float, lo: int, hi: int) -> None:
        from starsplus.dispatch.ilp.assign import (
            rebalance_lp,  # HiGHS is imported on use
        )

        rq = sim.rq
        st = rq.status[lo:hi]
        sel = np.flatnonzero((st == REJECTED) | (st == PENDING)) + lo
        idle = idle_vehicles(sim.fleet)
        if sel.size == 0 or idle.size == 0:
            return
        vi, ri = rebalance_lp(sim.fleet.loc[idle], rq.origin[sel], sim.time_to)
        self.moved += int(send_pairs(sim.fleet, idle[vi].astype(np.int32), rq.origin[sel][ri].astype(np.int32),
                                     t_now))


REBALANCERS = {"none": NoRebalancer, "stars": RandomRebalancer, "stars+": UnservedRebalancer, "lp": LpRebalancer}


def make_rebalancer(cfg, n_nodes: int, seed: int):
    return REBALANCERS[cfg.rebalance.strategy](cfg, n_nodes, seed)
