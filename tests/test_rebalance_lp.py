"""The rebalancing LP (starsplus.dispatch.rebalance.rebalance_lp, HiGHS) against scipy's
linear_sum_assignment: the same optimal total always, the same pairs where the optimum is unique."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from starsplus.dispatch.rebalance import rebalance_lp

#: a second-best assignment closer than this (seconds) to the optimum counts as a tie
TIE_S = 1e-3


def costs(time_to: np.ndarray, vn: np.ndarray, rn: np.ndarray) -> np.ndarray:
    """``c[i, j]``: travel time from vehicle i's node to request j's origin (``time_to[b, a]``: a -> b)."""
    return time_to[rn[None, :], vn[:, None]].astype(np.float64)


def unique_optimum(c: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> bool:
    """Whether ``(rows, cols)`` is the only optimal assignment of ``c``: forbidding any one of its pairs
    must make the best total worse (another optimum would lack at least one of them)."""
    best = c[rows, cols].sum()
    for i, j in zip(rows, cols):
        d = c.copy()
        d[i, j] = 1e9
        r, k = linear_sum_assignment(d)
        if d[r, k].sum() <= best + TIE_S:
            return False
    return True


def check(time_to: np.ndarray, vn: np.ndarray, rn: np.ndarray) -> bool:
    """Both solvers on one instance; returns whether the optimum was unique (and the pairs compared)."""
    vi, rj = rebalance_lp(vn, rn, time_to)
    m = min(len(vn), len(rn))
    assert len(vi) == len(rj) == m
    assert len(set(vi.tolist())) == m and len(set(rj.tolist())) == m
    assert np.all(np.diff(vi) > 0)  # sorted by vehicle
    if m == 0:
        return True
    c = costs(time_to, vn, rn)
    r, k = linear_sum_assignment(c)
    assert c[vi, rj].sum() == pytest.approx(c[r, k].sum(), rel=1e-9, abs=1e-6)
    if not unique_optimum(c, r, k):
        return False
    order = np.argsort(r)
    np.testing.assert_array_equal(vi, r[order])
    np.testing.assert_array_equal(rj, k[order])
    return True


@settings(max_examples=80, deadline=None)
@given(
    n_nodes=st.integers(1, 30),
    n_v=st.integers(0, 9),
    n_r=st.integers(0, 9),
    integer_costs=st.booleans(),
    seed=st.integers(0, 2**31 - 1),
)
def test_same_optimal_total_and_same_pairs_when_unique(n_nodes, n_v, n_r, integer_costs, seed):
    rng = np.random.default_rng(seed)
    time_to = rng.uniform(1, 900, (n_nodes, n_nodes))
    if integer_costs:  # many ties: the LP vertex must still be integral and optimal
        time_to = rng.integers(0, 4, (n_nodes, n_nodes)).astype(float)
    time_to = time_to.astype(np.float32)
    np.fill_diagonal(time_to, 0.0)
    check(time_to, rng.integers(0, n_nodes, n_v), rng.integers(0, n_nodes, n_r))


@pytest.mark.parametrize("seed", range(12))
def test_unique_optima_give_the_same_pairs(seed):
    """Distinct nodes and continuous times: the optimum is unique, so the pairs must agree."""
    rng = np.random.default_rng(seed)
    n_v, n_r = [(12, 5), (5, 12), (9, 9)][seed % 3]
    time_to = rng.uniform(30, 900, (40, 40)).astype(np.float32)
    nodes = rng.permutation(40)
    assert check(time_to, nodes[:n_v], nodes[n_v:n_v + n_r])


def test_ties_are_why_highs_stays():
    """Three idle vehicles at one node, one request: every choice is optimal, and which vehicle goes
    is the solver's own tie-break (on the Manhattan ILP hour HiGHS and scipy pick differently)."""
    time_to = np.array([[0, 50, 80], [60, 0, 70], [90, 40, 0]], np.float32)
    vn, rn = np.array([1, 1, 1, 2]), np.array([0])
    assert not check(time_to, vn, rn)
    vi, rj = rebalance_lp(vn, rn, time_to)
    assert vi.tolist()[0] in (0, 1, 2) and rj.tolist() == [0]
    # equal-sum pairings (both 110 s) without a shared node
    time_to = np.array([[0, 0, 30, 50], [0, 0, 60, 80], [0, 0, 0, 0], [0, 0, 0, 0]], np.float32)
    assert not check(time_to, np.array([2, 3]), np.array([0, 1]))


def test_unreachable_origin_is_an_error():
    time_to = np.array([[0, np.inf], [5, 0]], np.float32)
    with pytest.raises(ValueError, match="cannot reach"):
        rebalance_lp(np.array([0]), np.array([1]), time_to.T)
