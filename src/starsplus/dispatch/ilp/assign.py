"""Assignment step of the RTV-graph method (Alonso-Mora et al. 2017), as in the STaRS+ ILP baseline.

A batch has ``n_req`` requests and ``n_veh`` vehicles (local indices). The RTV graph gives ``E``
trip-vehicle edges: edge ``e`` assigns trip ``T_e`` (1..4 requests) to vehicle ``v_e`` at cost
``c_e >= 0`` seconds. With a binary ``eps_e`` per edge and a binary ``x_k`` per request ("ignored"):

    minimise    sum_e c_e eps_e + sum_j c0_j (1 - sum_{e: v_e = j} eps_e) + sum_k c_ko x_k
    subject to  sum_{e: v_e = j} eps_e <= 1                  for every vehicle j
                sum_{e: k in T_e} eps_e + x_k = 1            for every request k
                x_k = 0                                      for every required request k

``c0_j`` (``vehicle_cost``, default 0) is what vehicle ``j`` costs when it takes no trip: with
``c_e`` a route's whole duration and ``c0_j`` the duration of the vehicle's route without a new
trip, this is Alonso-Mora et al.'s model, where every vehicle takes exactly one trip, the empty
one included (HiGHS sees edge costs ``c_e - c0_{v_e}`` and the constant ``sum_j c0_j``). So a
route-duration objective and an added-time one (``c_e - c0_j`` as edge costs, ``c0 = 0``) have
the same optimum; they differ only where an added time would be negative (a reordered route
beating the current plan) and the caller clamps it to 0, and in the relative MIP gap, which is
relative to the whole objective.

``c_ko`` (``ignore_penalty``) must exceed every edge's marginal cost ``c_e - c0_{v_e}``: then
taking any edge whose vehicle and requests are all free lowers the objective, so the optimum is a
maximal assignment (no idle vehicle with a serviceable free trip). The priority is soft, not
lexicographic: an assignment serving one more request wins unless its edges cost ``c_ko`` more in
total; 1e5 s is far above any realistic pooled delay. Without required requests the all-ignored
point (every ``x_k = 1``) is always feasible; a required request (one assigned in an earlier
batch, re-assignable but not to be dropped) names a fallback edge (its vehicle's current plan),
and the fallback edges together are a feasible assignment, so the model stays feasible.

Solver: HiGHS through ``highspy`` (MIT, the solver scipy bundles, no licence server, a good
open-source MIP code with a warm-start API): the model is passed in one column-wise sparse ``HighsLp`` (E can be 100k+), warm-started with the greedy
assignment of Alonso-Mora et al. (HiGHS checks the start and keeps it as incumbent, so even a
time-out returns a solution at least as good as greedy), single-threaded with a fixed seed so the
result is reproducible when the solve ends on the gap rather than on the clock. The greedy
assignment covers every required request: it takes an edge only if, for every fallback edge it
touches (by vehicle or by request), it serves all of that fallback's requests, and ends by taking
the fallback edges still untouched.

Large instances (``reduced_cost_window``; re-assignment makes them ten times larger): the LP
relaxation first (by column generation, :mod:`starsplus.dispatch.ilp.relaxation`), then the ILP on the
edges whose reduced cost is within the window, warm-started from the better of the greedy and
the greedy led by the LP's values. An edge of reduced cost ``d`` is in no solution better than
``LP + d``: a result within the window of the LP bound is the optimum.

The paper's rebalancing step, a transportation LP also solved with HiGHS, is
:func:`starsplus.dispatch.rebalance.rebalance_lp`; both use the HiGHS set-up of
:mod:`starsplus.dispatch.highs`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import highspy
import numpy as np

from starsplus._compile.cache import njit
from starsplus.dispatch import highs
from starsplus.dispatch.ilp.relaxation import edge_columns, lp_by_columns

_STATUS = {highspy.HighsModelStatus.kOptimal: "optimal", highspy.HighsModelStatus.kTimeLimit: "time_limit",
           highspy.HighsModelStatus.kSolutionLimit: "node_limit"}  # HiGHS reports mip_max_nodes as a solution limit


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
        limit), another HiGHS stop reason, ``"restricted"`` (optimal on the edges within
        ``reduced_cost_window``, not proven for the rest; ``mip_gap`` is then to the LP bound), or
        ``"greedy"`` (HiGHS had nothing better than greedy), ``"node_limit"`` (HiGHS's incumbent at
        ``node_limit``) or ``"lp_limit"`` (the greedy assignment: the LP relaxation did not finish
        within ``lp_iteration_limit``).
    mip_gap : float
        Relative gap ``(objective - dual bound) / objective`` as HiGHS reports it (0 when proved
        optimal; at most ``mip_rel_gap`` when ``status == "optimal"``; ``inf`` without a bound).
        Relative to the whole objective, penalties included.
    solve_s : float
        Wall seconds of the whole call (validation, greedy, model build, HiGHS).
    n_edges, n_requests : int
        Size of the instance (``E`` and ``n_req``).
    nodes : int
        Branch-and-bound nodes HiGHS explored (at most ``node_limit``).
    lp_iterations : int
        Iterations of the LP relaxation (simplex, interior point and crossover; with
        ``reduced_cost_window``; at most ``lp_iteration_limit``).
    lp_s : float
        Wall seconds of the LP relaxation (0 without ``reduced_cost_window``).
    mip_edges : int
        Edges (columns) of the ILP HiGHS solved: all ``n_edges``, or those within the window.
    """

    chosen: np.ndarray
    objective: float
    status: str
    mip_gap: float
    solve_s: float
    n_edges: int
    n_requests: int
    nodes: int = 0
    lp_iterations: int = 0
    lp_s: float = 0.0
    mip_edges: int = 0


