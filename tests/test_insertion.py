"""The insertion kernel against its plain-Python twins, and the schedules it produces.

Both searches (``dispatch.insertion``): ``exhaustive`` (``paper = 0``) against the brute force
over every ``(i, j)``, ``paper`` (``paper = 1``, the paper's STaRS heuristic) against its
two-stage rule written out; the paper's heuristic is never better than the exhaustive search,
and a hand-made case shows it can be worse.

Graphs have integer edge times, so every float32 travel time, every sum of them and every
request time (multiples of 0.5 s) is exact and the triangle inequality holds exactly: the
kernel's pruning must then give *exactly* the brute force's answer.

Vehicle states are built the way the simulator builds them: requests are inserted one by one
through the kernel itself (``best_insertion`` + ``apply_insertion``) and the vehicle is brought
up to each decision time with ``advance``, so riders are on board, the vehicle may be mid-route
or holding at a pickup, and stops carry ready times (holds, as for meeting points).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from starsplus.dispatch.greedy import apply_insertion
from starsplus.dispatch.insertion import best_insertion
from starsplus.dispatch.insertion_reference import (
    REFERENCES,
    best_insertion_reference,
    paper_insertion_reference,
)
from starsplus.model.fleet import (
    FOR_HIRE,
    K_DROPOFF,
    K_PICKUP,
    advance,
    assign_roam,
    new_fleet,
    new_requests,
)
from starsplus.model.layouts import ASSIGNED, DELIVERED, ONBOARD, REJECTED
from starsplus.oracle.matrix import compute_matrices
from starsplus.types import Network

INF = math.inf


# ----------------------------------------------------------------------------------------------
# helpers


def make_network(n: int, edges: dict[tuple[int, int], float]) -> Network:
    """A CSR network from ``{(u, v): travel time}`` (lengths 10 m per second, dummy coordinates)."""
    keys = sorted(edges)
    src = np.array([u for u, _ in keys], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    w = np.array([edges[k] for k in keys], dtype=np.float64)
    return Network(
        name="test", node_ids=np.arange(n, dtype=np.int64), lat=40.75 + 1e-4 * np.arange(n),
        lon=-73.99 + 1e-4 * np.arange(n), indptr=indptr, indices=np.array([v for _, v in keys], dtype=np.int32),
        length_m=10.0 * w, travel_time_s=w,
    )


def make_requests(specs, time_to):
    """RequestState from dicts with keys t, o, d, p, wait, total, hold (all seconds)."""
    t = np.array([s["t"] for s in specs], dtype=np.float64)
    o = np.array([s["o"] for s in specs], dtype=np.int32)
    d = np.array([s["d"] for s in specs], dtype=np.int32)
    p = np.array([s["p"] for s in specs], dtype=np.int32)
    direct = time_to[d, o].astype(np.float64)
    rq = new_requests(t, o, d, p, direct, 0.0, 0.0)
    for r, s in enumerate(specs):
        rq.ready[r] = s["t"] + s["hold"]
        rq.latest_pickup[r] = s["t"] + s["wait"]
        rq.latest_dropoff[r] = s["t"] + direct[r] + s["total"]
    return rq


def kernel_args(f, rq, r, time_to, t_now, max_extra, c1, c2, v=0):
    """The reference's arguments; the kernel takes them plus ``paper`` (:func:`kernel`)."""
    return (f, v, time_to, t_now, int(rq.pickup_node[r]), int(rq.dropoff_node[r]), float(rq.ready[r]),
            float(rq.latest_pickup[r]), float(rq.latest_dropoff[r]), float(rq.direct[r]), int(rq.pas[r]),
            max_extra, c1, c2, rq.board_time, rq.direct)


def kernel(*args, paper=0):
    """``best_insertion`` (default: the exhaustive search, which the brute force checks)."""
    return best_insertion(*args, paper)


REFERENCE = REFERENCES  # by the search's code: 0 exhaustive, 1 two-stage, 2 joint


def stop_list(f, v=0):
    return [(int(f.s_node[v, k]), int(f.s_kind[v, k]), int(f.s_req[v, k]), int(f.s_pass[v, k]),
             float(f.s_earliest[v, k]), float(f.s_latest[v, k])) for k in range(int(f.n_stops[v]))]


def schedule(start_node, t0, stops, time_to):
    """Independent re-simulation: per stop (arrival, departure); plus total drive and hold."""
    node, t = start_node, t0
    out = []
    drive = hold = 0.0
    for nd, _kind, _req, _pas, earliest, _latest in stops:
        leg = float(time_to[nd, node])
        a = t + leg
        dep = max(a, earliest)
        out.append((a, dep))
        drive += leg
        hold += dep - a
        node, t = nd, dep
    return out, drive, hold


