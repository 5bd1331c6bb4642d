"""The assignment LP by column generation (starsplus.dispatch.ilp.relaxation) against one solve
on all columns: the same optimum, every reduced cost non-negative, values that satisfy the rows,
with rounds by dual simplex or by interior point."""

from __future__ import annotations

import highspy
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.dispatch import highs
from starsplus.dispatch.ilp.assign import _greedy, _model, _restrict, _validate
from starsplus.dispatch.ilp.relaxation import lp_by_columns, reduced_costs

PENALTY = 1e5


def instance(seed: int, n_req: int, n_veh: int, n_e: int, required: int):
    """Random trips of 1-4 requests; ``required`` requests named by fallback edges of their own."""
    rng = np.random.default_rng(seed)
    size = rng.integers(1, 5, n_e)
    trips = np.full((n_e + required, 4), -1, dtype=np.int64)
    for e in range(n_e):
        trips[e, : min(size[e], n_req)] = rng.choice(n_req, min(size[e], n_req), replace=False)
    veh = np.concatenate([rng.integers(0, n_veh, n_e), rng.permutation(n_veh)[:required]])
    req = np.full(n_req, -1, np.int64)
    for i, k in enumerate(rng.permutation(n_req)[:required]):
        trips[n_e + i, 0] = k
        req[k] = n_e + i
    cost = rng.uniform(0, 3000, n_e + required)
    c0 = rng.uniform(0, 100, n_veh)
    return _validate(trips, veh, cost + c0[veh], n_req, n_veh, c0, req)


def full_lp(tr, ev, marginal, c0, req, n_req, n_veh):
    h = highs.solver(1, solver="simplex")
    h.passModel(_model(tr, ev, marginal, c0, req, n_req, n_veh, PENALTY, False))
    highs.run(h)
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return float(h.getInfo().objective_function_value)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.integers(1, 30), st.integers(1, 20), st.integers(1, 600), st.data())
def test_same_optimum_as_one_solve_on_all_columns(seed, n_req, n_veh, n_e, data):
    required = data.draw(st.integers(0, min(n_req, n_veh)))
    tr, ev, ec, c0, req = instance(seed, n_req, n_veh, n_e, required)
    marginal = ec - c0[ev]
    greedy = _greedy(tr, ev, ec, c0, req, n_req, n_veh)
    start = data.draw(st.integers(1, 5))
    ipm_after = data.draw(st.sampled_from([None, 0, 5]))  # 0: every warm round by IPX

    def model_of(cols):
        return _model(tr[cols], ev[cols], marginal[cols], c0, _restrict(req, cols), n_req, n_veh, PENALTY, False)

    counted: list[int] = []  # HiGHS's own count of every run lp_by_columns makes

    def run(h):
        real_run(h)
        info = h.getInfo()
        counted.append(info.simplex_iteration_count + info.ipm_iteration_count + info.crossover_iteration_count)

    real_run = highs.run
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(highs, "run", run)
        (value, d, x), its = lp_by_columns(model_of, tr, ev, marginal, n_req, n_veh,
                                           np.concatenate([greedy, req[req >= 0]]), start=start, per_round=2,
                                           ipm_after=ipm_after)
    # the iterations reported are all of the rounds' (a round solved again by IPX counts both runs);
    # serving a request always beats its penalty (1e5 against costs under 3,100), so the first
    # LP's starting point (nothing assigned) is never its optimum: at least one iteration
    assert counted and its == sum(counted) and its > 0
    assert value == pytest.approx(full_lp(tr, ev, marginal, c0, req, n_req, n_veh), rel=1e-9, abs=1e-6)
    # no edge prices out (optimal over all of them); a negative one is at its upper bound 1
    assert (d[x < 1 - 1e-9] >= -1e-6).all()
    # the values are a feasible point of the whole LP of that value
    assert x.min() >= -1e-9 and np.bincount(ev, x, minlength=n_veh).max() <= 1 + 1e-7
    cover = np.bincount(tr[tr >= 0], np.repeat(x, 4)[tr.reshape(-1) >= 0], minlength=n_req)
    assert cover.max() <= 1 + 1e-7
    ignored = 1.0 - cover
    assert (ignored[req >= 0] <= 1e-7).all()
    objective = float(marginal @ x) + c0.sum() + PENALTY * ignored.sum()
    assert objective == pytest.approx(value, rel=1e-9, abs=1e-6)


def test_reduced_costs_are_highs_column_duals():
    """The NumPy pricing is HiGHS's reduced cost on the columns of an LP solved on all of them."""
    tr, ev, ec, c0, req = instance(3, 25, 15, 400, 5)
    marginal = ec - c0[ev]
    h = highs.solver(1, solver="simplex")
    h.passModel(_model(tr, ev, marginal, c0, req, 25, 15, PENALTY, False))
    highs.run(h)
    sol = h.getSolution()
    d = reduced_costs(tr, ev, marginal, np.asarray(sol.row_dual), 15)
    assert np.allclose(d, np.asarray(sol.col_dual)[: ev.size], atol=1e-6)


def test_iteration_budget_over_all_rounds():
    tr, ev, ec, c0, req = instance(5, 40, 30, 3000, 10)
    marginal = ec - c0[ev]

    def model_of(cols):
        return _model(tr[cols], ev[cols], marginal[cols], c0, _restrict(req, cols), 40, 30, PENALTY, False)

    seed = req[req >= 0]
    done, its = lp_by_columns(model_of, tr, ev, marginal, 40, 30, seed, start=1, per_round=1)
    assert done is not None and its > 10
    cut, its_cut = lp_by_columns(model_of, tr, ev, marginal, 40, 30, seed, start=1, per_round=1,
                                 iteration_limit=its // 2)
    assert cut is None and its_cut <= its
