"""Meeting points (RPMP): the walking sets M_v, the meeting-point insertion kernel, holds, and runs.

* The sets against scipy's Dijkstra on the undirected network (random graphs, hypothesis).
* ``mp_insertion`` (numba) against ``mp_insertion_reference`` (plain Python over the insertion
  references), two-stage and exhaustive, each with the paper's insertion heuristic or the
  exhaustive insertion (drawn per example), along sequences of insertions that build the vehicle
  states the way the dispatcher does (walks make riders ready later, so vehicles hold); the
  exhaustive search is never worse than two-stage, and two-stage never worse than its stage 1.
  Graphs have integer edge times and lengths and walking speeds are powers of two, so every time
  is exact and the kernel must give *exactly* the brute force's answer (ties included).
* Hand-made cases: a vehicle holds for a walking rider (and the hold is priced with c2); a hold
  that would make a rider on board late is refused.
* End-to-end runs: synthetic (audit, walks, D_w = 0 is RP byte for byte) and the real Manhattan
  evening (audit, walks, VMT below RP).
"""

from __future__ import annotations

import itertools
import json
import math
import time

import numpy as np
import pandas as pd
import pytest
from conftest import require
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import csgraph_from_dense, dijkstra
from test_insertion import schedule, stop_list  # the independent re-simulation, shared

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.dispatch.greedy import _bound_order, apply_insertion
from starsplus.dispatch.insertion import BOUND_SLACK_S, best_insertion
from starsplus.dispatch.plans import SCRATCH_ROWS, timetable
from starsplus.dispatch.meeting import (
    A_C1,
    A_C2,
    A_DROPOFF_BASE,
    A_LATEST_P,
    A_MAX_EXTRA,
    A_PAPER,
    A_T_NOW,
    A_T_START_LB,
    A_WALK_SPEED,
    N_ARGS,
    mp_insertion,
    mp_insertion_reference,
)
from starsplus.model.fleet import (
    FOR_HIRE,
    K_DROPOFF,
    K_PICKUP,
    K_ROAM,
    TRANSITION_HOLD,
    advance,
    assign_roam,
    new_fleet,
    new_requests,
)
from starsplus.model.layouts import DELIVERED, ONBOARD, REJECTED
from starsplus.oracle.matrix import compute_matrices
from starsplus.oracle.walking import meeting_points, walking_graph
from starsplus.run.scenario import run_scenario
from starsplus.types import Network

INF = math.inf
EXAMPLE = "manhattan_sunday"  # a built-in scenario (src/starsplus/scenarios/)


# ----------------------------------------------------------------------------------------------
# helpers


