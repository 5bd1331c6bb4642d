"""Rebalancers: where idle vehicles go (paper, section 'Rebalancing').

Run at the end of every update interval of ``interval_s`` seconds (the paper's Δ), after the
interval's requests were dispatched and every vehicle was brought up to the interval's end.

The paper's rebalancers (the defaults) are *vehicle-triggered*: "Once a vehicle gets idle during
the update process, the rebalancing process is triggered. This process searches the rebalancing
set P and picks the closest destination to the vehicle's current location as its next
destination. If P is empty, the vehicle is kept idle at the location of its last stop." A vehicle
*gets idle* when its stop list empties in the interval just simulated: after it dropped off a
rider, came back online after a shift, or (``rebalance.trigger = "any-stop"``, the default)
reached the end of a rebalancing trip. The paper does not say whether that last case triggers;
it is the reading that fits its STaRS row (random roaming drives 2.4x the miles of no
rebalancing, which one random trip per dropoff would not); ``"dropoff"`` leaves a vehicle at its
rebalancing destination. A vehicle idle for longer is not sent. It is sent at the interval's end
(at most Δ after it got idle: the update process runs per interval here, the clock's step).

* ``none``: idle vehicles stay where they are.
* ``stars``: STaRS; P is every intersection: each vehicle that got idle drives to a random node
  (seeded; one draw per vehicle of the fleet per interval, so the draws do not depend on how many
  got idle).
* ``stars+``: STaRS+; P is the origins of the requests of the last interval left unserved
  (rejected, or carried to the next batch). Vehicles that got idle are taken in the order they got
  idle (then by id); each picks the point of P closest to it by travel time. The paper does not say
  whether a point is used up once a vehicle takes it: ``rebalance.consume_points = true`` (the
  default) removes it, so one unserved request attracts one vehicle; ``false`` lets every vehicle
  that got idle go to its closest point (``docs/benchmarks.md`` measures both).
* ``lp``: the ILP baseline's rebalancing LP (paper, 'Rebalancing' of the ILP section): all idle
  vehicles are matched to the origins of the requests left unserved, at most one each, as many as
  can be matched, least total travel time (HiGHS; see :func:`rebalance_lp`).

Earlier versions of starsplus rebalanced every idle vehicle at every interval, however long it had
been idle; they stay as named options, much stronger than the paper's:

* ``stars-all-idle``: every idle vehicle drives to a random node every interval.
* ``stars+-all-idle``: each origin of the interval's unserved requests, in request order, gets the
  nearest idle vehicle (by travel time) not already sent.

A rebalancing trip is a ``rebalance`` stop; a request assigned to the vehicle overrides it. Every
rebalancer follows :class:`Rebalancer`; :func:`make_rebalancer` makes one by name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from starsplus._compile.cache import njit
from starsplus._sort import lex_order
from starsplus.config import ScenarioConfig
from starsplus.dispatch.protocol import SimState
from starsplus.dispatch.registry import Registry
from starsplus.model.fleet import K_DROPOFF, K_IDLE, K_ROAM, assign_roam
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
def got_idle(f, t_lo, t_hi, after_roam):
    """Vehicles that got idle in ``(t_lo, t_hi]`` (seconds), in the order they got idle.

    Got idle: active, an empty stop list, and the last stop reached a dropoff, the end of an
    offline window (logged 'idle') or, with ``after_roam``, the end of a rebalancing trip, at a
    time in the interval. Ties of time go to the lower id.
    """
    out = np.empty(f.cap.shape[0], dtype=np.int32)
    when = np.empty(f.cap.shape[0])
    k = 0
    for v in range(f.cap.shape[0]):
        if f.n_stops[v] != 0 or f.active[v] != 1:
            continue
        t = f.t_loc[v]
        if t <= t_lo or t > t_hi:
            continue
        kind = f.log_kind[f.last_log[v]]
        if kind == K_DROPOFF or kind == K_IDLE or (after_roam and kind == K_ROAM):
            out[k] = v
            when[k] = t
            k += 1
    order = lex_order(when[:k].copy(), out[:k].copy())  # ids ascending: equal times keep the id order
    ids = np.empty(k, dtype=np.int32)
    for q in range(k):
        ids[q] = out[order[q]]
    return ids


@njit(cache=True)
def send_to_closest(f, time_to, vehicles, points, consume, t_now):
    """Each vehicle, in order, goes to the point closest to it (travel time; ties to the first point).

    With ``consume`` a point taken is removed from the set. A vehicle already at its point stays
    (and takes it). Returns how many vehicles started a rebalancing trip.

    Parameters
    ----------
    f : Fleet
        The fleet; a vehicle sent gets a rebalancing stop
        (:func:`~starsplus.model.fleet.assign_roam`).
    time_to : oracle
        The travel times (:func:`starsplus.oracle.query.tt`).
    vehicles : int32 array
        The idle vehicles to send, in order (:func:`got_idle`: in the order they got
        idle).
    points : int32 array
        The rebalancing set's nodes (:func:`unserved_origins`).
    consume : bool
        A point taken is removed (``rebalance.consume_points``).
    t_now : float, s
        When the vehicles leave (the interval's end).

    Returns
    -------
    int
        How many vehicles started a rebalancing trip.
    """
    used = np.zeros(points.shape[0], dtype=np.bool_)
    left = points.shape[0]
    moved = 0
    for v in vehicles:
        if left == 0:
            break
        best = np.inf
        bp = -1
        for q in range(points.shape[0]):
            if used[q]:
                continue
            c = tt(time_to, f.loc[v], points[q])
            if c < best:
                best = c
                bp = q
        if bp < 0:
            continue  # no point reachable from this vehicle
        if consume:
            used[bp] = True
            left -= 1
        if f.loc[v] != points[bp]:
            assign_roam(f, v, points[bp], t_now)
            moved += 1
    return moved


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
        self.dt = cfg.rebalance.interval_s
        self.consume = cfg.rebalance.consume_points
        self.after_roam = cfg.rebalance.trigger == "any-stop"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Nothing moves."""

    def _t_lo(self, t_now: float) -> float:
        """Start of the interval that ends at ``t_now``, computed as the loop computes it (``k * Δ``)."""
        return (round(t_now / self.dt) - 1) * self.dt


def unserved_origins(sim: SimState, lo: int, hi: int) -> np.ndarray:
    """Origins (int32 nodes) of the requests ``lo .. hi-1`` left unserved: rejected, or carried over."""
    st = sim.rq.status[lo:hi]
    sel = np.flatnonzero((st == RequestStatus.REJECTED) | (st == RequestStatus.PENDING)) + lo
    return sim.rq.origin[sel].astype(np.int32)


class RandomRebalancer(NoRebalancer):
    """STaRS (the paper's): each vehicle that got idle in the interval goes to a random intersection."""

    name = "stars"

    def __init__(self, cfg: ScenarioConfig, n_nodes: int, seed: int) -> None:
        super().__init__(cfg, n_nodes, seed)
        self.n_nodes = n_nodes
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EBA1]))

    def _targets(self, sim: SimState) -> np.ndarray:
        """One random node per vehicle of the fleet (drawn every interval, so the stream of draws
        does not depend on how many vehicles are idle)."""
        n_vehicles = int(sim.fleet.cap.shape[0])
        return np.asarray(self.rng.integers(0, self.n_nodes, size=n_vehicles), dtype=np.int32)

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Send each vehicle that got idle in ``(t_now - Δ, t_now]`` to its random node."""
        targets = self._targets(sim)
        vehicles = got_idle(sim.fleet, self._t_lo(t_now), t_now, self.after_roam)
        self.moved += int(send_pairs(sim.fleet, vehicles, targets[vehicles], t_now))


class RandomAllIdleRebalancer(RandomRebalancer):
    """STaRS as earlier versions did it: every idle vehicle to a random node, every interval."""

    name = "stars-all-idle"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Send each idle vehicle to a random node."""
        self.moved += int(send_random(sim.fleet, self._targets(sim), t_now))