def _validate(trips, edge_vehicle, edge_cost, n_req: int, n_veh: int, vehicle_cost=None, required_edge=None):
    """Normalised (trips sorted per row, int64; vehicles int64; costs float64; vehicle costs float64
    ``(n_veh,)``; required edges int64 ``(n_req,)``, -1 for none); raises ValueError."""
    ev = np.asarray(edge_vehicle, dtype=np.int64).reshape(-1)
    ec = np.asarray(edge_cost, dtype=np.float64).reshape(-1)
    n_e = ev.shape[0]
    tr = np.asarray(trips, dtype=np.int64)
    tr = tr.reshape(0, 0) if tr.size == 0 and n_e == 0 else tr
    c0 = np.zeros(n_veh) if vehicle_cost is None else np.asarray(vehicle_cost, dtype=np.float64).reshape(-1)
    req = np.full(n_req, -1, np.int64) if required_edge is None else np.asarray(required_edge, np.int64).reshape(-1)
    if tr.ndim != 2 or tr.shape[0] != n_e or ec.shape[0] != n_e or (n_e and tr.shape[1] == 0):
        raise ValueError(f"trips {tr.shape}, edge_vehicle {ev.shape}, edge_cost {ec.shape} disagree")
    if c0.shape[0] != n_veh or not np.isfinite(c0).all() or (c0.size and c0.min() < 0):
        raise ValueError(f"vehicle_cost must be {n_veh} finite costs >= 0")
    if req.shape[0] != n_req:
        raise ValueError(f"required_edge has {req.shape[0]} entries, not n_req = {n_req}")
    if n_e == 0:
        if (req >= 0).any():
            raise ValueError("a required request names an edge but there are none")
        return tr, ev, ec, c0, req
    tr = np.sort(np.where(tr < 0, -1, tr), axis=1)
    if tr.max() >= n_req or (tr[:, -1] < 0).any():
        raise ValueError("a trip is empty or names a request outside 0..n_req-1")
    if ((tr[:, 1:] == tr[:, :-1]) & (tr[:, 1:] >= 0)).any():
        raise ValueError("a trip names the same request twice")
    if ev.min() < 0 or ev.max() >= n_veh:
        raise ValueError("edge_vehicle outside 0..n_veh-1")
    if not np.isfinite(ec).all() or ec.min() < 0:
        raise ValueError("edge costs must be finite and >= 0")
    if (req >= n_e).any():
        raise ValueError("required_edge outside 0..E-1")
    fb = np.unique(req[req >= 0])
    if fb.size:  # each fallback edge: exactly the required requests that name it, distinct vehicles
        members = tr[fb]
        ok = (members < 0) | (req[np.maximum(members, 0)] == fb[:, None])
        named = np.bincount(req[req >= 0], minlength=n_e)[fb]
        if not ok.all() or ((members >= 0).sum(axis=1) != named).any() or np.unique(ev[fb]).size != fb.size:
            raise ValueError("the required requests' fallback edges must hold exactly the requests that name "
                             "them, one edge per vehicle")
    return tr, ev, ec, c0, req


