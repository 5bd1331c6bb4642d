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
