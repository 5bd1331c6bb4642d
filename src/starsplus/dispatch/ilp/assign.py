"""Assignment step of the RTV-graph method (Alonso-Mora et al. 2017), as in the STaRS+ ILP baseline.

A batch has ``n_req`` requests and ``n_veh`` vehicles (local indices). The RTV graph gives ``E``
trip-vehicle edges: edge ``e`` assigns trip ``T_e`` (1..4 requests) to vehicle ``v_e`` at cost
``c_e >= 0`` seconds. With a binary ``eps_e`` per edge and a binary ``x_k`` per request ("ignored"):

    minimise    sum_e c_e eps_e + sum_k c_ko x_k
    subject to  sum_{e: v_e = j} eps_e <= 1                  for every vehicle j
                sum_{e: k in T_e} eps_e + x_k = 1            for every request k

``c_ko`` (``ignore_penalty``) must exceed every edge cost: then taking any edge whose vehicle and
requests are all free lowers the objective, so the optimum is a maximal assignment (no idle
vehicle with a serviceable free trip). The priority is soft, not lexicographic: an assignment
serving one more request wins unless its edges cost ``c_ko`` more in total; 1e5 s is far above any
realistic pooled delay. The all-ignored point (every ``x_k = 1``) is always feasible.

Solver: HiGHS through ``highspy`` (MIT, the solver scipy bundles, no licence server, a good
open-source MIP code with a warm-start API): the model is passed in one column-wise sparse ``HighsLp`` (E can be 100k+), warm-started with the greedy
assignment of Alonso-Mora et al. (HiGHS checks the start and keeps it as incumbent, so even a
time-out returns a solution at least as good as greedy), single-threaded with a fixed seed so the
result is reproducible when the solve ends on the gap rather than on the clock.

The paper's rebalancing step, a transportation LP also solved with HiGHS, is
:func:`starsplus.sim.rebalance.rebalance_lp`; both use the HiGHS set-up of
:mod:`starsplus.dispatch.highs`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import highspy
import numpy as np

from starsplus._jitcache import njit
from starsplus.dispatch import highs

_STATUS = {highspy.HighsModelStatus.kOptimal: "optimal", highspy.HighsModelStatus.kTimeLimit: "time_limit"}


@dataclass(frozen=True)
class AssignmentResult:
    """Outcome of :func:`solve_assignment`.

    Attributes
    ----------
    chosen : np.ndarray
        int64, sorted indices of the chosen edges; requests in no chosen trip are ignored.
    objective : float
        Cost of ``chosen`` in seconds: edge costs plus ``ignore_penalty`` per ignored request.
    status : str
        ``"optimal"`` (within ``mip_rel_gap``), ``"time_limit"`` (HiGHS's incumbent at the time
        limit), another HiGHS stop reason, or ``"greedy"`` (HiGHS had nothing better than greedy).
    mip_gap : float
        Relative gap ``(objective - dual bound) / objective`` as HiGHS reports it (0 when proved
        optimal; at most ``mip_rel_gap`` when ``status == "optimal"``; ``inf`` without a bound).
        Relative to the whole objective, penalties included.
    solve_s : float
        Wall seconds of the whole call (validation, greedy, model build, HiGHS).
    n_edges, n_requests : int
        Size of the instance (``E`` and ``n_req``).
    """

    chosen: np.ndarray
    objective: float
    status: str
    mip_gap: float
    solve_s: float
    n_edges: int
    n_requests: int


def _validate(trips, edge_vehicle, edge_cost, n_req: int, n_veh: int):
    """Normalised (trips sorted per row, int64; vehicles int64; costs float64); raises ValueError."""
    ev = np.asarray(edge_vehicle, dtype=np.int64).reshape(-1)
    ec = np.asarray(edge_cost, dtype=np.float64).reshape(-1)
    n_e = ev.shape[0]
    tr = np.asarray(trips, dtype=np.int64)
    tr = tr.reshape(0, 0) if tr.size == 0 and n_e == 0 else tr
    if tr.ndim != 2 or tr.shape[0] != n_e or ec.shape[0] != n_e or (n_e and tr.shape[1] == 0):
        raise ValueError(f"trips {tr.shape}, edge_vehicle {ev.shape}, edge_cost {ec.shape} disagree")
    if n_e == 0:
        return tr, ev, ec
    tr = np.sort(np.where(tr < 0, -1, tr), axis=1)
    if tr.max() >= n_req or (tr[:, -1] < 0).any():
        raise ValueError("a trip is empty or names a request outside 0..n_req-1")
    if ((tr[:, 1:] == tr[:, :-1]) & (tr[:, 1:] >= 0)).any():
        raise ValueError("a trip names the same request twice")
    if ev.min() < 0 or ev.max() >= n_veh:
        raise ValueError("edge_vehicle outside 0..n_veh-1")
    if not np.isfinite(ec).all() or ec.min() < 0:
        raise ValueError("edge costs must be finite and >= 0")
    return tr, ev, ec


@njit(cache=True)
def _greedy_kernel(order, trips, ev, n_req, n_veh):
    veh_used = np.zeros(n_veh, dtype=np.bool_)
    req_used = np.zeros(n_req, dtype=np.bool_)
    out = np.empty(min(order.shape[0], n_veh), dtype=np.int64)
    n, left = 0, n_req
    for e in order:
        if n == out.shape[0] or left == 0:
            break
        if veh_used[ev[e]]:
            continue
        ok = True
        for r in trips[e]:
            ok = ok and (r < 0 or not req_used[r])
        if not ok:
            continue
        veh_used[ev[e]] = True
        for r in trips[e]:
            if r >= 0:
                req_used[r] = True
                left -= 1
        out[n] = e
        n += 1
    return np.sort(out[:n])


def _greedy(tr, ev, ec, n_req, n_veh) -> np.ndarray:
    if ev.shape[0] == 0:
        return np.empty(0, dtype=np.int64)
    size = (tr >= 0).sum(axis=1)
    order = np.lexsort((ec, -size))  # stable: ties on (size, cost) keep edge index order
    return _greedy_kernel(order, np.ascontiguousarray(tr), ev, n_req, n_veh)


def greedy_assignment(trips, edge_vehicle, edge_cost, n_req: int, n_veh: int) -> np.ndarray:
    """Alonso-Mora et al.'s greedy assignment (the ILP's warm start).

    Edges are visited by trip size (descending), then cost (ascending), then edge index; an edge is
    taken when its vehicle and all its requests are still free.

    Parameters
    ----------
    trips : array_like of int, shape (E, K)
        Request indices of each edge's trip, padded with -1.
    edge_vehicle : array_like of int, shape (E,)
        Vehicle index of each edge.
    edge_cost : array_like of float, shape (E,)
        Cost of each edge in seconds (>= 0).
    n_req, n_veh : int
        Number of requests and vehicles of the batch.

    Returns
    -------
    np.ndarray
        int64, sorted indices of the chosen edges (each vehicle and request at most once).
    """
    tr, ev, ec = _validate(trips, edge_vehicle, edge_cost, n_req, n_veh)
    return _greedy(tr, ev, ec, n_req, n_veh)


def _check_feasible(chosen, tr, ev, n_req, n_veh) -> None:
    reqs = tr[chosen].reshape(-1)
    if (np.bincount(ev[chosen], minlength=n_veh) > 1).any() or (
        np.bincount(reqs[reqs >= 0], minlength=n_req) > 1
    ).any():
        raise RuntimeError("assignment violates a vehicle or request constraint")


def _objective(chosen, tr, ec, n_req, penalty) -> float:
    served = int((tr[chosen] >= 0).sum())
    return float(ec[chosen].sum()) + penalty * (n_req - served)


# Measured on RTV instances of the busiest Manhattan hours at the paper's demand (50k-100k edges):
# presolve and the sub-MIP / reduced-cost / feasibility-jump heuristics took 70-85% of HiGHS's
# time without improving the (proven optimal) result; without them a batch solves 3-8x faster.
TUNED = {"presolve": "off", "mip_heuristic_run_rins": False, "mip_heuristic_run_rens": False,
         "mip_heuristic_run_root_reduced_cost": False, "mip_heuristic_run_feasibility_jump": False}


def solve_assignment(
    trips,
    edge_vehicle,
    edge_cost,
    n_req: int,
    n_veh: int,
    *,
    ignore_penalty: float = 1e5,
    time_limit_s: float = 20.0,
    mip_rel_gap: float = 1e-4,
    threads: int = 1,
    warm_start: bool = True,
) -> AssignmentResult:
    """Solve the RTV assignment ILP (module docstring) with HiGHS.

    Parameters
    ----------
    trips, edge_vehicle, edge_cost, n_req, n_veh
        The RTV edges, as in :func:`greedy_assignment` (costs in seconds).
    ignore_penalty : float
        ``c_ko``, seconds per ignored request; must exceed every edge cost (else ValueError).
    time_limit_s : float
        HiGHS wall-clock limit in seconds; at the limit its incumbent is returned.
    mip_rel_gap : float
        Relative optimality gap at which HiGHS stops (0 for a proven optimum).
    threads : int
        HiGHS threads (1 keeps the search reproducible).
    warm_start : bool
        Pass the greedy assignment to HiGHS as its starting incumbent.

    Returns
    -------
    AssignmentResult
        Always a feasible assignment: HiGHS's, or the greedy one when HiGHS found none better (so
        ``objective`` never exceeds the greedy objective).
        Deterministic for the same input unless the time limit binds.
    """
    t0 = time.perf_counter()
    tr, ev, ec = _validate(trips, edge_vehicle, edge_cost, n_req, n_veh)
    n_e = ev.shape[0]
    if n_e and ignore_penalty <= ec.max():
        raise ValueError(f"ignore_penalty {ignore_penalty} must exceed the largest edge cost {ec.max()}")
    greedy = _greedy(tr, ev, ec, n_req, n_veh)
    g_obj = _objective(greedy, tr, ec, n_req, ignore_penalty)
    if n_e == 0:  # nothing to choose: every request is ignored
        return AssignmentResult(greedy, g_obj, "optimal", 0.0, time.perf_counter() - t0, 0, n_req)

    # Columns: eps_0..eps_{E-1}, then x_0..x_{n_req-1}. Rows: vehicles 0..n_veh-1, then requests.
    mask = np.concatenate([np.ones((n_e, 1), dtype=bool), tr >= 0], axis=1)
    rows = np.concatenate([ev[:, None], tr + n_veh], axis=1)[mask]
    rows = np.concatenate([rows, n_veh + np.arange(n_req)])
    col_start = np.concatenate([[0], np.cumsum(mask.sum(axis=1)), rows.shape[0] - n_req + np.arange(1, n_req + 1)])
    lower = np.concatenate([np.full(n_veh, -highspy.kHighsInf), np.ones(n_req)])
    cost = np.concatenate([ec, np.full(n_req, float(ignore_penalty))])
    h = highs.solver(threads, time_limit=float(time_limit_s), mip_rel_gap=float(mip_rel_gap), **TUNED)
    model = highs.column_lp(cost, rows, col_start, lower, np.ones(n_veh + n_req), True)
    if h.passModel(model) == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the assignment model")
    if warm_start:
        start = np.zeros(n_e + n_req)
        start[greedy] = 1.0
        start[n_e:] = 1.0
        start[n_e + tr[greedy][tr[greedy] >= 0]] = 0.0
        sol = highspy.HighsSolution()
        sol.col_value = start
        sol.value_valid = True
        if h.setSolution(sol) != highspy.HighsStatus.kOk:
            raise RuntimeError("HiGHS did not accept the greedy start")
    highs.run(h)
    info, ms = h.getInfo(), h.getModelStatus()
    status = _STATUS.get(ms, h.modelStatusToString(ms).lower().replace(" ", "_"))
    found = info.primal_solution_status == highspy.kSolutionStatusFeasible
    chosen, obj, gap = greedy, g_obj, float("inf")
    if found:
        chosen = np.flatnonzero(np.asarray(h.getSolution().col_value)[:n_e] > 0.5).astype(np.int64)
        _check_feasible(chosen, tr, ev, n_req, n_veh)
        obj, gap = _objective(chosen, tr, ec, n_req, ignore_penalty), float(info.mip_gap)
    if not found or g_obj < obj:  # never worse than greedy (HiGHS may differ within its tolerances)
        bound = float(info.mip_dual_bound)
        chosen, obj = greedy, g_obj
        gap = 0.0 if g_obj <= bound else (g_obj - bound) / g_obj if np.isfinite(bound) and g_obj > 0 else float("inf")
        if not (found and ms == highspy.HighsModelStatus.kOptimal):
            status = "greedy"
    return AssignmentResult(chosen, obj, status, gap, time.perf_counter() - t0, n_e, n_req)