def violations(f, v, stops, times, rq, max_extra, onboard_reqs):
    """Every broken constraint of a planned stop list (empty list: the plan is feasible)."""
    bad = []
    load = int(f.onboard[v])
    picked: dict[int, float] = {}
    for k, ((nd, kind, req, pas, earliest, latest), (a, dep)) in enumerate(zip(stops, times)):
        load += pas
        if load > f.cap[v] or load < 0:
            bad.append(f"stop {k}: load {load} outside [0, {f.cap[v]}]")
        if kind == K_PICKUP:
            if dep > latest or dep > rq.latest_pickup[req]:
                bad.append(f"stop {k}: pickup of {req} at {dep} after its latest {latest}")
            if dep < rq.ready[req]:
                bad.append(f"stop {k}: pickup of {req} at {dep} before it is ready {rq.ready[req]}")
            if nd != rq.pickup_node[req] or pas != rq.pas[req]:
                bad.append(f"stop {k}: pickup of {req} has the wrong node or group size")
            if req in picked:
                bad.append(f"stop {k}: second pickup of {req}")
            picked[req] = dep
        elif kind == K_DROPOFF:
            if a > latest or a > rq.latest_dropoff[req]:
                bad.append(f"stop {k}: dropoff of {req} at {a} after its latest {latest}")
            if nd != rq.dropoff_node[req] or pas != -rq.pas[req]:
                bad.append(f"stop {k}: dropoff of {req} has the wrong node or group size")
            if req in picked:
                board = picked.pop(req)
            elif req in onboard_reqs:
                board = rq.board_time[req]
                onboard_reqs = onboard_reqs - {req}
            else:
                bad.append(f"stop {k}: dropoff of {req}, which is neither on board nor picked up before")
                continue
            if a - board - rq.direct[req] > max_extra:
                bad.append(f"stop {k}: in-vehicle delay of {req} exceeds {max_extra}")
    if picked:
        bad.append(f"picked up but never dropped off: {sorted(picked)}")
    if onboard_reqs:
        bad.append(f"on board but never dropped off: {sorted(onboard_reqs)}")
    return bad


def evaluate(f, v, rq, r, i, j, time_to, t_now, c1, c2):
    """Cost of inserting request ``r`` at (i, j), by the test's own simulation (and the route)."""
    n = int(f.n_stops[v])
    stops = stop_list(f, v)
    t0 = max(float(f.t_loc[v]), t_now) if n == 0 else float(f.t_loc[v])
    P = (int(rq.pickup_node[r]), K_PICKUP, r, int(rq.pas[r]), float(rq.ready[r]), float(rq.latest_pickup[r]))
    D = (int(rq.dropoff_node[r]), K_DROPOFF, r, -int(rq.pas[r]), -INF, float(rq.latest_dropoff[r]))
    new = stops[:i] + [P] + stops[i:j] + [D] + stops[j:]
    _, d0, h0 = schedule(int(f.loc[v]), t0, stops, time_to)
    times, d1, h1 = schedule(int(f.loc[v]), t0, new, time_to)
    return c1 * (d1 - d0) + c2 * (h1 - h0), new, times, t0


def onboard_of(rq, v=0):
    return {int(r) for r in np.flatnonzero((rq.status == ONBOARD) & (rq.vehicle == v))}


# ----------------------------------------------------------------------------------------------
# strategies


@st.composite
def graphs(draw):
    """A strongly connected digraph: a directed ring plus random chords, integer times 1..20 s."""
    n = draw(st.integers(6, 15))
    edges = {(u, (u + 1) % n): draw(st.integers(1, 20)) for u in range(n)}
    for u, w_, t in draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(1, 20)),
                                  max_size=3 * n)):
        if u != w_:
            edges[(u, w_)] = min(t, edges.get((u, w_), t))
    return n, edges