def build_network(n: int, edges: list[tuple[int, int, float, float]]) -> Network:
    """A CSR network from (u, v, travel time s, length m) edges (parallel edges allowed), sorted by source."""
    edges = sorted(edges, key=lambda e: (e[0], e[1]))
    src = np.array([e[0] for e in edges], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    rng = np.random.default_rng(n)
    return Network(
        name="test", node_ids=np.arange(n, dtype=np.int64) * 10 + 7, lat=40.75 + 1e-3 * rng.random(n),
        lon=-73.99 + 1e-3 * rng.random(n), indptr=indptr,
        indices=np.array([e[1] for e in edges], dtype=np.int32),
        length_m=np.array([e[3] for e in edges], dtype=np.float64),
        travel_time_s=np.array([e[2] for e in edges], dtype=np.float64),
    )


def walk_distances(net: Network) -> np.ndarray:
    """All-pairs walking distances by scipy: undirected, the shortest of parallel edges, zeros kept."""
    n = net.n_nodes
    w = np.full((n, n), np.inf)
    for u, v, length in zip(net.edge_sources, net.indices, net.length_m):
        if u != v:
            w[u, v] = w[v, u] = min(w[u, v], length)
    return dijkstra(csgraph_from_dense(w, null_value=np.inf), directed=False)


def counted_stops(f, v=0):
    """The stops an insertion works on (a rebalancing trip is dropped for a request)."""
    stops = stop_list(f, v)
    return [] if stops and stops[0][1] == K_ROAM else stops


def violations(f, v, stops, times, rq, max_extra, onboard_reqs):
    """Every broken constraint of a planned stop list (empty: feasible)."""
    bad = []
    load = int(f.onboard[v])
    picked: dict[int, float] = {}
    for k, ((nd, kind, req, pas, _earliest, latest), (a, dep)) in enumerate(zip(stops, times)):
        load += pas
        if load > f.cap[v] or load < 0:
            bad.append(f"stop {k}: load {load} outside [0, {f.cap[v]}]")
        if kind == K_PICKUP:
            if dep > latest or dep > rq.latest_pickup[req]:
                bad.append(f"stop {k}: pickup of {req} at {dep} after its latest {latest}")
            if dep < rq.ready[req]:
                bad.append(f"stop {k}: pickup of {req} at {dep} before it is ready {rq.ready[req]}")
            if nd != rq.pickup_node[req]:
                bad.append(f"stop {k}: pickup of {req} not at its pickup node")
            picked[req] = dep
        elif kind == K_DROPOFF:
            if a > latest or a > rq.latest_dropoff[req]:
                bad.append(f"stop {k}: dropoff of {req} at {a} after its latest {latest}")
            if nd != rq.dropoff_node[req]:
                bad.append(f"stop {k}: dropoff of {req} not at its dropoff node")
            if req in picked:
                board = picked.pop(req)
            elif req in onboard_reqs:
                board = rq.board_time[req]
            else:
                bad.append(f"stop {k}: dropoff of {req}, neither on board nor picked up")
                continue
            if a - board - rq.direct[req] > max_extra:
                bad.append(f"stop {k}: in-vehicle delay of {req} exceeds {max_extra}")
    if picked:
        bad.append(f"picked up but never dropped off: {sorted(picked)}")
    return bad


def onboard_of(rq, v=0):
    return {int(r) for r in np.flatnonzero((rq.status == ONBOARD) & (rq.vehicle == v))}


def run_kernel(f, v, time_to, mp, o, d, p, t_now, latest_p, dropoff_base, walk_speed, max_extra, c1, c2, rq,
               exhaustive, paper=0):
    """``mp_insertion`` called the way ``greedy_window`` calls it (fresh NaN scratch: nothing stale is read)."""
    args = np.full(N_ARGS, np.nan)
    args[A_PAPER] = paper
    args[A_T_NOW], args[A_LATEST_P], args[A_DROPOFF_BASE] = t_now, latest_p, dropoff_base
    args[A_WALK_SPEED], args[A_MAX_EXTRA], args[A_C1], args[A_C2] = walk_speed, max_extra, c1, c2
    idle = f.n_stops[v] == 0 or f.s_kind[v, 0] == K_ROAM
    args[A_T_START_LB] = max(f.t_loc[v], t_now) if idle else f.t_loc[v]
    max_set = int(np.diff(mp.indptr).max())
    pairs = np.full((max_set * max_set if exhaustive else max_set, 7), np.nan)
    scratch = np.full((SCRATCH_ROWS, f.s_node.shape[1] + 1), np.nan)
    res = mp_insertion(f.cap, f.loc, f.t_loc, f.n_stops, f.onboard, f.arrived, f.s_node, f.s_kind, f.s_req,
                       f.s_pass, f.s_earliest, f.s_latest, v, time_to, int(o), int(d), mp.indptr, mp.nodes,
                       mp.dist_m, int(p), rq.board_time, rq.direct, scratch, bool(exhaustive), args, pairs)
    cost, i, j, m_p, m_d, wp, wd = res
    return float(cost), int(i), int(j), int(m_p), int(m_d), float(wp), float(wd)


def run_reference(f, v, time_to, mp, o, d, p, t_now, latest_p, dropoff_base, walk_speed, max_extra, c1, c2, rq,
                  exhaustive, paper=0):
    cost, i, j, m_p, m_d, wp, wd = mp_insertion_reference(f, v, time_to, t_now, int(o), int(d), mp, walk_speed,
                                                          latest_p, dropoff_base, int(p), max_extra, c1, c2,
                                                          rq.board_time, rq.direct, exhaustive, paper)
    return float(cost), int(i), int(j), int(m_p), int(m_d), float(wp), float(wd)


def set_choice(rq, r, res, t_now, walk_speed, dropoff_base, time_to):
    """What ``greedy_window`` writes for the chosen meeting points before ``apply_insertion``."""
    _, _, _, m_p, m_d, wp, wd = res
    rq.pickup_node[r] = m_p
    rq.dropoff_node[r] = m_d
    rq.walk_pickup_m[r] = wp
    rq.walk_dropoff_m[r] = wd
    rq.ready[r] = t_now + wp / walk_speed
    rq.direct[r] = float(time_to[m_d, m_p])
    rq.latest_dropoff[r] = dropoff_base + rq.direct[r]


def check_choice(f, v, rq, r, res, mp, o, d, time_to, t_now, walk_speed, dropoff_base, max_extra, c1, c2):
    """The kernel's answer, re-simulated independently: valid meeting points, feasible, of the cost claimed."""
    cost, i, j, m_p, m_d, wp, wd = res
    nodes_p, dist_p = mp.of(o)
    nodes_d, dist_d = mp.of(d)
    assert m_p in nodes_p and wp == dist_p[list(nodes_p).index(m_p)], "pickup point not in M_o, or wrong walk"
    assert m_d in nodes_d and wd == dist_d[list(nodes_d).index(m_d)], "dropoff point not in M_d, or wrong walk"
    assert 0 <= wp <= mp.max_walk_m and 0 <= wd <= mp.max_walk_m
    stops = counted_stops(f, v)
    n = len(stops)
    imin = 1 if (n > 0 and f.arrived[v] == 1) else 0
    assert imin <= i <= j <= n
    t0 = max(float(f.t_loc[v]), t_now) if n == 0 else float(f.t_loc[v])
    set_choice(rq, r, res, t_now, walk_speed, dropoff_base, time_to)
    P = (m_p, K_PICKUP, r, int(rq.pas[r]), float(rq.ready[r]), float(rq.latest_pickup[r]))
    D = (m_d, K_DROPOFF, r, -int(rq.pas[r]), -INF, float(rq.latest_dropoff[r]))
    new = stops[:i] + [P] + stops[i:j] + [D] + stops[j:]
    _, d0, h0 = schedule(int(f.loc[v]), t0, stops, time_to)
    times, d1, h1 = schedule(int(f.loc[v]), t0, new, time_to)
    assert c1 * (d1 - d0) + c2 * (h1 - h0) == pytest.approx(cost, abs=1e-9)
    bad = violations(f, v, new, times, rq, max_extra, onboard_of(rq, v))
    assert not bad, bad
    return new, times


# ----------------------------------------------------------------------------------------------
# 1. meeting-point sets against scipy


@st.composite
def walk_graphs(draw):
    """Any digraph (not necessarily connected), parallel edges and both directions, lengths 0..60 m."""
    n = draw(st.integers(2, 30))
    node = st.integers(0, n - 1)
    length = st.one_of(st.integers(1, 60), st.just(0), st.integers(1, 60).map(lambda x: x + 0.25))
    m = draw(st.integers(1, 3 * n))
    edges = draw(st.lists(st.tuples(node, node, length), min_size=m, max_size=m))
    return n, [(u, v, 1.0, float(w)) for u, v, w in edges]


@pytest.mark.slow
@given(g=walk_graphs(), max_walk=st.one_of(st.just(0.0), st.integers(0, 100).map(float),
                                           st.integers(60, 400).map(float), st.just(1e6)))
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_meeting_points_match_scipy(g, max_walk):
    n, edges = g
    net = build_network(n, edges)
    mp = meeting_points(net, max_walk, use_cache=False)
    assert mp.indptr.shape == (n + 1,) and mp.indptr[0] == 0 and mp.indptr[-1] == mp.nodes.shape[0]
    assert mp.nodes.shape == mp.dist_m.shape
    assert mp.max_walk_m == max_walk
    dist = walk_distances(net)
    # the undirected graph itself: symmetric, one edge per pair, the shortest
    wp, wi, wl = walking_graph(net)
    got = np.full((n, n), np.inf)
    for u in range(n):
        for k in range(wp[u], wp[u + 1]):
            assert got[u, wi[k]] == np.inf, "parallel edges left in the walking graph"
            got[u, wi[k]] = wl[k]
    want = np.full((n, n), np.inf)
    for u, v, _, length in edges:
        want[u, v] = want[v, u] = min(want[u, v], length)
    np.fill_diagonal(got, np.inf)
    np.fill_diagonal(want, np.inf)
    assert np.array_equal(got, want)
    sizes = []
    for v in range(n):
        nodes, dm = mp.of(v)
        sizes.append(len(nodes))
        assert nodes[0] == v and dm[0] == 0.0, "the node itself must come first, at 0 m"
        assert len(set(nodes.tolist())) == len(nodes), "duplicate nodes in a set"
        rest = list(zip(dm[1:].tolist(), nodes[1:].tolist()))
        assert rest == sorted(rest), "rows must be sorted by (distance, node id)"
        if max_walk == 0:
            assert nodes.tolist() == [v] and dm.tolist() == [0.0]
            continue
        within = np.flatnonzero(dist[v] <= max_walk)
        assert sorted(nodes.tolist()) == sorted(within.tolist())
        np.testing.assert_allclose(dm, dist[v, nodes], rtol=0, atol=1e-9)
    if mp.indptr[-1] > 16 * n + 16:
        event("CSR output grown past its first capacity")
    event(f"largest set: {min(max(sizes), 10)}{'+' if max(sizes) >= 10 else ''}")


def test_meeting_points_cache_round_trip(tmp_path):
    net = build_network(4, [(0, 1, 1, 30), (1, 2, 1, 40), (2, 3, 1, 50), (3, 0, 1, 60)])
    first = meeting_points(net, 75, cache=tmp_path)
    again = meeting_points(net, 75, cache=tmp_path)
    assert not first.cache_hit and again.cache_hit
    for a in ("indptr", "nodes", "dist_m"):
        assert np.array_equal(getattr(first, a), getattr(again, a))
    assert first.of(0)[0].tolist() == [0, 1, 3, 2] and first.of(0)[1].tolist() == [0.0, 30.0, 60.0, 70.0]
    # another D_w is another cache entry
    other = meeting_points(net, 35, cache=tmp_path)
    assert not other.cache_hit and other.of(0)[0].tolist() == [0, 1]


def test_node_itself_first_even_with_zero_length_edges():
    # 3 -> 0 is 0 m long: node 0 is at 0 m from 3 but 3 still comes first in its own set
    net = build_network(4, [(3, 0, 1, 0.0), (0, 1, 1, 10.0), (1, 2, 1, 10.0), (2, 3, 1, 10.0)])
    mp = meeting_points(net, 15, use_cache=False)
    assert mp.of(3)[0].tolist() == [3, 0, 1, 2] and mp.of(3)[1].tolist() == [0.0, 0.0, 10.0, 10.0]
    assert mp.of(0)[0].tolist() == [0, 3, 1, 2] and mp.of(0)[1].tolist() == [0.0, 0.0, 10.0, 10.0]


def test_meeting_points_of_a_network_without_edges():
    n = 3
    net = Network("empty", np.arange(n), np.zeros(n), np.zeros(n), np.zeros(n + 1, np.int64),
                  np.zeros(0, np.int32), np.zeros(0), np.zeros(0))
    mp = meeting_points(net, 100, use_cache=False)
    assert mp.nodes.tolist() == [0, 1, 2]


# ----------------------------------------------------------------------------------------------
# 2. the Wallar Manhattan graph


@pytest.mark.slow
@pytest.mark.realdata
def test_manhattan_meeting_points_at_400_m(shared_data):
    from starsplus.inputs.network import load_network

    path = require(shared_data, "network/manhattan_wallar")
    require(shared_data, "network/manhattan_wallar/points.csv.gz")
    net = load_network(path, "wallar")
    meeting_points(net, 50, use_cache=False)  # load the compiled kernel first
    t0 = time.perf_counter()
    mp = meeting_points(net, 400, use_cache=False)
    took = time.perf_counter() - t0
    print(f"\nManhattan ({net.n_nodes} nodes): {mp.mean_size:.2f} meeting points per node within 400 m "
          f"(paper: 29), computed in {took:.3f} s")
    n = net.n_nodes
    sizes = np.diff(mp.indptr)
    assert (sizes >= 1).all()
    assert (mp.nodes[mp.indptr[:-1]] == np.arange(n)).all() and (mp.dist_m[mp.indptr[:-1]] == 0).all()
    assert mp.dist_m.max() <= 400.0
    # walking is symmetric: u in M_v at x m iff v in M_u at x m
    rows = np.repeat(np.arange(n), sizes)
    fwd = np.lexsort((mp.nodes, rows))
    bwd = np.lexsort((rows, mp.nodes))
    assert np.array_equal(rows[fwd], mp.nodes[bwd]) and np.array_equal(mp.nodes[fwd], rows[bwd])
    np.testing.assert_allclose(mp.dist_m[fwd], mp.dist_m[bwd], rtol=0, atol=1e-6)
    # every row against scipy's Dijkstra (limited to 400 m) on the undirected driving graph, built
    # here independently of walking_graph: the shortest of each pair's edges, either way, kept
    from scipy.sparse import csr_matrix

    u, v = np.minimum(net.edge_sources, net.indices), np.maximum(net.edge_sources, net.indices)
    shortest = pd.DataFrame({"u": u, "v": v, "m": net.length_m}).groupby(["u", "v"], as_index=False)["m"].min()
    g = csr_matrix((shortest["m"].to_numpy(), (shortest["u"].to_numpy(), shortest["v"].to_numpy())), shape=(n, n))
    assert g.nnz == len(shortest)  # no pair summed twice
    scipy_sizes = np.zeros(n, np.int64)
    for lo in range(0, n, 512):
        rows_ = np.arange(lo, min(n, lo + 512))
        dist = dijkstra(g, directed=False, indices=rows_, limit=400.0 + 1e-6)
        for k, node in enumerate(rows_):
            nodes, dm = mp.of(node)
            within = np.flatnonzero(dist[k] <= 400.0)
            scipy_sizes[node] = within.size
            assert sorted(nodes.tolist()) == within.tolist(), node  # exactly the same set
            np.testing.assert_allclose(dm, dist[k, nodes], rtol=0, atol=1e-6)
    # so the mean size is scipy's too (the paper's is 29)
    assert mp.mean_size == scipy_sizes.mean()


# ----------------------------------------------------------------------------------------------
# 3-4. kernel vs reference; exhaustive vs two-stage vs stage 1


@st.composite
def mp_scenarios(draw):
    """A strongly connected digraph (ring + chords, integer times 1..20 s, lengths 0..120 m) and requests."""
    n = draw(st.integers(5, 11))
    time_ = st.integers(1, 20)
    length = st.one_of(st.integers(5, 80), st.just(0))
    edges = {(u, (u + 1) % n): (draw(time_), draw(length)) for u in range(n)}
    for u, w_, t, ln in draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), time_, length),
                                      max_size=2 * n)):
        if u != w_ and (u, w_) not in edges:
            edges[(u, w_)] = (t, ln)
    node = st.integers(0, n - 1)
    k = draw(st.integers(1, 6))
    specs = []
    t = 0.0
    for _ in range(k):
        t += draw(st.integers(0, 80)) / 2.0
        specs.append({
            "t": t, "o": draw(node), "d": draw(node), "p": draw(st.sampled_from([1, 1, 1, 2, 3])),
            "wait": float(draw(st.integers(0, 300))), "total": float(draw(st.integers(0, 400))),
            "roam": draw(st.one_of(st.none(), st.none(), st.none(), node)),
        })
    return {
        "n": n, "edges": [(u, v, float(tm), float(ln)) for (u, v), (tm, ln) in edges.items()],
        "cap": draw(st.integers(1, 4)), "start": draw(node), "specs": specs,
        "max_walk": draw(st.one_of(st.just(0.0), st.integers(0, 150).map(float), st.integers(100, 260).map(float))),
        "walk_speed": draw(st.sampled_from([0.5, 1.0, 2.0, 4.0])),
        "max_extra": draw(st.one_of(st.just(INF), st.integers(0, 150).map(float))),
        "c1": draw(st.sampled_from([1.0, 0.5, 2.0])),
        "c2": draw(st.sampled_from([1.0, 0.0, 0.25, 2.0])),
        "crun": draw(st.sampled_from([0.0, 5.0])),
        "max_stops": draw(st.sampled_from([16, 16, 6])),
        "apply": draw(st.sampled_from(["two-stage", "exhaustive"])),
        "paper": draw(st.sampled_from([0, 1, 2])),  # dispatch.insertion: exhaustive 0, two-stage 1, joint 2
    }


