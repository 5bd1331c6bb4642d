"""Objects in, objects out (issue 31): dispatchers and rebalancers by registry, plug-ins by entry
point, parts built once and passed to ``simulate``."""

from __future__ import annotations

from importlib import metadata

import pytest

from starsplus import api
from starsplus.analysis.grid import builtin_grids, load_grid
from starsplus.config import builtin_scenarios, load_config
from starsplus.dispatch.greedy import GreedyDispatcher
from starsplus.dispatch.registry import DISPATCHERS, Registry, register_dispatcher
from starsplus.errors import StarsError
from starsplus.dispatch.rebalance import REBALANCERS, NoRebalancer

SMALL = {"fleet.size": 12, "demand.n_requests": 150, "demand.duration_s": 900}


def _named(grid: dict, key: str) -> set[str]:
    """Every value a grid gives ``key``: an axis's values (plain or ``{value = ...}``) and any ``set``."""
    out: set[str] = set()

    def walk(node) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k == key and isinstance(v, str):
                    out.add(v)
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    for k, values in grid.get("axes", {}).items():
        if k == key:
            out |= {v.get("value") if isinstance(v, dict) else v for v in values} - {None}
    walk(grid)
    return out


def test_config_and_registry_agree():
    """Every strategy a built-in scenario or grid names resolves through the registries."""
    for path in builtin_scenarios().values():
        cfg, _ = load_config(path)
        assert cfg.dispatch.strategy in DISPATCHERS and cfg.rebalance.strategy in REBALANCERS, path
    for name in builtin_grids():
        grid, _ = load_grid(name)
        for key, registry in (("dispatch.strategy", DISPATCHERS), ("rebalance.strategy", REBALANCERS)):
            assert _named(grid, key) <= set(registry), (name, _named(grid, key) - set(registry))
    assert {"stars+", "ustars+", "wstars+", "ilp"} <= set(DISPATCHERS)
    assert load_config(None)[0].dispatch.strategy == "stars+" == load_config(None)[0].rebalance.strategy


def test_a_misspelt_name_is_refused_before_anything_loads():
    with pytest.raises(StarsError, match=r"dispatch\.strategy: unknown name 'star\+'.*did you mean 'stars\+'"):
        api.simulate(api.Scenario.default(overrides={**SMALL, "dispatch.strategy": "star+"}), progress=False)
    with pytest.raises(StarsError, match=r"rebalance\.strategy: unknown name 'lpp'.*did you mean 'lp'"):
        api.simulate(api.Scenario.default(overrides={**SMALL, "rebalance.strategy": "lpp"}), progress=False)


class _Mine(GreedyDispatcher):
    """STaRS+ under another name: a registered plug-in."""


def test_registered_and_entry_point_dispatchers(monkeypatch):
    register_dispatcher("mine", _Mine)
    try:
        cfg = load_config(None, ["dispatch.strategy=mine"])[0]
        assert isinstance(DISPATCHERS[cfg.dispatch.strategy](cfg), _Mine)
    finally:
        del DISPATCHERS["mine"]

    class _EP:
        name, value = "plugged", "tests.test_registry:NoRebalancer"

        def load(self):
            return NoRebalancer

    def fake(group=None):
        return [_EP()] if group == "starsplus.rebalancers" else []

    monkeypatch.setattr(metadata, "entry_points", fake)
    fresh = Registry("starsplus.rebalancers", "rebalance.strategy", {"none": NoRebalancer})
    assert list(fresh) == ["none", "plugged"] and fresh["plugged"] is NoRebalancer
    shadow = Registry("starsplus.rebalancers", "rebalance.strategy", {"plugged": int})
    assert shadow["plugged"] is int  # a built-in name is never replaced from outside


def test_parts_built_once_give_the_same_run():
    """Network, requests and oracle built once and passed in: the same result as building them."""
    scenario = api.Scenario.default(overrides=SMALL)
    network, requests = api.load_demand(scenario)
    oracle = api.build_oracle(scenario, network, progress=False)
    alone = api.simulate(scenario, progress=False)
    for size in (12, 20):
        shared = api.simulate(scenario.with_overrides({"fleet.size": size}), network=network, requests=requests,
                              oracle=oracle, progress=False)
        if size == 12:
            assert shared == alone
        assert shared.metrics["n_requests"] == len(requests)
    # a dispatcher and a rebalancer passed as objects, named in run.json
    mine = api.simulate(scenario, dispatcher=_Mine(scenario.config), rebalancer=NoRebalancer(scenario.config, 1, 0),
                        progress=False)
    assert mine.run_info["dispatcher"].endswith("._Mine") and mine.run_info["rebalancer"].endswith(".NoRebalancer")
    other = api.Scenario.default(overrides={**SMALL, "network.n_streets": 12})
    with pytest.raises(StarsError, match="the oracle given is for a network of"):
        api.simulate(other, oracle=oracle, progress=False)