@st.composite
def scenarios(draw):
    n, edges = draw(graphs())
    node = st.integers(0, n - 1)
    k = draw(st.integers(1, 8))
    specs = []
    t = 0.0
    for _ in range(k):
        t += draw(st.integers(0, 120)) / 2.0
        specs.append({
            "t": t, "o": draw(node), "d": draw(node), "p": draw(st.sampled_from([1, 1, 1, 2, 3, 4])),
            "wait": float(draw(st.integers(0, 300))), "total": float(draw(st.integers(0, 400))),
            "hold": float(draw(st.one_of(st.just(0), st.just(0), st.integers(1, 60)))),
        })
    return {
        "n": n, "edges": edges, "cap": draw(st.integers(1, 4)), "start": draw(node), "specs": specs,
        "max_extra": draw(st.one_of(st.just(INF), st.integers(0, 150).map(float))),
        "c1": draw(st.sampled_from([1.0, 0.5, 2.0, 3.0])),
        "c2": draw(st.sampled_from([1.0, 0.0, 0.25, 2.0])),
        "crun": draw(st.sampled_from([0.0, 5.0])),
        "max_stops": draw(st.sampled_from([16, 16, 6])),
        "paper": draw(st.sampled_from([0, 1, 2])),  # the search whose choices build the vehicle's state
    }


# ----------------------------------------------------------------------------------------------
# kernel == its reference (both searches), along a sequence of insertions


def check_agreement(f, rq, r, time_to, t_now, max_extra, c1, c2, paper=0):
    """Kernel == reference for one search; returns the kernel's ``(i, j)`` or None (infeasible)."""
    args = kernel_args(f, rq, r, time_to, t_now, max_extra, c1, c2)
    kc, ki, kj, kb = kernel(*args, paper=paper)
    rc, ri, rj, rb = REFERENCE[paper](*args)
    note(f"request {r} paper={paper}: kernel {(kc, ki, kj, kb)} reference {(rc, ri, rj, rb)} stops {stop_list(f)}")
    assert math.isinf(kc) == math.isinf(rc), "feasibility differs"
    if math.isinf(kc):
        assert (ki, kj) == (-1, -1) and (ri, rj) == (-1, -1)
        assert math.isinf(kb) and math.isinf(rb)
        return None
    assert kc == pytest.approx(rc, abs=1e-9)
    # the kernel's choice, re-simulated independently: feasible and of the cost it claims
    cost, new, times, _ = evaluate(f, 0, rq, r, ki, kj, time_to, t_now, c1, c2)
    assert cost == pytest.approx(kc, abs=1e-9)
    assert not violations(f, 0, new, times, rq, max_extra, onboard_of(rq))
    assert kb == times[ki][1], "t_board is not the pickup's departure"
    if paper == 1:
        # the two stages break ties the same way in both (exact times): the very same positions
        assert (ki, kj, kb) == (ri, rj, rb)
    elif (ki, kj) == (ri, rj):
        assert kb == rb
    else:  # a tie: the reference's choice must cost the same
        event("tie between insertion positions")
        cost_r, *_ = evaluate(f, 0, rq, r, ri, rj, time_to, t_now, c1, c2)
        assert cost_r == pytest.approx(kc, abs=1e-9)
    return ki, kj