def compare(kern, ref, label):
    assert math.isinf(kern[0]) == math.isinf(ref[0]), f"{label}: feasibility differs"
    if math.isinf(kern[0]):
        assert kern[1:5] == (-1, -1, -1, -1) and ref[1:5] == (-1, -1, -1, -1)
        return
    assert kern[0] == pytest.approx(ref[0], abs=1e-9), f"{label}: cost differs"
    # Every time here is exact (integer edge times, integer walks at a power-of-two walking
    # speed), so costs are equal to the bit and both break ties the same way (first pickup point,
    # then first dropoff point, in set order; then the earliest (i, j)): the choice is the same too.
    assert kern[1:] == ref[1:], f"{label}: different choice at the same cost (tie broken differently)"


def check_bounds(f, time_to, mp, o, d, t_now, lp, c1, c2, cost):
    """The greedy dispatcher's exact shortcuts hold for vehicle 0: the cost bound of an idle vehicle
    (``_bound_order``) and ``mp_insertion``'s bound of the whole vehicle are never above its cost,
    and the one-lookup reachability bound of the candidate search prunes only a vehicle that
    reaches no pickup point in time."""
    order, bound = np.empty(1, np.int64), np.empty(1)
    _, ride_lb = _bound_order(np.zeros(1, np.int32), 1, order, bound, f.loc, f.n_stops, f.s_kind, time_to, o, d,
                              mp.indptr, mp.nodes, c1)
    idle = f.n_stops[0] == 0 or f.s_kind[0, 0] == K_ROAM
    assert (bound[0] == -INF) == (not idle)
    assert bound[0] <= cost  # infeasible (inf) included
    assert ride_lb <= min(float(time_to[m_d, m_p]) for m_p in mp.of(o)[0] for m_d in mp.of(d)[0])
    n, t0, drive, hold = timetable(f.loc, f.t_loc, f.n_stops, f.onboard, f.s_node, f.s_kind, f.s_pass, f.s_earliest,
                                   0, time_to, t_now, np.empty((SCRATCH_ROWS, f.s_node.shape[1] + 1)))
    if n >= 0:
        assert min(c1, c2) * (t_now + ride_lb - (t0 + drive + hold)) - max(c2 - c1, 0.0) * hold <= cost
    nodes_p, _ = mp.of(o)
    t_start = max(float(f.t_loc[0]), t_now) if idle else float(f.t_loc[0])
    reach_o = max(float(time_to[o, m]) for m in nodes_p)
    lv = int(f.loc[0])
    if t_start + float(time_to[o, lv]) - reach_o > lp + BOUND_SLACK_S:
        assert all(t_start + float(time_to[m, lv]) > lp for m in nodes_p)
        event("a vehicle pruned by the one-lookup reachability bound")
    if idle and bound[0] > -INF and cost < INF and bound[0] > cost - 30:
        event("an idle vehicle's cost bound within 30 s of its cost")


