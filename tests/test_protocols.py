"""The three plug-in interfaces: every oracle, dispatcher and rebalancer satisfies its Protocol.

mypy checks the signatures statically (``make test`` runs it on ``src/``); these tests check at run
time that what the factories return has every member the simulation loop calls, with the defaults
of :class:`~starsplus.dispatch.protocol.DispatcherBase` where a dispatcher keeps no records.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from starsplus.config import load_config
from starsplus.dispatch.batch import BatchDispatcher
from starsplus.dispatch.protocol import Dispatcher
from starsplus.dispatch.registry import DISPATCHERS, make_dispatcher
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.model.layouts import RequestStatus
from starsplus.oracle.cover.store import CoverOracle
from starsplus.oracle.protocol import Oracle
from starsplus.oracle.select import make_oracle
from starsplus.sim.pipeline import simulate_scenario
from starsplus.dispatch.rebalance import REBALANCERS, Rebalancer, make_rebalancer


@pytest.mark.parametrize("kind, direction", [("matrix", "destination"), ("cache", "destination"),
                                             ("cache", "source")])
def test_every_oracle_is_an_oracle(tmp_path, kind, direction):
    net = manhattan_grid(4, 6)
    oracle = make_oracle(net, kind, cache=tmp_path, partition_size=8, jobs=1, direction=direction)
    assert isinstance(oracle, Oracle)
    assert oracle.n_nodes == net.n_nodes and oracle.nbytes > 0 and oracle.key
    n = net.n_nodes
    assert oracle.travel_time(0, n - 1) > 0 and oracle.travel_time(3, 3) == 0
    path = oracle.path(0, n - 1)
    assert path[0] == 0 and path[-1] == n - 1
    if isinstance(oracle, CoverOracle):  # the kernels' layout alone reports its own size too
        assert CoverOracle(oracle.time_to, oracle.next_hop_to).nbytes > 0


@pytest.mark.parametrize("strategy", sorted(DISPATCHERS))
def test_every_dispatcher_is_a_dispatcher(strategy):
    cfg, _ = load_config(None, [f"dispatch.strategy={strategy}"])
    d = make_dispatcher(cfg)
    assert isinstance(d, Dispatcher)
    assert list(d.batches) == [] and list(d.iterations) == []  # nothing recorded before the first batch
    # nothing is held back before the first batch: close settles nothing (the pending stay pending)
    status = np.array([RequestStatus.PENDING, RequestStatus.ASSIGNED, RequestStatus.PENDING, RequestStatus.REJECTED],
                      dtype=np.int8)
    sim = SimpleNamespace(rq=SimpleNamespace(status=status.copy()))
    d.close(sim)  # type: ignore[arg-type]
    assert sim.rq.status.tolist() == status.tolist()


class _Watched(BatchDispatcher):
    """WSTaRS+, with the requests' statuses recorded just before and after ``close``."""

    def close(self, sim):
        self.before = sim.rq.status.copy()
        super().close(sim)
        self.after = sim.rq.status.copy()


@pytest.mark.parametrize("late", [False, True])
def test_close_settles_what_a_batch_dispatcher_held_back(tmp_path, late):
    """At the end of the day a batch dispatcher has requests in hand: carried over to a next batch
    (``batch_carry_over``), or the last interval's, decided one interval late (``next-interval``).
    ``close`` decides every one of them and rejects no other."""
    # carry-over: a fleet too small for the demand, so the last batches leave requests to carry
    how = ['dispatch.batch_decision="next-interval"', "dispatch.batch_carry_over=false", "fleet.size=40"] if late \
        else ["dispatch.batch_carry_over=true", "fleet.size=8"]
    cfg, base = load_config(None, ["demand.n_requests=300", "demand.duration_s=1800",
                                   'dispatch.strategy="wstars+"', *how,
                                   f"network.cache_dir={json.dumps(str(tmp_path))}"])
    d = _Watched(cfg, weighted=True)
    simulate_scenario(cfg, base, dispatcher=d)
    held_back = d.before == RequestStatus.PENDING
    assert held_back.any(), "nothing was held back at the end of the day: nothing to test"
    assert not (d.after == RequestStatus.PENDING).any()  # every one decided
    before, after = d.before[~held_back], d.after[~held_back]
    if late:
        # the late batch is matched like any other (some of it served) on the vehicles brought up
        # to its decision time, so the others' riders may be picked up or dropped off meanwhile
        assert (d.after[held_back] == RequestStatus.ASSIGNED).any()
        assert ((after == before) | ((before >= RequestStatus.ASSIGNED) & (after > before)
                                     & (after <= RequestStatus.DELIVERED))).all()
    else:  # a carried request had no batch left to try: rejected (with the reason of its last try)
        assert (d.after[held_back] == RequestStatus.REJECTED).all()
        assert (after == before).all()  # nothing else is touched


def test_records_are_not_shared_between_dispatchers():
    """The defaults are empty tuples; dispatchers that record keep lists of their own."""
    cfg, _ = load_config(None, ["dispatch.strategy=wstars+"])
    a, b = make_dispatcher(cfg), make_dispatcher(cfg)
    assert isinstance(a.iterations, list) and a.iterations is not b.iterations
    greedy = make_dispatcher(load_config(None, ["dispatch.strategy=stars+"])[0])
    assert greedy.batches == () and greedy.iterations == ()


@pytest.mark.parametrize("strategy", sorted(REBALANCERS))
def test_every_rebalancer_is_a_rebalancer(strategy):
    cfg, _ = load_config(None, [f"rebalance.strategy={strategy}"])
    r = make_rebalancer(cfg, 10, 0)
    assert isinstance(r, Rebalancer) and r.moved == 0