@pytest.mark.slow
@given(sc=scenarios())
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_kernel_matches_reference_and_plans_are_feasible(sc):
    time_to, next_hop_to = compute_matrices(make_network(sc["n"], sc["edges"]))
    rq = make_requests(sc["specs"], time_to)
    f = new_fleet(np.array([sc["cap"]], np.int32), np.array([sc["start"]], np.int32), sc["max_stops"], 256)
    max_extra, c1, c2 = sc["max_extra"], sc["c1"], sc["c2"]
    longest = 0
    for r in range(len(rq.time)):
        t_now = float(rq.time[r]) + sc["crun"]
        advance(f, rq, time_to, next_hop_to, 0, t_now)
        if f.n_stops[0] and f.loc[0] != f.s_node[0, 0]:
            event("vehicle mid-route")
        if f.arrived[0]:
            event("vehicle holding at its first stop")
        if f.onboard[0]:
            event("riders on board")
        before = stop_list(f)
        both = [check_agreement(f, rq, r, time_to, t_now, max_extra, c1, c2, paper) for paper in (0, 1, 2)]
        args = kernel_args(f, rq, r, time_to, t_now, max_extra, c1, c2)
        exh, heur, joint = (kernel(*args, paper=code)[0] for code in (0, 1, 2))
        # each search looks at a subset of the next one's candidates: two-stage, joint, exhaustive
        assert exh <= joint <= heur
        if exh < joint:
            event("the capacity prune of the joint search cost it the optimum")
        if exh < heur:
            event("paper's heuristic worse than exhaustive" + (" (infeasible)" if math.isinf(heur) else ""))
        ij = both[sc["paper"]]
        if ij is None:
            rq.status[r] = REJECTED
            continue
        kc, *_ = kernel(*args, paper=sc["paper"])
        cost, planned, planned_times, _ = evaluate(f, 0, rq, r, *ij, time_to, t_now, c1, c2)
        apply_insertion(f, rq, 0, ij[0], ij[1], r, t_now)
        assert rq.status[r] == ASSIGNED and rq.vehicle[r] == 0
        after = stop_list(f)
        assert after == planned, "apply_insertion did not build the evaluated route"
        assert [s for s in after if s[2] != r] == before, "existing stops were reordered"
        # the plan, re-simulated from where the vehicle now is, keeps every constraint
        times, *_ = schedule(int(f.loc[0]), float(f.t_loc[0]), after, time_to)
        assert times == planned_times
        assert not violations(f, 0, after, times, rq, max_extra, onboard_of(rq))
        assert kc == pytest.approx(cost, abs=1e-9)
        longest = max(longest, int(f.n_stops[0]))
    event(f"longest stop list: {min(longest, 6)}{'+' if longest >= 6 else ''}")
    # drive the plan to the end: what happens is what was planned, within every constraint
    planned = {}
    times, *_ = schedule(int(f.loc[0]), float(f.t_loc[0]), stop_list(f), time_to)
    for (nd, kind, req, *_), (a, dep) in zip(stop_list(f), times):
        planned[(req, kind)] = dep if kind == K_PICKUP else a
    advance(f, rq, time_to, next_hop_to, 0, INF)
    assert f.n_stops[0] == 0 and f.onboard[0] == 0 and f.state[0] == FOR_HIRE
    assert f.counters[1] == 0, "invalid state-machine transitions"
    for (req, kind), t in planned.items():
        assert (rq.board_time[req] if kind == K_PICKUP else rq.drop_time[req]) == t
    ok = rq.status != REJECTED
    assert (rq.status[ok] == DELIVERED).all()
    assert (rq.board_time[ok] >= rq.ready[ok]).all()
    assert (rq.board_time[ok] <= rq.latest_pickup[ok]).all()
    assert (rq.drop_time[ok] <= rq.latest_dropoff[ok]).all()
    assert (rq.drop_time[ok] - rq.board_time[ok] - rq.direct[ok] <= max_extra).all()


# ----------------------------------------------------------------------------------------------
# hand-made examples

# 0 -> 1 -> 2 -> 3 -> 4 (3, 5, 7, 2 s), back 4 -> 0 (50 s): every path is unique and easy to add up.
LINE = {(0, 1): 3, (1, 2): 5, (2, 3): 7, (3, 4): 2, (4, 0): 50}


@pytest.fixture(scope="module")
def line():
    return compute_matrices(make_network(5, LINE))


def one_vehicle(node, cap=4, t_loc=0.0):
    f = new_fleet(np.array([cap], np.int32), np.array([node], np.int32), 16, 64)
    f.t_loc[0] = t_loc
    return f


def test_idle_vehicle_cost_is_drive_to_pickup_plus_trip(line):
    time_to, _ = line
    f = one_vehicle(0)
    rq = make_requests([{"t": 10.0, "o": 1, "d": 3, "p": 1, "wait": 100, "total": 100, "hold": 0}], time_to)
    args = kernel_args(f, rq, 0, time_to, 10.0, INF, 1.0, 1.0)
    expected = 3.0 + (5.0 + 7.0)  # tt(loc, o) + tt(o, d)
    assert kernel(*args) == (expected, 0, 0, 13.0)
    assert best_insertion_reference(*args) == (expected, 0, 0, 13.0)
    # with c1 = 2 the cost doubles; the idle vehicle starts at t_now, not at its old t_loc
    args = kernel_args(f, rq, 0, time_to, 10.0, INF, 2.0, 1.0)
    assert kernel(*args)[0] == 2 * expected


def test_hold_for_a_late_rider_is_weighted_by_c2(line):
    time_to, _ = line
    f = one_vehicle(0)
    # ready 30 s after the request: the vehicle reaches node 1 at 3 s and holds 27 s
    rq = make_requests([{"t": 0.0, "o": 1, "d": 3, "p": 1, "wait": 100, "total": 100, "hold": 30}], time_to)
    for c1, c2 in [(1.0, 1.0), (1.0, 0.0), (0.5, 2.0)]:
        args = kernel_args(f, rq, 0, time_to, 0.0, INF, c1, c2)
        expected = c1 * 15.0 + c2 * 27.0
        assert kernel(*args) == (expected, 0, 0, 30.0)
        assert best_insertion_reference(*args) == (expected, 0, 0, 30.0)