@pytest.mark.slow
@given(sc=mp_scenarios())
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_mp_kernel_matches_reference(sc):
    net = build_network(sc["n"], sc["edges"])
    time_to, next_hop_to = compute_matrices(net)
    mp = meeting_points(net, sc["max_walk"], use_cache=False)
    specs = sc["specs"]
    t = np.array([s["t"] for s in specs])
    o = np.array([s["o"] for s in specs], np.int32)
    d = np.array([s["d"] for s in specs], np.int32)
    rq = new_requests(t, o, d, np.array([s["p"] for s in specs], np.int32), time_to[d, o].astype(np.float64),
                      0.0, 0.0)
    for r, s in enumerate(specs):
        rq.latest_pickup[r] = s["t"] + s["wait"]
    f = new_fleet(np.array([sc["cap"]], np.int32), np.array([sc["start"]], np.int32), sc["max_stops"], 256)
    ws, max_extra, c1, c2 = sc["walk_speed"], sc["max_extra"], sc["c1"], sc["c2"]
    event(f"mean set size {min(round(mp.mean_size), 6)}{'+' if mp.mean_size >= 6 else ''}")
    for r, s in enumerate(specs):
        t_now = s["t"] + sc["crun"]
        advance(f, rq, time_to, next_hop_to, 0, t_now)
        if s["roam"] is not None and f.n_stops[0] == 0:
            assign_roam(f, 0, s["roam"], t_now)
            event("vehicle roaming")
        if f.arrived[0]:
            event("vehicle holding at its first stop")
        if f.onboard[0]:
            event("riders on board")
        lp, base = float(rq.latest_pickup[r]), s["t"] + s["total"]
        common = (f, 0, time_to, mp, s["o"], s["d"], s["p"], t_now, lp, base, ws, max_extra, c1, c2, rq)
        res = {}
        paper = sc["paper"]
        for mode, exhaustive in (("two-stage", False), ("exhaustive", True)):
            kern = run_kernel(*common, exhaustive, paper)
            ref = run_reference(*common, exhaustive, paper)
            note(f"request {r} {mode}: kernel {kern} reference {ref} stops {stop_list(f)}")
            compare(kern, ref, mode)
            if not math.isinf(kern[0]):
                check_choice(f, 0, rq, r, kern, mp, s["o"], s["d"], time_to, t_now, ws, base, max_extra, c1, c2)
                if kern[5] > 0 or kern[6] > 0:
                    event("a walk in the chosen insertion")
                if float(rq.ready[r]) > t_now and kern[1] < len(counted_stops(f)):
                    event("a walking rider picked up before existing stops")
            res[mode] = kern
        two, exh = res["two-stage"], res["exhaustive"]
        check_bounds(f, time_to, mp, s["o"], s["d"], t_now, lp, c1, c2, min(two[0], exh[0]))
        # 4. the exhaustive search is never worse; two-stage is never worse than its stage 1
        assert exh[0] <= two[0] + 1e-9
        if exh[0] < two[0] - 1e-9:
            event("exhaustive beats two-stage")
        stage1 = INF
        nodes_p, dist_p = mp.of(s["o"])
        for m_p, wp in zip(nodes_p, dist_p):
            ride = float(time_to[s["d"], m_p])
            c, *_ = best_insertion(f, 0, time_to, t_now, int(m_p), int(s["d"]), t_now + wp / ws, lp, base + ride,
                                   ride, s["p"], max_extra, c1, c2, rq.board_time, rq.direct, paper)
            stage1 = min(stage1, c)
        assert math.isinf(stage1) == math.isinf(two[0])
        assert two[0] <= stage1 + 1e-9
        if two[0] < stage1 - 1e-9:
            event("stage 2 improves on stage 1")
        if sc["max_walk"] == 0:
            # D_w = 0: the sets are {o} and {d}, exactly RP's insertion
            assert mp.of(s["o"])[0].tolist() == [s["o"]]
            direct = float(time_to[s["d"], s["o"]])
            rp = best_insertion(f, 0, time_to, t_now, s["o"], s["d"], t_now, lp, base + direct, direct, s["p"],
                                max_extra, c1, c2, rq.board_time, rq.direct, paper)
            assert two[:3] == exh[:3] == tuple(rp[:3])
        # 5. every pair of points: the paper's insertion readings are never better than every (i, j)
        other = run_kernel(*common, True, 0 if paper else 1)
        heur, full = (exh, other) if paper else (other, exh)
        assert full[0] <= heur[0] + 1e-9
        if full[0] < heur[0] - 1e-9:
            event("exhaustive insertion beats the paper's")
        # apply one of them the way greedy_window does
        chosen = res[sc["apply"]]
        if math.isinf(chosen[0]):
            rq.status[r] = REJECTED
            continue
        set_choice(rq, r, chosen, t_now, ws, base, time_to)
        apply_insertion(f, rq, 0, chosen[1], chosen[2], r, t_now)
    # drive the plan to the end: what was planned happens, within every constraint
    planned = {}
    times, *_ = schedule(int(f.loc[0]), float(f.t_loc[0]), stop_list(f), time_to)
    for (_nd, kind, req, *_), (a, dep) in zip(stop_list(f), times):
        planned[(req, kind)] = dep if kind == K_PICKUP else a
    advance(f, rq, time_to, next_hop_to, 0, INF)
    assert f.n_stops[0] == 0 and f.onboard[0] == 0 and f.state[0] == FOR_HIRE
    assert f.counters[1] == 0, "invalid state-machine transitions"
    for (req, kind), tp in planned.items():
        if kind in (K_PICKUP, K_DROPOFF):
            assert (rq.board_time[req] if kind == K_PICKUP else rq.drop_time[req]) == tp
    ok = rq.status != REJECTED
    assert (rq.status[ok] == DELIVERED).all()
    assert (rq.board_time[ok] >= rq.ready[ok]).all()
    assert (rq.board_time[ok] <= rq.latest_pickup[ok]).all()
    assert (rq.drop_time[ok] <= rq.latest_dropoff[ok]).all()
    assert (rq.drop_time[ok] - rq.board_time[ok] - rq.direct[ok] <= max_extra).all()
    assert (rq.walk_pickup_m[ok] <= sc["max_walk"]).all() and (rq.walk_dropoff_m[ok] <= sc["max_walk"]).all()


