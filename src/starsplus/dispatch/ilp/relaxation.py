"""The LP relaxation of the assignment ILP by column generation (exact, far fewer columns).

The busiest re-assignment batches at the paper's demand have 300k-380k trip-vehicle edges on
about 2,000 rows (vehicles and requests). Dual simplex on all of them costs about 1 ms per
iteration, most of it pricing every column, and these degenerate set-packing LPs take ~19k
iterations: 37 s on the busiest batch of the Manhattan night at 3.5x demand (25 s without
presolve). The optimum uses a few thousand columns, so the LP is solved on a small set instead
and grown from the duals (Dantzig-Wolfe pricing, done here in NumPy over all edges):

1. start from the greedy assignment, the required requests' fallback edges, each vehicle's
   ``start`` cheapest edges and each request's ``start`` cheapest edges per request served;
2. solve the restricted LP (dual simplex, warm from the previous round's basis);
3. price every edge: ``d_e = c_e - y_{v_e} - sum_{k in T_e} y_k`` with the row duals ``y``;
4. add each vehicle's ``per_round`` most negative edges, and repeat until none is negative.

The last restricted LP is then optimal for the whole LP (no column prices out), so its value
is the relaxation's, and ``d`` are the reduced costs of every edge at its dual solution. A
degenerate LP has several dual optima: the reduced costs can differ from those of one solve on
all columns, while the value is the same. Measured on that batch: 11 s (10 rounds, 62k
iterations on 15k-60k columns) against 37 s. Deterministic: the rounds depend on the input only.

Step 2 is dual simplex warm from the last basis. On most batches a warm round takes a few
thousand cheap iterations, but while the fleet fills at 3.5x (330k-355k edges, 1,000-1,200
re-assignable requests) the warm dual simplex crawls after a round that added thousands of
columns: on four such batches of the Manhattan night one round took 50k iterations (13 s) and the
whole LP 19-29 s, where HiGHS's interior point (IPX, then crossover to a basis) solves a round on
25k columns in 1-1.3 s (about 40 iterations) whatever it added. So a warm round still running
after ``IPM_AFTER`` iterations is solved again by IPX, and from then on each round after one that
added more than ``IPM_ABOVE`` columns goes to IPX at once; the later, small rounds are dual
simplex warm from the crossover's basis. Those four LPs: 8.5-9.5 s, the same optimum; on a
busy batch after the warm-up, whose rounds stay under the cap, nothing changes (IPX on every
such round would cost 1 s each: 12.9 s against 1.4 s). Budget-decided, and IPX single-threaded
is deterministic (docs/benchmarks.md).
"""

from __future__ import annotations

import highspy
import numpy as np

from starsplus.dispatch import highs

_TOL = 1e-7  # a reduced cost below -_TOL (seconds) prices in
#: dual simplex iterations after which a warm round is solved by interior point instead (module docstring)
IPM_AFTER = 4000
#: once a round has gone to interior point, the rounds after one that added more columns than this go there at once
IPM_ABOVE = 100
_NO_LIMIT = 2**31 - 1  # HiGHS's default iteration limits


def _lowest_per_group(key: np.ndarray, group: np.ndarray, n_group: int, k: int) -> np.ndarray:
    """Mask of the ``k`` entries of lowest ``key`` in each group (ties to the lower index)."""
    order = np.lexsort((np.arange(key.size), key, group))
    first = np.concatenate([[0], np.cumsum(np.bincount(group, minlength=n_group))])
    rank = np.empty(key.size, np.int64)
    rank[order] = np.arange(key.size) - first[group[order]]
    return rank < k