def test_too_tight_deadlines_are_infeasible(line):
    time_to, _ = line
    f = one_vehicle(0)
    # the pickup needs 3 s but only 2 s are allowed
    rq = make_requests([{"t": 0.0, "o": 1, "d": 3, "p": 1, "wait": 2, "total": 100, "hold": 0}], time_to)
    for fn in (kernel, best_insertion_reference):
        assert fn(*kernel_args(f, rq, 0, time_to, 0.0, INF, 1.0, 1.0)) == (INF, -1, -1, INF)
    # pickup is fine, but a hold of 10 s makes the dropoff 10 s late against a 5 s allowance
    rq = make_requests([{"t": 0.0, "o": 1, "d": 3, "p": 1, "wait": 100, "total": 5, "hold": 13}], time_to)
    for fn in (kernel, best_insertion_reference):
        assert fn(*kernel_args(f, rq, 0, time_to, 0.0, INF, 1.0, 1.0)) == (INF, -1, -1, INF)
    # a group larger than the vehicle
    rq = make_requests([{"t": 0.0, "o": 1, "d": 3, "p": 3, "wait": 100, "total": 100, "hold": 0}], time_to)
    f = one_vehicle(0, cap=2)
    for fn in (kernel, best_insertion_reference):
        assert fn(*kernel_args(f, rq, 0, time_to, 0.0, INF, 1.0, 1.0)) == (INF, -1, -1, INF)


def test_shared_ride_on_the_way_costs_nothing_extra(line):
    time_to, _ = line
    f = one_vehicle(0)
    specs = [{"t": 0.0, "o": 0, "d": 4, "p": 1, "wait": 100, "total": 100, "hold": 0},
             {"t": 0.0, "o": 1, "d": 3, "p": 1, "wait": 100, "total": 100, "hold": 0}]
    rq = make_requests(specs, time_to)
    c, i, j, _ = kernel(*kernel_args(f, rq, 0, time_to, 0.0, INF, 1.0, 1.0))
    assert (c, i, j) == (17.0, 0, 0)
    apply_insertion(f, rq, 0, i, j, 0, 0.0)
    # 1 -> 3 lies on 0 -> 4: P and D go between the existing pickup and dropoff, for free
    args = kernel_args(f, rq, 1, time_to, 0.0, INF, 1.0, 1.0)
    assert kernel(*args) == (0.0, 1, 1, 3.0)
    assert best_insertion_reference(*args) == (0.0, 1, 1, 3.0)
    # the paper's heuristic finds it too: D at the end, P before D0 (65 s more, tied with after D0:
    # the lower index); stage 2 then moves D before D0, where it costs nothing
    assert kernel(*args, paper=1) == paper_insertion_reference(*args) == (0.0, 1, 1, 3.0)
    # a capacity-1 vehicle cannot share: the second rider goes after the first (4 -> 0 -> 1 -> 3)
    f1 = one_vehicle(0, cap=1)
    apply_insertion(f1, rq, 0, 0, 0, 0, 0.0)
    args = kernel_args(f1, rq, 1, time_to, 0.0, INF, 1.0, 1.0)
    assert kernel(*args) == best_insertion_reference(*args) == (50.0 + 3.0 + 12.0, 2, 2, 70.0)


def test_max_extra_forbids_a_detour_for_the_rider_on_board(line):
    time_to, _ = line
    # riders 0: 1 -> 2 (5 s direct) and 1: 0 -> 3 (15 s). Sharing from 0 keeps both direct.
    specs = [{"t": 0.0, "o": 1, "d": 2, "p": 1, "wait": 100, "total": 100, "hold": 0},
             {"t": 0.0, "o": 0, "d": 3, "p": 1, "wait": 100, "total": 100, "hold": 20}]
    rq = make_requests(specs, time_to)
    f = one_vehicle(0)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)  # 0 -> [P0 @1] -> [D0 @2]
    # the new rider is only ready at 20 s at node 0: serving it first delays rider 0 a lot,
    # serving it after means 2 -> 4 -> 0 (59 s) first
    for extra in (INF, 10.0, 0.0):
        args = kernel_args(f, rq, 1, time_to, 0.0, extra, 1.0, 1.0)
        assert kernel(*args) == best_insertion_reference(*args)