# ----------------------------------------------------------------------------------------------
# 5-6. hand-made: holding for a walking rider, and the riders on board

# (time s, length m). Walking 0 <-> 1 is 100 m (80 s at 1.25 m/s); driving 1 -> 0 takes 130 s.
# Walking sets within 150 m: M_0 = {0, 1}, M_1 = {1, 0}, every other set is the node alone.
HOLD_EDGES = [(0, 1, 10, 100), (1, 2, 10, 500), (2, 3, 60, 500), (3, 0, 60, 500), (4, 1, 5, 600), (1, 4, 5, 600)]
WALK_SPEED = 1.25


@pytest.fixture(scope="module")
def hold_net():
    net = build_network(5, [(u, v, float(t), float(ln)) for u, v, t, ln in HOLD_EDGES])
    time_to, next_hop_to = compute_matrices(net)
    mp = meeting_points(net, 150.0, use_cache=False)
    assert mp.of(0)[0].tolist() == [0, 1] and mp.of(2)[0].tolist() == [2]
    return time_to, next_hop_to, mp


def hold_requests(time_to, specs):
    t = np.array([s[0] for s in specs], np.float64)
    o = np.array([s[1] for s in specs], np.int32)
    d = np.array([s[2] for s in specs], np.int32)
    return new_requests(t, o, d, np.ones(len(specs), np.int32), time_to[d, o].astype(np.float64), 300.0, 600.0)