@njit(cache=True)
def _greedy_kernel(order, trips, ev, n_req, n_veh, req_edge, veh_fallback):
    """Greedy over ``order``; keeps every fallback edge either wholly served or untouched with its
    vehicle free (module docstring), then takes the untouched ones."""
    veh_used = np.zeros(n_veh, dtype=np.bool_)
    req_used = np.zeros(n_req, dtype=np.bool_)
    size = np.zeros(trips.shape[0], np.int64)  # requests per fallback edge
    for r in range(n_req):
        if req_edge[r] >= 0:
            size[req_edge[r]] += 1
    served = np.zeros(n_veh, dtype=np.bool_)  # the vehicle's fallback requests are served (all of them)
    out = np.empty(min(order.shape[0], n_veh), dtype=np.int64)
    n, left = 0, n_req
    for e in order:
        if n == out.shape[0] or left == 0:
            break
        j = ev[e]
        if veh_used[j]:
            continue
        ok = True
        for r in trips[e]:
            ok = ok and (r < 0 or not req_used[r])
        if not ok:
            continue
        # every fallback the edge touches, by its vehicle or by a request (untouched so far: the
        # request is free), must be served whole by it
        for q in range(-1, trips.shape[1]):
            if q < 0:
                fb = veh_fallback[j] if not served[j] else -1
            else:
                fb = req_edge[trips[e, q]] if trips[e, q] >= 0 else -1
            if fb < 0:
                continue
            cnt = 0
            for r in trips[e]:
                if r >= 0 and req_edge[r] == fb:
                    cnt += 1
            if cnt != size[fb]:
                ok = False
                break
        if not ok:
            continue
        veh_used[j] = True
        for r in trips[e]:
            if r >= 0:
                req_used[r] = True
                left -= 1
                if req_edge[r] >= 0:
                    served[ev[req_edge[r]]] = True
        out[n] = e
        n += 1
    extra = 0
    for j in range(n_veh):  # the fallbacks nothing touched: their vehicles are free
        if veh_fallback[j] >= 0 and not served[j]:
            extra += 1
    res = np.empty(n + extra, dtype=np.int64)
    res[:n] = out[:n]
    for j in range(n_veh):
        if veh_fallback[j] >= 0 and not served[j]:
            res[n] = veh_fallback[j]
            n += 1
    return np.sort(res)


def _greedy(tr, ev, ec, c0, req, n_req, n_veh) -> np.ndarray:
    if ev.shape[0] == 0:
        return np.empty(0, dtype=np.int64)
    size = (tr >= 0).sum(axis=1)
    order = np.lexsort((ec - c0[ev], -size))  # stable: ties on (size, marginal cost) keep edge index order
    veh_fallback = np.full(n_veh, -1, np.int64)
    fb = np.unique(req[req >= 0])
    veh_fallback[ev[fb]] = fb
    return _greedy_kernel(order, np.ascontiguousarray(tr), ev, n_req, n_veh, req, veh_fallback)