class UnservedRebalancer(NoRebalancer):
    """STaRS+ (the paper's): each vehicle that got idle goes to the closest unserved origin of the
    last interval."""

    name = "stars+"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Send the vehicles that got idle in ``(t_now - Δ, t_now]`` to the closest origins of the
        interval's unserved requests (``lo .. hi-1``), used up per ``rebalance.consume_points``."""
        points = unserved_origins(sim, lo, hi)
        if points.size:
            vehicles = got_idle(sim.fleet, self._t_lo(t_now), t_now, self.after_roam)
            self.moved += int(send_to_closest(sim.fleet, sim.time_to, vehicles, points, self.consume, t_now))


class UnservedAllIdleRebalancer(NoRebalancer):
    """STaRS+ as earlier versions did it: the nearest idle vehicle, however long idle, to each
    unserved origin of the interval."""

    name = "stars+-all-idle"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Send to each origin of the interval's unserved requests (``lo .. hi-1``) the nearest idle
        vehicle, by travel time, at ``t_now`` (seconds).
        """
        points = unserved_origins(sim, lo, hi)
        if points.size:
            self.moved += int(send_nearest(sim.fleet, sim.time_to, points, t_now))


class LpRebalancer(NoRebalancer):
    """The ILP baseline's rebalancing LP: idle vehicles to the unserved origins, least total time."""

    name = "lp"

    def rebalance(self, sim: SimState, t_now: float, lo: int, hi: int) -> None:
        """Match idle vehicles to the interval's unserved origins by the rebalancing LP (least total
        travel time) and send them at ``t_now`` (seconds).
        """
        points = unserved_origins(sim, lo, hi)
        idle = idle_vehicles(sim.fleet)
        if points.size == 0 or idle.size == 0:
            return
        vi, ri = rebalance_lp(sim.fleet.loc[idle], points, sim.time_to)
        self.moved += int(send_pairs(sim.fleet, idle[vi].astype(np.int32), points[ri], t_now))


#: Each strategy (``rebalance.strategy``) by name: its constructor ``(cfg, n_nodes, seed)``; extended
#: by :func:`register_rebalancer` and the entry points of ``starsplus.rebalancers``.
REBALANCERS: Registry[Callable[[ScenarioConfig, int, int], Rebalancer]] = Registry(
    "starsplus.rebalancers", "rebalance.strategy",
    {"none": NoRebalancer, "stars": RandomRebalancer, "stars+": UnservedRebalancer, "lp": LpRebalancer,
     "stars-all-idle": RandomAllIdleRebalancer, "stars+-all-idle": UnservedAllIdleRebalancer})


def register_rebalancer(name: str, factory: Callable[[ScenarioConfig, int, int], Rebalancer]) -> None:
    """Make ``rebalance.strategy = name`` build ``factory(cfg, n_nodes, seed)``."""
    REBALANCERS[name] = factory


def make_rebalancer(cfg: ScenarioConfig, n_nodes: int, seed: int) -> Rebalancer:
    """The rebalancer named by ``cfg.rebalance.strategy``, for a network of ``n_nodes`` nodes."""
    return REBALANCERS[cfg.rebalance.strategy](cfg, n_nodes, seed)