@pytest.mark.parametrize("c2, m_p, cost", [(1.0, 1, 15.0 + 75.0), (0.5, 1, 15.0 + 37.5), (0.0, 1, 15.0),
                                           (2.0, 0, 155.0)])
def test_vehicle_holds_for_the_walking_rider(hold_net, c2, m_p, cost):
    time_to, next_hop_to, mp = hold_net
    # the vehicle idles at 4, next to node 1; the rider asks at t = 0 at node 0 for node 2 (C_run 5 s).
    # Pickup at 0: drive 4 -> 1 -> 2 -> 3 -> 0 (135 s) + ride 0 -> 2 (20 s), no hold: 155.
    # Pickup at 1: drive 4 -> 1 (5 s), hold from 10 s until the rider is ready at 5 + 100 / 1.25 = 85 s
    # (75 s), ride 1 -> 2 (10 s): 15 + 75 c2.
    rq = hold_requests(time_to, [(0.0, 0, 2)])
    f = new_fleet(np.array([4], np.int32), np.array([4], np.int32), 16, 64)
    t_now, base = 5.0, 0.0 + 600.0
    common = (f, 0, time_to, mp, 0, 2, 1, t_now, float(rq.latest_pickup[0]), base, WALK_SPEED, INF, 1.0, c2, rq)
    for exhaustive, paper in itertools.product((False, True), (0, 1)):
        kern = run_kernel(*common, exhaustive, paper)
        assert kern == run_reference(*common, exhaustive, paper)
        assert kern[0] == cost and kern[1:5] == (0, 0, m_p, 2)
        assert kern[5] == (100.0 if m_p == 1 else 0.0) and kern[6] == 0.0
    set_choice(rq, 0, kern, t_now, WALK_SPEED, base, time_to)
    ready = t_now + kern[5] / WALK_SPEED
    assert rq.ready[0] == ready
    apply_insertion(f, rq, 0, kern[1], kern[2], 0, t_now)
    if m_p == 1:
        advance(f, rq, time_to, next_hop_to, 0, 50.0)  # at the pickup point, waiting for the rider
        assert f.loc[0] == 1 and f.arrived[0] == 1 and f.state[0] == TRANSITION_HOLD
        assert math.isnan(rq.board_time[0])
    advance(f, rq, time_to, next_hop_to, 0, INF)
    assert rq.status[0] == DELIVERED and f.counters[1] == 0
    rows = np.arange(int(f.counters[0]))
    pick = rows[(f.log_kind[rows] == K_PICKUP) & (f.log_req[rows] == 0)]
    assert len(pick) == 1
    arr, dep = f.log_arr[pick[0]], f.log_dep[pick[0]]
    assert f.log_node[pick[0]] == m_p and rq.board_time[0] == dep
    if m_p == 1:  # the vehicle is there first and holds until the rider is ready
        assert ready == 85.0 == rq.board_time[0] == dep
        assert arr == 10.0 < dep and dep - arr == 75.0
        assert rq.drop_time[0] == 95.0
    else:  # no walk: the rider is ready at the decision time and waits for the vehicle
        assert ready == 5.0 and arr == dep == rq.board_time[0] == 140.0
        assert rq.drop_time[0] == 160.0
    # the start row: the idle vehicle left node 4 at the decision time
    assert f.log_dep[0] == t_now


