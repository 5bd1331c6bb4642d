"""Limits said before they bite: a run too big for the memory budget is refused before allocating."""

from __future__ import annotations

import pytest

from starsplus.config import load_config
from starsplus.errors import StarsError
from starsplus.sim.limits import check_run_fits, run_bytes
from starsplus.sim.pipeline import simulate_scenario

pytestmark = pytest.mark.usefixtures("module_cache")


def test_a_big_day_is_estimated_in_the_hundreds_of_megabytes():
    cfg, _ = load_config(None, ["fleet.size=10000", "network.oracle=cache"])
    parts = run_bytes(cfg, 264_346, 400_000)  # the five boroughs, a busy day
    assert "oracle matrix" not in parts  # the cover cache checks its own size
    assert 50e6 < sum(parts.values()) < 1e9, parts


def test_a_run_over_the_budget_is_refused_before_the_oracle_is_built():
    cfg, base = load_config(None, ["fleet.size=5000", "network.max_memory_gb=0.003"])
    said: list[str] = []
    with pytest.raises(StarsError) as err:
        simulate_scenario(cfg, base, log=said.append)
    msg = str(err.value)
    assert msg.startswith("memory: the run needs about ") and "network.max_memory_gb" in msg
    assert "fleet stop lists" in msg and "lower fleet.size" in msg
    assert not any(line.startswith("oracle:") for line in said)  # nothing large was allocated


def test_the_matrix_alone_keeps_its_own_message():
    cfg, _ = load_config(None, ["network.oracle=matrix", "network.max_memory_gb=0.0001"])
    with pytest.raises(StarsError, match="the full distance matrix for 480 nodes"):
        check_run_fits(cfg, 480, 100)


def test_the_meeting_point_sets_are_counted_and_their_estimate_is_close():
    from starsplus.oracle.walking import estimate_entries, meeting_points
    from starsplus.sim.pipeline import load_inputs

    cfg, base = load_config(None, ["constraints.max_walk_m=300"])
    net, _, _ = load_inputs(cfg, base)
    est = estimate_entries(net, 300.0)
    exact = meeting_points(net, 300.0, use_cache=False).nodes.size
    assert 0.5 * exact < est < 2 * exact, (est, exact)
    assert estimate_entries(net, 0.0) == net.n_nodes
    parts = run_bytes(cfg, net.n_nodes, 100, est)
    assert parts["meeting-point sets"] == est * 24


def test_a_walk_too_long_for_the_budget_is_refused_naming_max_walk_m():
    cfg, base = load_config(None, ["constraints.max_walk_m=100000", "network.max_memory_gb=0.004"])
    with pytest.raises(StarsError) as err:
        simulate_scenario(cfg, base)
    assert "meeting-point sets" in str(err.value) and "constraints.max_walk_m" in str(err.value)
