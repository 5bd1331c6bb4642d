"""Integration tests on the real data: the Manhattan network with real taxi trips of 2013-09-01.

Skipped, with the reason, when ../shared/data (or $STARSPLUS_DATA) is absent.
"""

from __future__ import annotations

import json

import pandas as pd
import pytest
from conftest import require

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.run.scenario import run_scenario

EXAMPLE = "manhattan_sunday"  # a built-in scenario (src/starsplus/scenarios/)

pytestmark = [pytest.mark.realdata, pytest.mark.slow]  # whole runs on the real day


@pytest.fixture(scope="module")
def evening_run(shared_data, tmp_path_factory):
    require(shared_data, "network/manhattan_wallar/points.csv.gz")
    require(shared_data, "trips/engri_2013-09-01_manhattan/2013-09-01_trip_data_manhattan.csv.gz")
    cfg, base = load_config(EXAMPLE, ["demand.start=17:00", "demand.end=19:00", f"data_dir={json.dumps(str(shared_data))}"])
    out = tmp_path_factory.mktemp("manhattan") / "run"
    metrics, out = run_scenario(cfg, base, out)
    return cfg, metrics, out


def test_real_manhattan_evening_passes_the_audit(evening_run):
    cfg, metrics, out = evening_run
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    req = pd.read_parquet(out / "requests.parquet")
    run = json.loads((out / "run.json").read_text())
    # 17:00-19:00 holds 6,289 + 6,135 pickups (SOURCES.md), every one accounted for
    assert 12_000 < len(req) <= 12_424
    assert run["demand"]["cleaning"]["kept"] == len(req)
    assert set(req["status"]) <= {"served", "rejected"}
    assert 50 < metrics["service_rate_pct"] <= 100
    assert metrics["t_wait_s"] <= cfg.constraints.max_wait_s
    assert run["network"]["nodes"] == 4091 and run["input_files"]


def test_real_manhattan_is_deterministic(shared_data, evening_run, tmp_path):
    _, _, first = evening_run
    again, base = load_config(EXAMPLE, ["demand.start=17:00", "demand.end=19:00",
                                        f"data_dir={json.dumps(str(shared_data))}"])
    _, second = run_scenario(again, base, tmp_path / "again")
    for name in ("requests.parquet", "stops.parquet", "vehicles.parquet", "metrics.json"):
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


def test_real_manhattan_rebalancers_differ(shared_data, tmp_path):
    m, rebalance_stops = {}, {}
    for strategy in ("none", "stars+"):
        cfg, base = load_config(EXAMPLE, ["demand.start=08:00", "demand.end=09:00", "fleet.size=150",
                                          f"rebalance.strategy={json.dumps(strategy)}",
                                          f"data_dir={json.dumps(str(shared_data))}"])
        m[strategy], out = run_scenario(cfg, base, tmp_path / strategy)
        assert audit_run(out).ok
        rebalance_stops[strategy] = int((pd.read_parquet(out / "stops.parquet")["kind"] == "rebalance").sum())
    none, stars = m["none"], m["stars+"]
    assert rebalance_stops["none"] == 0 and none["vmt_rebalance_mi"] == 0
    assert rebalance_stops["stars+"] > 0 and stars["vmt_rebalance_mi"] > 0
    # the morning peak with a small fleet: moving idle vehicles towards demand serves more riders at
    # the price of more miles. The bound is the paper's Table 'rebalancing' (docs/benchmarks.md):
    # STaRS+'s rebalancer serves more than none, in RP (65.91 % against 37.00 %) and RPMP (81.79 %
    # against 57.05 %), at more VMT (RP: 260.04 against 156.31 mi). The size of the gain is not a
    # bound here: the paper's is of a whole scaled day, this is one hour (80.96 % against 85.54 %
    # when written), so no margin tuned to today's figures
    assert stars["n_served"] > none["n_served"] and stars["service_rate_pct"] > none["service_rate_pct"]
    assert stars["vmt_mi"] > none["vmt_mi"]


def test_bph_and_occ_divide_by_the_demands_period_not_by_its_jittered_span(shared_data, evening_run):
    """The Sunday's file runs to minute 1440; its 60 s jitter and the 3.5x copies spill past 24:00,
    but the day is 24 h (the paper's BPH divides by it); a window is its own length."""
    from starsplus.sim.pipeline import load_inputs

    for extra, period in (([], 24 * 3600.0), (["demand.scale=3.5"], 24 * 3600.0),
                          (["demand.start=17:00", "demand.end=19:00"], 2 * 3600.0),
                          (["demand.start=06:00"], 18 * 3600.0)):
        cfg, base = load_config(EXAMPLE, [*extra, f"data_dir={json.dumps(str(shared_data))}"])
        _, req, _ = load_inputs(cfg, base)
        assert req.period_s == period, extra
        if not extra:
            assert req.request_time_s.max() > 24 * 3600.0  # the jitter does spill over
        if "demand.scale=3.5" in extra:
            assert req.request_time_s[req.request_id % 16 > 0].max() < 24 * 3600.0  # copies wrap into the day
    cfg, metrics, out = evening_run  # 17:00-19:00
    run = json.loads((out / "run.json").read_text())
    req = pd.read_parquet(out / "requests.parquet")
    served = req[req["status"] == "served"]
    assert run["demand"]["period_s"] == 7200.0 and metrics["day_h"] == 2.0
    assert metrics["bph"] == pytest.approx(len(served) / cfg.fleet.size / 2.0)
    ride_s = (served["dropoff_time"] - served["pickup_time"]) * served["passengers"]
    assert metrics["occ"] == pytest.approx(ride_s.sum() / (cfg.fleet.size * 7200.0))
