"""The paper's vehicle-triggered rebalancers (STaRS, STaRS+) on hand-made situations.

A line of five nodes, 60 s apart; the interval ending at t = 60 s is (30, 60]. A vehicle that
dropped off its last rider in that interval got idle; one idle since the start, or for an hour, did not.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus._sort import lex_order
from starsplus.config import load_config
from starsplus.model.fleet import K_DROPOFF, K_ROAM, log_row, new_fleet
from starsplus.model.layouts import RequestStatus
from starsplus.dispatch.rebalance import got_idle, make_rebalancer

N = 5
TIME_TO = (60.0 * np.abs(np.arange(N)[:, None] - np.arange(N)[None, :])).astype(np.float32)


def situation(nodes, dropped_at, unserved_origins, strategy="stars+", extra=()):
    """Vehicles at ``nodes``; vehicle k dropped off a rider at ``dropped_at[k]`` s (None: never moved);
    the interval's requests are rejected ones at ``unserved_origins``."""
    cfg, _ = load_config(None, [f'rebalance.strategy="{strategy}"', "rebalance.interval_s=30", *extra])
    f = new_fleet(np.full(len(nodes), 4, np.int32), np.asarray(nodes, np.int32), 8, 64)
    for v, t in enumerate(dropped_at):
        if t is not None:
            log_row(f, v, nodes[v], K_DROPOFF, 0, -1, float(t), np.nan)
            f.t_loc[v] = t
    n = len(unserved_origins)
    rq = SimpleNamespace(status=np.full(n, RequestStatus.REJECTED, np.int8),
                         origin=np.asarray(unserved_origins, np.int32))
    sim = SimpleNamespace(fleet=f, rq=rq, time_to=TIME_TO)
    return make_rebalancer(cfg, N, 0), sim, n


def destinations(f):
    """Each vehicle's rebalancing destination, -1 if it was not sent."""
    return [int(f.s_node[v, 0]) if f.n_stops[v] and f.s_kind[v, 0] == K_ROAM else -1 for v in range(f.cap.size)]


def test_got_idle_only_in_the_interval_after_a_dropoff():
    _, sim, _ = situation([0, 1, 2, 3], [None, 40.0, 30.0, 60.0], [])
    assert got_idle(sim.fleet, 30.0, 60.0, True).tolist() == [1, 3]


@pytest.mark.parametrize("trigger", ["any-stop", "dropoff"])
def test_the_end_of_a_rebalancing_trip_triggers_only_with_any_stop(trigger):
    reb, sim, n = situation([0, 4], [None, None], [1], extra=[f'rebalance.trigger="{trigger}"'])
    log_row(sim.fleet, 1, 4, K_ROAM, -1, 0, 50.0, np.nan)  # vehicle 1 ended a rebalancing trip at 50 s
    sim.fleet.t_loc[1] = 50.0
    reb.rebalance(sim, 60.0, 0, n)
    assert destinations(sim.fleet) == [-1, 1 if trigger == "any-stop" else -1]


def test_a_vehicle_that_just_got_idle_goes_to_the_closest_point():
    reb, sim, n = situation([0, 4], [None, 45.0], [1, 3])
    reb.rebalance(sim, 60.0, 0, n)
    assert destinations(sim.fleet) == [-1, 3]  # node 3 is 60 s from vehicle 1, node 1 180 s
    assert reb.moved == 1


def test_a_vehicle_idle_for_an_hour_is_not_sent():
    # vehicle 0 dropped its last rider an hour ago, right next to the unserved origin
    reb, sim, n = situation([2, 4], [60.0 - 3600.0, None], [2, 1])
    reb.rebalance(sim, 60.0, 0, n)
    assert destinations(sim.fleet) == [-1, -1]
    assert reb.moved == 0


def test_with_an_empty_set_the_vehicle_stays():
    reb, sim, n = situation([0, 4], [50.0, 45.0], [])
    reb.rebalance(sim, 60.0, 0, n)
    assert destinations(sim.fleet) == [-1, -1]


@pytest.mark.parametrize("consume", [True, False])
def test_points_used_up_or_shared(consume):
    # vehicle 1 got idle first (35 s), then 0 (50 s); vehicle 2 (at node 1, 55 s) is taken last
    reb, sim, n = situation([3, 4, 1], [50.0, 35.0, 55.0], [2],
                            extra=[f"rebalance.consume_points={str(consume).lower()}"])
    reb.rebalance(sim, 60.0, 0, n)
    # one point: used up, only the first vehicle to get idle goes; shared, every one that got idle goes
    got = destinations(sim.fleet)
    if consume:
        assert got == [-1, 2, -1]
    else:
        assert got == [2, 2, 2]


def test_stars_sends_only_the_vehicles_that_got_idle():
    reb, sim, n = situation([0, 4, 2], [None, 45.0, 60.0 - 3600.0], [], strategy="stars")
    reb.rebalance(sim, 60.0, 0, n)
    got = destinations(sim.fleet)
    assert got[0] == -1 and got[2] == -1
    assert reb.moved == int(got[1] != -1)


def test_all_idle_variants_send_every_idle_vehicle():
    reb, sim, n = situation([0, 4], [None, 60.0 - 3600.0], [1, 3], strategy="stars+-all-idle")
    reb.rebalance(sim, 60.0, 0, n)
    assert destinations(sim.fleet) == [1, 3]


KEYS = st.sampled_from([0.0, 1.5, 2.0, 30.0, -np.inf, np.inf]) | st.floats(-1e6, 1e6)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(KEYS, st.integers(-3, 3)), max_size=70))
def test_lex_order_sorts_by_both_keys_and_is_stable(rows):
    """got_idle's order (times, then ids) and the meeting-point rows' (distance, then node id)."""
    primary = np.array([r[0] for r in rows], dtype=np.float64)
    secondary = np.array([r[1] for r in rows], dtype=np.int32)
    assert lex_order(primary, secondary).tolist() == np.lexsort((secondary, primary)).tolist()
    ids = np.arange(len(rows), dtype=np.int32)  # ascending: the stable sort by the first key alone
    assert lex_order(primary, ids).tolist() == np.argsort(primary, kind="mergesort").tolist()