@pytest.fixture()
def rider_on_board(hold_net):
    """Rider 0 (4 -> 2) on board, the vehicle just past 4 (loc 1 at 5 s), due at 2 by 25 s."""
    time_to, next_hop_to, _ = hold_net
    rq = hold_requests(time_to, [(0.0, 4, 2), (0.0, 0, 2)])
    rq.latest_dropoff[0] = 0.0 + rq.direct[0] + 10.0  # 15 s direct: 10 s of slack
    f = new_fleet(np.array([4], np.int32), np.array([4], np.int32), 16, 64)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)
    advance(f, rq, time_to, next_hop_to, 0, 0.0)
    assert rq.status[0] == ONBOARD and f.onboard[0] == 1
    assert (int(f.loc[0]), float(f.t_loc[0]), int(f.n_stops[0])) == (1, 5.0, 1)
    return f, rq


def test_a_hold_that_makes_the_rider_on_board_late_is_refused(hold_net, rider_on_board):
    time_to, next_hop_to, mp = hold_net
    f, rq = rider_on_board
    t_now, base, lp = 0.0, 600.0, 300.0
    # rider 1 at node 0 could walk to node 1 (ready at 80 s), where the vehicle is at 5 s: picking
    # it up there first holds 75 s and drops rider 0 at 90 s, past its 25 s. So rider 1 must be
    # served after rider 0's dropoff (15 s): 2 -> 3 -> 0 (135 s) and 0 -> 2, or 2 -> 3 -> 0 -> 1
    # (145 s) and 1 -> 2: both 140 s of added driving, the tie going to the first point (0).
    common = (f, 0, time_to, mp, 0, 2, 1, t_now, lp, base, WALK_SPEED, INF, 1.0, 1.0, rq)
    for exhaustive, paper in itertools.product((False, True), (0, 1)):
        kern = run_kernel(*common, exhaustive, paper)
        assert kern == run_reference(*common, exhaustive, paper)
        assert kern[:5] == (140.0, 1, 1, 0, 2)
    set_choice(rq, 1, kern, t_now, WALK_SPEED, base, time_to)
    apply_insertion(f, rq, 0, 1, 1, 1, t_now)
    advance(f, rq, time_to, next_hop_to, 0, INF)
    assert rq.drop_time[0] == 15.0 <= rq.latest_dropoff[0]
    assert rq.board_time[1] == 135.0 and rq.drop_time[1] == 155.0
    assert f.counters[1] == 0


def test_the_hold_is_taken_when_the_rider_on_board_has_time(hold_net, rider_on_board):
    # the same case with a loose deadline for rider 0: the hold at node 1 (75 s) is cheapest,
    # which shows that it is the deadline that refuses it above
    time_to, _, mp = hold_net
    f, rq = rider_on_board
    rq.latest_dropoff[0] = 1000.0
    f.s_latest[0, 0] = 1000.0
    common = (f, 0, time_to, mp, 0, 2, 1, 0.0, 300.0, 600.0, WALK_SPEED, INF, 1.0, 1.0, rq)
    for exhaustive, paper in itertools.product((False, True), (0, 1)):
        kern = run_kernel(*common, exhaustive, paper)
        assert kern == run_reference(*common, exhaustive, paper)
        assert kern[:5] == (75.0, 0, 0, 1, 2)


def test_no_insertion_when_waiting_for_the_dropoff_is_too_late(hold_net, rider_on_board):
    # rider 1 must board by 100 s: after rider 0's dropoff the vehicle reaches 0 at 135 s or 1 at
    # 145 s, and before it the hold makes rider 0 late: infeasible
    time_to, _, mp = hold_net
    f, rq = rider_on_board
    common = (f, 0, time_to, mp, 0, 2, 1, 0.0, 100.0, 600.0, WALK_SPEED, INF, 1.0, 1.0, rq)
    for exhaustive, paper in itertools.product((False, True), (0, 1)):
        kern = run_kernel(*common, exhaustive, paper)
        assert kern == run_reference(*common, exhaustive, paper)
        assert math.isinf(kern[0]) and kern[1:5] == (-1, -1, -1, -1)


# ----------------------------------------------------------------------------------------------
# 7. end to end, synthetic

SYNTH = ["demand.n_requests=1500", "fleet.size=30", "demand.duration_s=3600"]


@pytest.fixture(scope="module")
def synth_runs(tmp_path_factory):
    """RPMP two-stage and exhaustive at 300 m, RP without the key, and D_w = 0."""
    tmp = tmp_path_factory.mktemp("mp-runs")
    variants = {
        "two-stage": ["constraints.max_walk_m=300"],
        "two-stage-unpruned": ["constraints.max_walk_m=300", "dispatch.pruning=false"],
        "exhaustive": ["constraints.max_walk_m=300", 'dispatch.meeting_points="exhaustive"'],
        "rp": [],
        "zero": ["constraints.max_walk_m=0"],
    }
    out = {}
    with pytest.MonkeyPatch.context() as m:
        m.setenv("STARSPLUS_CACHE", str(tmp / "cache"))
        for name, extra in variants.items():
            cfg, base = load_config(None, SYNTH + extra)
            metrics, run_dir = run_scenario(cfg, base, tmp / name)
            out[name] = (cfg, metrics, run_dir)
    print("\nsynthetic service rates: " + ", ".join(f"{k} {v[1]['service_rate_pct']:.2f}%" for k, v in out.items())
          + "; mean walks (pickup/dropoff, m): " + ", ".join(
              f"{k} {v[1]['w_pick_m']:.1f}/{v[1]['w_drop_m']:.1f}" for k, v in out.items()))
    return out


