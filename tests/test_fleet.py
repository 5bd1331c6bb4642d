"""The vehicle state machine, the state-update kernel ``advance`` and the growing stop log."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.dispatch.greedy import apply_insertion
from starsplus.dispatch.insertion import best_insertion
from starsplus.model.fleet import (
    FOR_HIRE,
    FOR_SHARE,
    K_DEACTIVATE,
    K_DROPOFF,
    K_IDLE,
    K_PICKUP,
    K_ROAM,
    K_START,
    K_WAIT_STOP,
    K_WAYPOINT,
    TRANSITION_HOLD,
    advance,
    assign_deactivate,
    assign_roam,
    ensure_log_space,
    new_fleet,
    new_requests,
    transition,
)
from starsplus.model.layouts import ASSIGNED, DELIVERED, ONBOARD
from starsplus.oracle.matrix import compute_matrices
from starsplus.oracle.query import shortest_path
from starsplus.types import Network, StopKind, VehicleState

INF = math.inf
INPUTS = {"idle": K_IDLE, "roam": K_ROAM, "deactivate": K_DEACTIVATE, "wait_stop": K_WAIT_STOP,
          "pickup": K_PICKUP, "dropoff": K_DROPOFF, "start": K_START, "waypoint": K_WAYPOINT}


def make_network(n, edges):
    keys = sorted(edges)
    src = np.array([u for u, _ in keys], dtype=np.int64)
    w = np.array([edges[k] for k in keys], dtype=np.float64)
    return Network(
        name="test", node_ids=np.arange(n, dtype=np.int64), lat=40.75 + 1e-4 * np.arange(n),
        lon=-73.99 + 1e-4 * np.arange(n),
        indptr=np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64),
        indices=np.array([v for _, v in keys], dtype=np.int32), length_m=10.0 * w, travel_time_s=w,
    )


# ----------------------------------------------------------------------------------------------
# transition table (paper): rows For-hire (1), Transition-hold (2), For-share (3)

ALLOWED = {
    (FOR_HIRE, "idle"): FOR_HIRE,
    (FOR_HIRE, "roam"): FOR_HIRE,
    (FOR_HIRE, "deactivate"): TRANSITION_HOLD,
    (FOR_HIRE, "wait_stop"): TRANSITION_HOLD,
    (TRANSITION_HOLD, "idle"): FOR_HIRE,
    (TRANSITION_HOLD, "pickup"): FOR_SHARE,
    (TRANSITION_HOLD, "wait_stop"): TRANSITION_HOLD,  # a second rider at the same point (implied)
    (FOR_SHARE, "wait_stop"): TRANSITION_HOLD,
    (FOR_SHARE, "pickup"): FOR_SHARE,
    (FOR_SHARE, "dropoff"): FOR_SHARE,
}


def test_state_codes_match_the_paper():
    assert (FOR_HIRE, TRANSITION_HOLD, FOR_SHARE) == (1, 2, 3)
    assert int(VehicleState.FOR_HIRE) == 1 and int(VehicleState.FOR_SHARE) == 3
    assert K_PICKUP == int(StopKind.PICKUP) and K_IDLE == int(StopKind.IDLE)
    assert K_WAIT_STOP not in {int(k) for k in StopKind}


@pytest.mark.parametrize("state", [FOR_HIRE, TRANSITION_HOLD, FOR_SHARE])
@pytest.mark.parametrize("name", list(INPUTS))
def test_transition_table(state, name):
    expected = ALLOWED.get((state, name), -1)
    assert transition(np.int8(state), INPUTS[name], 2) == expected


def test_dropoff_that_empties_the_vehicle_makes_it_for_hire():
    assert transition(np.int8(FOR_SHARE), K_DROPOFF, 1) == FOR_SHARE
    assert transition(np.int8(FOR_SHARE), K_DROPOFF, 0) == FOR_HIRE
    # forbidden cells stay forbidden whatever the load
    assert transition(np.int8(FOR_HIRE), K_DROPOFF, 0) == -1
    assert transition(np.int8(FOR_HIRE), K_PICKUP, 1) == -1


# ----------------------------------------------------------------------------------------------
# advance

# 0 -> 1 -> 2 -> 3 -> 4 (3, 5, 7, 2 s), 4 -> 0 (50 s), plus a slow chord 0 -> 2 (20 s, never used)
LINE = {(0, 1): 3, (1, 2): 5, (2, 3): 7, (3, 4): 2, (4, 0): 50, (0, 2): 20}


@pytest.fixture(scope="module")
def line():
    return compute_matrices(make_network(5, LINE))


def one_request(time_to, o, d, t=0.0, ready=None, wait=100.0, total=100.0, p=1):
    direct = np.array([time_to[d, o]], dtype=np.float64)
    rq = new_requests(np.array([t]), np.array([o]), np.array([d]), np.array([p]), direct, wait, total)
    if ready is not None:
        rq.ready[0] = ready
    return rq


def log_rows(f):
    n = int(f.counters[0])
    return [(int(f.log_veh[k]), int(f.log_node[k]), int(f.log_kind[k]), int(f.log_req[k]), int(f.log_pass[k]),
             float(f.log_arr[k]), float(f.log_dep[k])) for k in range(n)]


def test_new_fleet_logs_a_start_row_per_vehicle():
    f = new_fleet(np.array([4, 2, 3], np.int32), np.array([5, 0, 5], np.int32), 8, 0)
    assert f.log_veh.shape[0] >= 3 + 16
    assert int(f.counters[0]) == 3
    rows = log_rows(f)
    assert [(r[0], r[1], r[2], r[3]) for r in rows] == [(0, 5, K_START, -1), (1, 0, K_START, -1), (2, 5, K_START, -1)]
    assert all(math.isnan(r[6]) for r in rows)
    assert (f.state == FOR_HIRE).all() and (f.active == 1).all() and (f.n_stops == 0).all()
    assert list(f.last_log) == [0, 1, 2]


def test_advance_drives_serves_and_logs_a_trip(line):
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 8, 32)
    rq = one_request(time_to, 2, 4, t=0.0, ready=20.0)  # the rider is at node 2 only at t = 20
    _, i, j, t_board = best_insertion(f, 0, time_to, 0.0, 2, 4, 20.0, 100.0, 200.0, 9.0, 1, INF, 1.0, 1.0,
                                         rq.board_time, rq.direct, 1)
    assert (i, j, t_board) == (0, 0, 20.0)
    apply_insertion(f, rq, 0, i, j, 0, 0.0)
    assert rq.status[0] == ASSIGNED and f.n_stops[0] == 2
    assert list(shortest_path(next_hop, 0, 2)) == [0, 1, 2]
    assert list(shortest_path(next_hop, 2, 4)) == [2, 3, 4]

    def at(t):
        advance(f, rq, time_to, next_hop, 0, t)
        return int(f.loc[0]), float(f.t_loc[0]), int(f.state[0]), int(f.onboard[0]), int(f.n_stops[0])

    assert at(0.0) == (1, 3.0, FOR_HIRE, 0, 2)  # committed to node 1, reached at 3 s
    assert at(2.9) == (1, 3.0, FOR_HIRE, 0, 2)
    assert at(3.0) == (2, 8.0, FOR_HIRE, 0, 2)  # driving the last edge into the pickup
    assert at(8.0) == (2, 8.0, TRANSITION_HOLD, 0, 2)  # reached the pickup, holding for the rider
    assert f.arrived[0] == 1
    assert at(19.5) == (2, 8.0, TRANSITION_HOLD, 0, 2)
    assert np.isnan(rq.board_time[0]) and rq.status[0] == ASSIGNED
    assert at(20.0) == (3, 27.0, FOR_SHARE, 1, 1)  # boarded at 20, on to node 3
    assert rq.board_time[0] == 20.0 and rq.status[0] == ONBOARD
    assert at(28.0) == (4, 29.0, FOR_SHARE, 1, 1)
    assert at(29.0) == (4, 29.0, FOR_HIRE, 0, 0)  # dropped off, empty: For-hire
    assert rq.drop_time[0] == 29.0 and rq.status[0] == DELIVERED
    rows = log_rows(f)
    assert [r[:5] for r in rows] == [(0, 0, K_START, -1, 0), (0, 2, K_PICKUP, 0, 1), (0, 4, K_DROPOFF, 0, -1)]
    assert [r[5] for r in rows] == [0.0, 8.0, 29.0]
    assert rows[0][6] == 0.0 and rows[1][6] == 20.0 and math.isnan(rows[2][6])  # idle: no departure yet
    assert f.counters[1] == 0


@st.composite
def ring_graphs(draw):
    n = draw(st.integers(4, 12))
    edges = {(u, (u + 1) % n): draw(st.integers(1, 20)) for u in range(n)}
    for u, v, w in draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(1, 20)),
                                 max_size=2 * n)):
        if u != v:
            edges[(u, v)] = min(w, edges.get((u, v), w))
    s, t = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
    return n, edges, s, t, draw(st.integers(0, 40))


@given(ring_graphs())
@settings(max_examples=100, deadline=None)
def test_advance_follows_the_shortest_path_node_by_node(g):
    n, edges, s, t, t0 = g
    time_to, next_hop = compute_matrices(make_network(n, edges))
    f = new_fleet(np.array([4], np.int32), np.array([s], np.int32), 8, 32)
    rq = one_request(time_to, 0, 1)
    assign_roam(f, 0, t, float(t0))
    assert f.log_dep[0] == t0  # the start row gets its departure
    path = shortest_path(next_hop, s, t)
    seen = [(int(f.loc[0]), float(f.t_loc[0]))]
    clock = float(t0)
    while f.n_stops[0]:
        clock += 0.5
        advance(f, rq, time_to, next_hop, 0, clock)
        here = (int(f.loc[0]), float(f.t_loc[0]))
        if here != seen[-1]:
            seen.append(here)
        if f.n_stops[0]:
            assert f.t_loc[0] > clock or f.loc[0] == t  # loc is the next node, reached in the future
    assert [node for node, _ in seen] == list(path)
    assert [tl for _, tl in seen] == [t0 + float(time_to[u, s]) for u in path]  # cumulative travel times
    assert (f.loc[0], f.state[0], f.counters[1]) == (t, FOR_HIRE, 0)
    rows = log_rows(f)
    if s != t:
        assert [r[1:3] for r in rows] == [(s, K_START), (t, K_ROAM)]
        assert rows[1][5] == t0 + float(time_to[t, s])
    else:
        assert [r[1:3] for r in rows] == [(s, K_START), (s, K_ROAM)]


def test_a_group_boards_and_alights_together(line):
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([1], np.int32), 8, 32)
    rq = one_request(time_to, 1, 3, p=3)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)
    advance(f, rq, time_to, next_hop, 0, 0.0)
    assert (f.onboard[0], f.state[0], rq.board_time[0]) == (3, FOR_SHARE, 0.0)
    advance(f, rq, time_to, next_hop, 0, INF)
    assert (f.onboard[0], f.state[0], rq.drop_time[0]) == (0, FOR_HIRE, 12.0)
    assert [r[4] for r in log_rows(f)] == [0, 3, -3]


def test_deactivate_holds_until_the_end_of_the_shift_then_reactivates(line):
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 8, 32)
    rq = one_request(time_to, 0, 1)
    assign_deactivate(f, 0, 100.0, 10.0)
    assert f.active[0] == 0 and f.n_stops[0] == 1 and f.s_kind[0, 0] == K_DEACTIVATE
    advance(f, rq, time_to, next_hop, 0, 50.0)
    assert (f.active[0], f.state[0], f.arrived[0]) == (0, TRANSITION_HOLD, 1)
    rows = log_rows(f)
    assert rows[0][6] == 10.0  # left the start row when it went offline
    assert rows[1][1:3] == (0, K_DEACTIVATE) and rows[1][5] == 10.0 and math.isnan(rows[1][6])
    advance(f, rq, time_to, next_hop, 0, 99.9)
    assert f.active[0] == 0
    advance(f, rq, time_to, next_hop, 0, 100.0)
    assert (f.active[0], f.state[0], f.n_stops[0], f.arrived[0]) == (1, FOR_HIRE, 0, 0)
    assert f.t_loc[0] == 100.0
    assert f.counters[1] == 0


def test_deactivate_after_the_current_trip(line):
    """A busy vehicle finishes its stops first, then goes offline at its last stop."""
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 8, 32)
    rq = one_request(time_to, 1, 3)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)
    assign_deactivate(f, 0, 40.0, 0.0)
    assert [int(k) for k in f.s_kind[0, :3]] == [K_PICKUP, K_DROPOFF, K_DEACTIVATE]
    assert f.s_node[0, 2] == 3
    advance(f, rq, time_to, next_hop, 0, 30.0)
    rows = log_rows(f)
    assert [r[1:3] for r in rows] == [(0, K_START), (1, K_PICKUP), (3, K_DROPOFF), (3, K_DEACTIVATE)]
    assert [r[5] for r in rows] == [0.0, 3.0, 15.0, 15.0]
    assert rows[2][6] == 15.0  # the dropoff's departure is set: the vehicle moves on to its next stop
    assert (f.active[0], f.state[0]) == (0, TRANSITION_HOLD)
    advance(f, rq, time_to, next_hop, 0, 40.0)
    assert (f.active[0], f.state[0], f.n_stops[0]) == (1, FOR_HIRE, 0)
    assert rq.status[0] == DELIVERED and f.counters[1] == 0


def test_a_late_vehicle_does_not_hold(line):
    """Departure is max(arrival, ready): a rider who waits boards at once."""
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 8, 32)
    rq = one_request(time_to, 2, 3, ready=1.0)
    apply_insertion(f, rq, 0, 0, 0, 0, 0.0)
    advance(f, rq, time_to, next_hop, 0, INF)
    assert rq.board_time[0] == 8.0 and rq.drop_time[0] == 15.0
    rows = log_rows(f)
    assert rows[1][5] == rows[1][6] == 8.0


# ----------------------------------------------------------------------------------------------
# ensure_log_space


def test_ensure_log_space_grows_and_keeps_rows():
    f = new_fleet(np.array([4, 4], np.int32), np.array([0, 1], np.int32), 8, 0)
    size = f.log_veh.shape[0]
    assert ensure_log_space(f, size - 2) is f  # fits: unchanged
    k = size - 1
    f.counters[0] = k
    f.log_veh[:k] = np.arange(k) % 2
    f.log_node[:k] = np.arange(k)
    f.log_arr[:k] = np.arange(k) * 1.5
    f.log_dep[:k] = np.arange(k) * 2.5
    f.log_kind[:k] = K_DROPOFF
    f.log_req[:k] = np.arange(k) + 100
    f.log_pass[:k] = -1
    before = {name: getattr(f, name)[:k].copy() for name in
              ("log_veh", "log_node", "log_arr", "log_dep", "log_kind", "log_req", "log_pass")}
    g = ensure_log_space(f, 10)
    assert g.log_veh.shape[0] >= k + 10
    for name, arr in before.items():
        grown = getattr(g, name)
        assert grown.shape[0] == g.log_veh.shape[0] and grown.dtype == arr.dtype
        assert np.array_equal(grown[:k], arr)
    assert np.isnan(g.log_dep[k:]).all() and (g.log_req[k:] == -1).all()
    # the rest of the fleet is shared, not copied
    assert g.s_node is f.s_node and g.counters is f.counters
    # a grown log keeps working with the kernels
    time_to, next_hop = compute_matrices(make_network(2, {(0, 1): 4, (1, 0): 4}))
    rq = one_request(time_to, 0, 1)
    assign_roam(g, 0, 1, 0.0)
    advance(g, rq, time_to, next_hop, 0, INF)
    assert int(g.counters[0]) == k + 1 and g.log_node[k] == 1 and g.log_kind[k] == K_ROAM


def test_deactivate_row_departure_is_the_end_of_the_offline_window(line):
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 8, 32)
    rq = one_request(time_to, 0, 1)
    assign_deactivate(f, 0, 100.0, 10.0)
    advance(f, rq, time_to, next_hop, 0, 150.0)
    assert f.active[0] == 1
    assert f.log_kind[1] == K_DEACTIVATE and f.log_dep[1] == 100.0  # actual: NaN


def test_a_second_deactivate_stop_keeps_the_vehicle_offline(line):
    time_to, next_hop = line
    f = new_fleet(np.array([4], np.int32), np.array([0], np.int32), 8, 32)
    rq = one_request(time_to, 0, 1)
    assign_deactivate(f, 0, 100.0, 0.0)
    assign_deactivate(f, 0, 200.0, 50.0)  # a second, overlapping shift picks the same vehicle
    advance(f, rq, time_to, next_hop, 0, 150.0)
    assert f.n_stops[0] == 1 and f.s_kind[0, 0] == K_DEACTIVATE and f.arrived[0] == 1  # holding until 200
    assert f.active[0] == 0  # actual: 1