def greedy_assignment(trips, edge_vehicle, edge_cost, n_req: int, n_veh: int, vehicle_cost=None,
                      required_edge=None) -> np.ndarray:
    """Alonso-Mora et al.'s greedy assignment (the ILP's warm start).

    Edges are visited by trip size (descending), then marginal cost ``c_e - c0_{v_e}`` (ascending),
    then edge index; an edge is taken when its vehicle and all its requests are still free and it
    keeps every required request coverable (module docstring); the untouched fallback edges last.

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
    vehicle_cost : array_like of float, shape (n_veh,), optional
        Cost in seconds of each vehicle when it takes no trip (default 0).
    required_edge : array_like of int, shape (n_req,), optional
        Per request: -1 (it may be ignored) or the index of its fallback edge; it must then be
        assigned. A fallback edge holds exactly the requests that name it; one per vehicle.

    Returns
    -------
    np.ndarray
        int64, sorted indices of the chosen edges (each vehicle and request at most once, every
        required request once).
    """
    tr, ev, ec, c0, req = _validate(trips, edge_vehicle, edge_cost, n_req, n_veh, vehicle_cost, required_edge)
    return _greedy(tr, ev, ec, c0, req, n_req, n_veh)


def _check_feasible(chosen, tr, ev, n_req, n_veh, req) -> None:
    reqs = tr[chosen].reshape(-1)
    count = np.bincount(reqs[reqs >= 0], minlength=n_req)
    if (np.bincount(ev[chosen], minlength=n_veh) > 1).any() or (count > 1).any() or (count[req >= 0] != 1).any():
        raise RuntimeError("assignment violates a vehicle or request constraint")


def _objective(chosen, tr, ec, ev, c0, n_req, penalty) -> float:
    served = int((tr[chosen] >= 0).sum())
    idle = float(c0.sum() - c0[ev[chosen]].sum()) if c0.size else 0.0
    return float(ec[chosen].sum()) + idle + penalty * (n_req - served)


# Measured on RTV instances of the busiest Manhattan hours at the paper's demand (50k-100k edges):
# presolve and the sub-MIP / reduced-cost / feasibility-jump heuristics took 70-85% of HiGHS's
# time without improving the (proven optimal) result; without them a batch solves 3-8x faster.
TUNED = {"presolve": "off", "mip_heuristic_run_rins": False, "mip_heuristic_run_rens": False,
         "mip_heuristic_run_root_reduced_cost": False, "mip_heuristic_run_feasibility_jump": False}
# The restricted ILP after the LP window (re-assignment at 3.5x: 2,000-3,000 columns, an LP bound far
# below any integer solution) is another kind of instance: 100 nodes there spent most of their time
# at the root, in the analytic centre (an interior-point solve) and strong branching, and HiGHS's
# presolve pays for itself. Measured on 14 such batches of 00:00-00:20 (docs/benchmarks.md): 2.7x
# less time in total (100 s against 266 s, the longest 15 s against 44 s) and 10 % less objective
# (78.2M against 86.8M), with the same node budget, on those 14 MIPs solved alone; within whole runs
# the batches then differ and the service moves either way by a little (docs/benchmarks.md).
RESTRICTED = {**TUNED, "presolve": "on", "mip_find_analytic_centre": False, "mip_pscost_minreliable": 0}


def _model(tr, ev, marginal, c0, req, n_req: int, n_veh: int, penalty: float, integer: bool) -> highspy.HighsLp:
    """The model of the module docstring. Columns: eps_0..eps_{E-1}, then x_0..x_{n_req-1}; rows:
    vehicles 0..n_veh-1, then requests."""
    n_e = ev.shape[0]
    edge_rows, edge_start = edge_columns(tr, ev, n_veh, np.arange(n_e))
    rows = np.concatenate([edge_rows, n_veh + np.arange(n_req)])  # x_k: one entry, in row n_veh + k
    col_start = np.concatenate([edge_start, edge_rows.size + np.arange(n_req + 1)])
    lower = np.concatenate([np.full(n_veh, -highspy.kHighsInf), np.ones(n_req)])
    cost = np.concatenate([marginal, np.full(n_req, float(penalty))])
    model = highs.column_lp(cost, rows, col_start, lower, np.ones(n_veh + n_req), integer)
    model.offset_ = float(c0.sum())  # the vehicles' no-trip costs: the objective is the whole C
    if (req >= 0).any():  # a required request cannot be ignored
        upper = np.ones(n_e + n_req)
        upper[n_e + np.flatnonzero(req >= 0)] = 0.0
        model.col_upper_ = upper
    return model


