"""The three plug-in interfaces: every oracle, dispatcher and rebalancer satisfies its Protocol.

mypy checks the signatures statically (``make test`` runs it on ``src/``); these tests check at run
time that what the factories return has every member the simulation loop calls, with the defaults
of :class:`~starsplus.dispatch.protocol.DispatcherBase` where a dispatcher keeps no records.
"""

from __future__ import annotations

import pytest

from starsplus.config import load_config
from starsplus.dispatch.protocol import Dispatcher
from starsplus.dispatch.registry import DISPATCHERS, make_dispatcher
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.cover.store import CoverOracle
from starsplus.oracle.protocol import Oracle
from starsplus.oracle.select import make_oracle
from starsplus.sim.rebalance import REBALANCERS, Rebalancer, make_rebalancer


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
    assert callable(d.close)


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