@pytest.mark.parametrize("name", ["two-stage", "exhaustive"])
def test_synthetic_rpmp_run_passes_the_audit(synth_runs, name):
    cfg, metrics, out = synth_runs[name]
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    run = json.loads((out / "run.json").read_text())
    assert run["meeting_points"]["search"] == name and run["meeting_points"]["max_walk_m"] == 300
    assert run["meeting_points"]["mean_per_node"] > 1
    req = pd.read_parquet(out / "requests.parquet")
    served = req[req["status"] == "served"]
    assert len(served) > 0
    for col in ("walk_pickup_m", "walk_dropoff_m"):
        w = served[col].to_numpy()
        assert ((w >= 0) & (w <= 300.0)).all(), col
        assert (w > 0).any(), f"nobody walks ({col})"
    assert (served["pickup_node"] != served["origin_node"]).any()
    assert metrics["w_pick_m"] > 0 and metrics["w_drop_m"] > 0
    # the vehicle leaves a pickup point only once the rider has walked there (from the decision time)
    stops = pd.read_parquet(out / "stops.parquet")
    pick = stops[stops["kind"] == "pickup"].set_index("request_id")
    dep = pick.loc[served["request_id"].to_numpy(), "departure_time"].to_numpy()
    ready = (served["request_time"].to_numpy() + cfg.constraints.compute_delay_s
             + served["walk_pickup_m"].to_numpy() / cfg.constraints.walk_speed_mps)
    assert (dep >= ready - 1e-6).all()
    assert (dep >= served["request_time"].to_numpy() + served["walk_pickup_m"].to_numpy()
            / cfg.constraints.walk_speed_mps).all()
    assert np.array_equal(dep, served["pickup_time"].to_numpy())
    # some vehicles really held for a walking rider
    assert (pick["departure_time"] > pick["arrival_time"]).any()


def test_synthetic_walk_zero_is_rp(synth_runs):
    _, m_rp, rp = synth_runs["rp"]
    _, m_zero, zero = synth_runs["zero"]
    assert audit_run(zero).ok
    req = pd.read_parquet(zero / "requests.parquet")
    served = req[req["status"] == "served"]
    assert (served["walk_pickup_m"] == 0).all() and (served["walk_dropoff_m"] == 0).all()
    assert (served["pickup_node"] == served["origin_node"]).all()
    for name in ("requests.parquet", "stops.parquet", "vehicles.parquet", "metrics.json"):
        assert (rp / name).read_bytes() == (zero / name).read_bytes(), name
    assert m_rp == m_zero


def test_synthetic_rpmp_candidate_pruning_is_exact(synth_runs):
    # the pruning radius grows by D_w for walking riders: it must not lose any vehicle
    _, _, pruned = synth_runs["two-stage"]
    _, _, unpruned = synth_runs["two-stage-unpruned"]
    for name in ("requests.parquet", "stops.parquet", "vehicles.parquet", "metrics.json"):
        assert (pruned / name).read_bytes() == (unpruned / name).read_bytes(), name


def test_synthetic_rpmp_serves_at_least_as_many_as_rp(synth_runs):
    # deterministic runs; on this scenario RPMP serves ~66% against RP's ~51%
    rates = {k: v[1]["service_rate_pct"] for k, v in synth_runs.items()}
    assert rates["two-stage"] >= rates["rp"], rates
    assert rates["exhaustive"] >= rates["rp"], rates


# ----------------------------------------------------------------------------------------------
# 8. end to end, the real Manhattan evening


@pytest.mark.slow
@pytest.mark.realdata
def test_real_manhattan_rpmp_evening(shared_data, tmp_path):
    require(shared_data, "network/manhattan_wallar/points.csv.gz")
    require(shared_data, "trips/engri_2013-09-01_manhattan/2013-09-01_trip_data_manhattan.csv.gz")
    window = ["demand.start=17:00", "demand.end=18:00", f"data_dir={json.dumps(str(shared_data))}"]
    results = {}
    for name, extra in (("rpmp", ["constraints.max_walk_m=400"]), ("rp", [])):
        cfg, base = load_config(EXAMPLE, window + extra)
        t0 = time.perf_counter()
        metrics, out = run_scenario(cfg, base, tmp_path / name)
        took = time.perf_counter() - t0
        report = audit_run(out)
        assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
        results[name] = metrics
        print(f"\nManhattan 17-18h {name}: {took:.1f} s, service {metrics['service_rate_pct']:.2f}%, "
              f"VMT/vehicle {metrics['vmt_mi']:.3f} mi (+d_hold {metrics['vmt_plus_d_hold_mi']:.3f}), "
              f"walks {metrics['w_pick_m']:.1f}/{metrics['w_drop_m']:.1f} m, wait {metrics['t_wait_s']:.1f} s")
    rpmp, rp = results["rpmp"], results["rp"]
    assert rpmp["n_requests"] == rp["n_requests"]
    assert 50.0 <= rpmp["w_pick_m"] <= 400.0 and 50.0 <= rpmp["w_drop_m"] <= 400.0
    assert rp["w_pick_m"] == 0.0 and rp["w_drop_m"] == 0.0
    # the paper's finding: meeting points cut the vehicle miles
    assert rpmp["vmt_mi"] < rp["vmt_mi"]