def test_a_rebalancing_trip_is_dropped_for_a_request(line):
    time_to, _ = line
    f = one_vehicle(0)
    assign_roam(f, 0, 4, 0.0)
    rq = make_requests([{"t": 5.0, "o": 1, "d": 3, "p": 1, "wait": 100, "total": 100, "hold": 0}], time_to)
    args = kernel_args(f, rq, 0, time_to, 5.0, INF, 1.0, 1.0)
    # as if idle at loc 0 (the vehicle has not moved yet), starting at t_now
    assert kernel(*args) == best_insertion_reference(*args) == (15.0, 0, 0, 8.0)


def test_full_stop_list_is_infeasible(line):
    time_to, _ = line
    specs = [{"t": 0.0, "o": 1, "d": 2, "p": 1, "wait": 1000, "total": 1000, "hold": 0}] * 3
    rq = make_requests(specs, time_to)
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 4, 64)  # room for 4 stops
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)
    apply_insertion(f, rq, 0, 2, 2, 1, 0.0)
    for fn in (kernel, best_insertion_reference):
        assert fn(*kernel_args(f, rq, 2, time_to, 0.0, INF, 1.0, 1.0)) == (INF, -1, -1, INF)


# ----------------------------------------------------------------------------------------------
# the paper's heuristic against the exhaustive search


def both_searches(f, rq, r, time_to, t_now=0.0):
    """``(paper, exhaustive)``: each kernel result, checked against its reference."""
    args = kernel_args(f, rq, r, time_to, t_now, INF, 1.0, 1.0)
    heur, exh = kernel(*args, paper=1), kernel(*args, paper=0)
    assert heur == paper_insertion_reference(*args)
    assert exh == best_insertion_reference(*args)
    return heur, exh


def test_paper_capacity_pruning_misses_a_ride_before_the_next_pickup(line):
    time_to, _ = line
    # capacity 1, rider 0 to be picked up at 3 and dropped at 4; the new rider goes 1 -> 2, on the way
    specs = [{"t": 0.0, "o": 3, "d": 4, "p": 1, "wait": 1000, "total": 1000, "hold": 0},
             {"t": 0.0, "o": 1, "d": 2, "p": 1, "wait": 1000, "total": 1000, "hold": 0}]
    rq = make_requests(specs, time_to)
    f = one_vehicle(0, cap=1)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)  # 0 -> [P0 @3] -> [D0 @4]
    heur, exh = both_searches(f, rq, 1, time_to)
    # exhaustive: P and D both before P0, 0 -> 1 -> 2 -> 3 -> 4 drives no more than 0 -> 3 -> 4
    assert exh == (0.0, 0, 0, 3.0)
    # paper: with D at the end the new rider would ride along with rider 0, over capacity, so the
    # pickup index starts after D0 (i_cap = 2): 4 -> 0 -> 1 -> 2 after the plan, 50 + 3 + 5 more
    assert heur == (58.0, 2, 2, 70.0)


@pytest.fixture(scope="module")
def two_way():
    # 0 - 1 - 2 - 3 - 4, both ways (3, 5, 7, 2 s)
    edges = {(u, u + 1): w for u, w in enumerate((3, 5, 7, 2))}
    return compute_matrices(make_network(5, {**edges, **{(v, u): w for (u, v), w in edges.items()}}))


def test_paper_stage_one_picks_the_pickup_with_the_dropoff_at_the_end(two_way):
    time_to, _ = two_way
    # rider 0 to be picked up at 2 and dropped at 0; the new rider goes 4 -> 3
    specs = [{"t": 0.0, "o": 2, "d": 0, "p": 1, "wait": 1000, "total": 1000, "hold": 0},
             {"t": 0.0, "o": 4, "d": 3, "p": 1, "wait": 1000, "total": 1000, "hold": 0}]
    rq = make_requests(specs, time_to)
    f = one_vehicle(0)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)  # 0 -> [P0 @2] -> [D0 @0]: 8 + 8 s
    heur, exh = both_searches(f, rq, 1, time_to)
    # exhaustive: 0 -> 4 -> 3 -> 2 -> 0 (17 + 2 + 7 + 8 = 34 s, 18 more), the new ride first
    assert exh == (18.0, 0, 0, 17.0)
    # paper, stage 1 (D at the end, 3): P before P0 or before D0 costs 33 (0 -> 4 -> 2 -> 0 -> 3 or
    # 0 -> 2 -> 4 -> 0 -> 3), after D0 19 (0 -> 2 -> 0 -> 4 -> 3): i* = 2, and stage 2 has only j = 2
    assert heur == (19.0, 2, 2, 33.0)