def edge_columns(tr: np.ndarray, ev: np.ndarray, n_veh: int, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Compressed-column ones of edges ``cols``: their rows (the vehicle's, then ``n_veh`` + each
    request's) and each column's start in them (int32)."""
    mask = np.concatenate([np.ones((cols.size, 1), dtype=bool), tr[cols] >= 0], axis=1)
    rows = np.concatenate([ev[cols][:, None], tr[cols] + n_veh], axis=1)[mask]
    starts = np.concatenate([[0], np.cumsum(mask.sum(axis=1))])[:-1]  # none for no columns
    return rows.astype(np.int32), starts.astype(np.int32)


def starting_columns(tr: np.ndarray, ev: np.ndarray, marginal: np.ndarray, n_req: int, n_veh: int,
                     seed: np.ndarray, start: int) -> np.ndarray:
    """Sorted edge indices of the first restricted LP (step 1 of the module docstring)."""
    keep = np.zeros(ev.size, dtype=bool)
    keep[seed] = True
    keep |= _lowest_per_group(marginal, ev, n_veh, start)
    size = (tr >= 0).sum(axis=1)
    flat = tr.reshape(-1)
    edge = np.repeat(np.arange(ev.size), tr.shape[1])[flat >= 0]
    per_request = _lowest_per_group(marginal[edge] / size[edge], flat[flat >= 0], n_req, start)
    keep[edge[per_request]] = True
    return np.flatnonzero(keep)


def reduced_costs(tr: np.ndarray, ev: np.ndarray, marginal: np.ndarray, row_dual: np.ndarray,
                  n_veh: int) -> np.ndarray:
    """``d_e = c_e - y_{v_e} - sum_{k in T_e} y_k`` (seconds) for every edge, from the row duals."""
    y_req = np.concatenate([row_dual[n_veh:], [0.0]])  # index -1 (no request) reads the trailing 0
    return marginal - row_dual[ev] - y_req[tr].sum(axis=1)


def _iterations(h: highspy.Highs) -> int:
    """Iterations of the last run: simplex, interior point and crossover."""
    info = h.getInfo()
    return int(info.simplex_iteration_count) + int(info.ipm_iteration_count) + int(info.crossover_iteration_count)


def _limit(h: highspy.Highs, iterations: int | None) -> None:
    """At most ``iterations`` (None: no limit) in the next run, by either method."""
    n = _NO_LIMIT if iterations is None else max(int(iterations), 0)
    h.setOptionValue("simplex_iteration_limit", n)
    h.setOptionValue("ipm_iteration_limit", n)


def _solve_round(h: highspy.Highs, warm: bool, direct: bool, ipm_after: int | None,
                 left: int | None) -> tuple[int, bool]:
    """Solve the restricted LP of one round (module docstring).

    Dual simplex, warm from the last basis; a warm round still running after ``ipm_after``
    iterations, or one sent ``direct`` to it, is solved by interior point, whose crossover
    leaves the basis the next round starts from (should IPX end without an optimum, the simplex
    finishes from there). ``left``: the iterations left of the whole budget (None: no budget).
    Returns the iterations taken and whether the simplex gave way after ``ipm_after``."""
    switch = warm and ipm_after is not None and (left is None or ipm_after < left)
    used = 0
    if not direct:
        _limit(h, ipm_after if switch else left)
        highs.run(h)
        used = _iterations(h)
        if not switch or h.getModelStatus() != highspy.HighsModelStatus.kIterationLimit:
            return used, False
    for method in ("ipm", "simplex"):
        h.setOptionValue("solver", method)
        _limit(h, None if left is None else left - used)
        highs.run(h)
        used += _iterations(h)
        if h.getModelStatus() == highspy.HighsModelStatus.kOptimal:
            break
    h.setOptionValue("solver", "simplex")
    return used, not direct


def lp_by_columns(model_of, tr: np.ndarray, ev: np.ndarray, marginal: np.ndarray, n_req: int, n_veh: int,
                  seed: np.ndarray, *, threads: int = 1, clock: dict | None = None,
                  iteration_limit: int | None = None, start: int = 10, per_round: int = 5,
                  ipm_after: int | None = IPM_AFTER):
    """The LP relaxation by column generation.

    Parameters
    ----------
    model_of : callable
        ``model_of(cols)``: the LP (``highspy.HighsLp``) on edges ``cols`` (sorted), whose columns
        are those edges, then the ``n_req`` ignore variables; rows vehicles, then requests.
    tr, ev, marginal
        Every edge's trip (padded with -1), vehicle and marginal cost ``c_e - c0_{v_e}`` (s).
    n_req, n_veh : int
    seed : np.ndarray
        Edges the first LP must hold (the greedy assignment, the fallback edges).
    threads : int
    clock : dict, optional
        HiGHS's ``time_limit`` option, when one is set.
    iteration_limit : int, optional
        Most iterations over all rounds (simplex, interior-point and crossover), a budget.
    start, per_round : int
        Edges per vehicle and per request in the first LP; edges per vehicle added per round.
    ipm_after : int, optional
        Iterations after which a warm round's dual simplex gives way to interior point (module
        docstring); None: dual simplex throughout.

    Returns
    -------
    tuple
        ``((value, reduced_costs, values), iterations)``: the LP's optimum (s, with the model's
        offset), every edge's reduced cost and LP value; ``None`` instead of the triple when the
        LP did not finish within its limits.
    """
    cols = starting_columns(tr, ev, marginal, n_req, n_veh, seed, start)
    h = highs.solver(threads, solver="simplex", presolve="off", **(clock or {}))
    if h.passModel(model_of(cols)) == highspy.HighsStatus.kError:
        raise RuntimeError("HiGHS rejected the assignment LP")
    in_lp = np.zeros(ev.size, dtype=bool)
    in_lp[cols] = True
    position = [cols, np.full(n_req, -1)]  # the LP's columns in order: edges, ignore variables, then added edges
    n_it, hard, added = 0, False, 0
    while True:
        left = None if iteration_limit is None else int(iteration_limit) - n_it
        used, switched = _solve_round(h, len(position) > 2, hard and added > IPM_ABOVE, ipm_after, left)
        n_it, hard = n_it + used, hard or switched
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return None, n_it
        sol = h.getSolution()
        d = reduced_costs(tr, ev, marginal, np.asarray(sol.row_dual), n_veh)
        price = np.flatnonzero((d < -_TOL) & ~in_lp)
        if price.size == 0:
            break
        add = price[_lowest_per_group(d[price], ev[price], n_veh, per_round)]
        rows, starts = edge_columns(tr, ev, n_veh, add)
        h.addCols(add.size, marginal[add], np.zeros(add.size), np.ones(add.size), rows.size, starts, rows,
                  np.ones(rows.size))
        in_lp[add] = True
        position.append(add)
        added = add.size
        if iteration_limit is not None and n_it >= iteration_limit:
            return None, n_it
    order = np.concatenate(position)
    values = np.zeros(ev.size)
    edge = order >= 0
    values[order[edge]] = np.asarray(sol.col_value)[edge]
    return (float(h.getInfo().objective_function_value), d, values), n_it