def _restrict(req: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The required requests' fallback edges as positions in ``cols`` (sorted, holding them all)."""
    return np.where(req >= 0, np.searchsorted(cols, np.maximum(req, 0)), -1)


def _clock(time_limit_s: float | None) -> dict:
    """HiGHS's wall-clock limit, when one is set (None: none, the run decided by budgets alone)."""
    return {} if time_limit_s is None else {"time_limit": max(float(time_limit_s), 0.1)}


def solve_assignment(
    trips,
    edge_vehicle,
    edge_cost,
    n_req: int,
    n_veh: int,
    *,
    ignore_penalty: float = 1e5,
    time_limit_s: float | None = None,
    node_limit: int | None = None,
    lp_iteration_limit: int | None = None,
    mip_rel_gap: float = 1e-4,
    threads: int = 1,
    warm_start: bool = True,
    vehicle_cost=None,
    required_edge=None,
    reduced_cost_window: float | None = None,
) -> AssignmentResult:
    """Solve the RTV assignment ILP (module docstring) with HiGHS.

    Parameters
    ----------
    trips, edge_vehicle, edge_cost, n_req, n_veh
        The RTV edges, as in :func:`greedy_assignment` (costs in seconds).
    ignore_penalty : float
        ``c_ko``, seconds per ignored request; must exceed every edge's marginal cost
        ``c_e - c0_{v_e}`` (else ValueError).
    time_limit_s : float, optional
        HiGHS wall-clock limit in seconds; at the limit its incumbent is returned. A result
        decided by the clock depends on the machine and its load: None (the default) sets none.
    node_limit : int, optional
        Most branch-and-bound nodes HiGHS explores (``mip_max_nodes``), a budget: the same
        instance gives the same result on any machine. At the limit its incumbent is returned
        (``status`` "node_limit").
    lp_iteration_limit : int, optional
        Most simplex iterations of the LP relaxation (with ``reduced_cost_window``), a budget too.
        A relaxation that does not finish within it is the MIP's root as well, so the greedy
        assignment is returned (``status`` "lp_limit").
    mip_rel_gap : float
        Relative optimality gap at which HiGHS stops (0 for a proven optimum).
    threads : int
        HiGHS threads (1 keeps the search reproducible).
    warm_start : bool
        Pass the greedy assignment to HiGHS as its starting incumbent.
    vehicle_cost, required_edge
        ``c0`` per vehicle and the required requests' fallback edges, as in :func:`greedy_assignment`.
    reduced_cost_window : float, optional
        Seconds. First solve the LP relaxation, then the ILP only on the edges whose LP reduced
        cost is at most this (plus the greedy's and the fallbacks): an edge of reduced cost ``d``
        is in no solution better than ``LP + d``, so when the result is within the window of the
        LP bound it is the optimum (``status`` "optimal"), else it is reported as "restricted"
        with its gap to the LP bound. For large instances, whose root HiGHS cannot finish within
        the time limit (re-assignment makes them so).

    Returns
    -------
    AssignmentResult
        Always a feasible assignment (every required request served): HiGHS's, or the greedy one
        when HiGHS found none better (so ``objective``, which includes ``sum_j c0_j`` over the
        vehicles without a trip, never exceeds the greedy objective).
        Deterministic for the same input unless a wall-clock ``time_limit_s`` binds.
    """
    t0 = time.perf_counter()
    tr, ev, ec, c0, req = _validate(trips, edge_vehicle, edge_cost, n_req, n_veh, vehicle_cost, required_edge)
    n_e = ev.shape[0]
    marginal = ec - c0[ev]
    if n_e and ignore_penalty <= marginal.max():
        raise ValueError(f"ignore_penalty {ignore_penalty} must exceed the largest edge cost {marginal.max()}")
    greedy = _greedy(tr, ev, ec, c0, req, n_req, n_veh)
    g_obj = _objective(greedy, tr, ec, ev, c0, n_req, ignore_penalty)
    if n_e == 0:  # nothing to choose: every request is ignored
        return AssignmentResult(greedy, g_obj, "optimal", 0.0, time.perf_counter() - t0, 0, n_req)

    cols = np.arange(n_e)  # the edges the ILP sees
    lp, lp_its, lp_s = None, 0, 0.0
    if reduced_cost_window is not None:
        t_lp = time.perf_counter()

        def model_of(subset: np.ndarray) -> highspy.HighsLp:
            return _model(tr[subset], ev[subset], marginal[subset], c0, _restrict(req, subset), n_req, n_veh,
                          ignore_penalty, False)

        lp, lp_its = lp_by_columns(model_of, tr, ev, marginal, n_req, n_veh, np.concatenate([greedy, req[req >= 0]]),
                                   threads=threads, clock=_clock(time_limit_s), iteration_limit=lp_iteration_limit)
        lp_s = time.perf_counter() - t_lp
        if lp is None and lp_iteration_limit is not None and lp_its >= lp_iteration_limit:
            # over its budget the relaxation gives no window: the greedy assignment, decided by the
            # budget alone (reproducible)
            return AssignmentResult(greedy, g_obj, "lp_limit", float("inf"), time.perf_counter() - t0, n_e, n_req,
                                    0, lp_its, lp_s)
        if lp is not None:
            # the greedy assignment led by the LP's values (most of them 0 or 1), when better, is the start
            veh_fallback = np.full(n_veh, -1, np.int64)
            veh_fallback[ev[req[req >= 0]]] = req[req >= 0]
            order = np.lexsort((marginal, -(tr >= 0).sum(axis=1), -np.round(lp[2], 6)))
            led = _greedy_kernel(order, np.ascontiguousarray(tr), ev, n_req, n_veh, req, veh_fallback)
            led_obj = _objective(led, tr, ec, ev, c0, n_req, ignore_penalty)
            if led_obj < g_obj:
                greedy, g_obj = led, led_obj
            cols = np.unique(np.concatenate([np.flatnonzero(lp[1] <= reduced_cost_window), greedy, req[req >= 0]]))
    sub_req = _restrict(req, cols)
    limit = None if time_limit_s is None else float(time_limit_s) - (time.perf_counter() - t0) * (lp is not None)
    nodes = {} if node_limit is None else {"mip_max_nodes": int(node_limit)}
    h = highs.solver(threads, mip_rel_gap=float(mip_rel_gap), **_clock(limit), **nodes,
                     **(TUNED if lp is None else RESTRICTED))
    model = _model(tr[cols], ev[cols], marginal[cols], c0, sub_req, n_req, n_veh, ignore_penalty, True)
    if h.passModel(model) == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the assignment model")
    n_c = cols.size
    if warm_start:
        start = np.zeros(n_c + n_req)
        start[np.searchsorted(cols, greedy)] = 1.0
        start[n_c:] = 1.0
        start[n_c + tr[greedy][tr[greedy] >= 0]] = 0.0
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
        chosen = cols[np.flatnonzero(np.asarray(h.getSolution().col_value)[:n_c] > 0.5)].astype(np.int64)
        _check_feasible(chosen, tr, ev, n_req, n_veh, req)
        obj, gap = _objective(chosen, tr, ec, ev, c0, n_req, ignore_penalty), float(info.mip_gap)
    bound = float(info.mip_dual_bound)
    if lp is not None:  # the bound of the whole model is the LP's; within the window, the sub-ILP's holds
        proven = found and ms == highspy.HighsModelStatus.kOptimal and obj - lp[0] <= reduced_cost_window
        if not proven:
            bound = lp[0]
            gap = (obj - bound) / obj if obj > 0 else 0.0
            status = "restricted" if ms == highspy.HighsModelStatus.kOptimal else status
    if not found or g_obj < obj:  # never worse than greedy (HiGHS may differ within its tolerances)
        chosen, obj = greedy, g_obj
        gap = 0.0 if g_obj <= bound else (g_obj - bound) / g_obj if np.isfinite(bound) and g_obj > 0 else float("inf")
        if not (found and ms == highspy.HighsModelStatus.kOptimal and lp is None):
            status = "greedy"
    return AssignmentResult(chosen, obj, status, gap, time.perf_counter() - t0, n_e, n_req, int(info.mip_node_count),
                            lp_its, lp_s, int(n_c))
