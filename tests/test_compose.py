"""The composite day (``demand.format = "composite"``, :mod:`starsplus.inputs.compose`).

Unit tests on a small grid with made-up zones: counts by region of origin, drawn ends inside
the drawn record's zones and never both the record's own, the outbound share, what cannot be
composed, determinism by seed. Then the built-in ``nyc_day`` on the real pieces (skipped without
../shared/data): its size and borough shares, its label and provenance.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from starsplus.config import load_config
from starsplus.errors import StarsError
from starsplus.inputs.compose import DRAWN_ID_OFFSET, LABEL, NodeZones, compose_day
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.types import Requests


def _setup(seed: int = 0):
    net = manhattan_grid(n_avenues=8, n_streets=20)
    n = net.n_nodes
    # four zones: 0, 1 in region "A" (the base region), 2 in "B", 3 in "C"; the last nodes in none
    zone = np.repeat(np.arange(4), n // 4 + 1)[:n].astype(np.int64)
    zone[-5:] = -1
    zones = NodeZones(zone=zone, zone_region=("A", "A", "B", "C"))
    rng = np.random.default_rng(seed)
    a_nodes, b_nodes, c_nodes = (np.flatnonzero(np.isin(zone, z)) for z in ([0, 1], [2], [3]))
    k = 400
    t = np.sort(rng.uniform(0, 86_400, k))
    base = Requests(request_id=np.arange(k), request_time_s=t, origin=rng.choice(a_nodes, k).astype(np.int32),
                    destination=rng.choice(a_nodes, k).astype(np.int32), passengers=np.ones(k, np.int32),
                    period_s=86_400.0)
    # records: 30 A -> A, 10 A -> B, 20 B -> C, 5 C -> A
    o = np.r_[rng.choice(a_nodes, 40), rng.choice(b_nodes, 20), rng.choice(c_nodes, 5)]
    d = np.r_[rng.choice(a_nodes, 30), rng.choice(b_nodes, 10), rng.choice(c_nodes, 20), rng.choice(a_nodes, 5)]
    records = Requests(request_id=np.arange(65), request_time_s=np.zeros(65), origin=o.astype(np.int32),
                       destination=d.astype(np.int32), passengers=np.r_[np.ones(60), np.full(5, 2)].astype(np.int32))
    return net, base, records, zones


def test_counts_by_region_of_origin_and_the_outbound_share():
    net, base, records, zones = _setup()
    req = compose_day(net, base, records, zones, counts={"A": 800, "B": 150, "C": 60}, base_region="A", seed=1)
    c = req.cleaning["composite"]
    assert c["label"] == LABEL
    assert c["outbound_share"] == pytest.approx(10 / 40)
    parts = c["parts"]
    assert parts["A outbound (drawn)"] == 200 and parts["B (drawn)"] == 150 and parts["C (drawn)"] == 60
    # the base day resampled to the rest of A's count (a binomial draw around it)
    assert abs(parts[next(k for k in parts if k.startswith("A base day"))] - 600) < 60
    # by the origin's own zone: a few of the base day's displaced copies land across its border
    assert sum(c["composed_by_origin"].values()) == len(req) and c["composed_by_origin"]["C"] >= 60
    assert c["target_by_origin"] == {"A": 800, "B": 150, "C": 60}
    assert req.cleaning["kept"] == req.cleaning["input_rows"] == len(req)
    assert len(np.unique(req.request_id)) == len(req)
    assert np.all(np.diff(req.request_time_s) >= 0)
    assert req.request_time_s.min() >= 0 and req.request_time_s.max() < 86_400 and req.period_s == 86_400


def test_drawn_ends_are_in_the_record_zones_and_groups_come_from_the_records():
    net, base, records, zones = _setup()
    req = compose_day(net, base, records, zones, counts={"A": 400, "B": 300, "C": 300}, base_region="A", seed=2)
    drawn = req.request_id >= DRAWN_ID_OFFSET
    zo, zd = zones.zone[req.origin[drawn]], zones.zone[req.destination[drawn]]
    assert np.all(zo >= 0) and np.all(zd >= 0)  # never a node outside every zone
    pairs = set(zip(zones.zone[records.origin].tolist(), zones.zone[records.destination].tolist()))
    assert set(zip(zo.tolist(), zd.tolist())) <= pairs
    # C's records are the groups of two: C's drawn requests carry them
    from_c = drawn & (zones.zone[req.origin] == 3)
    assert from_c.sum() == 300 and np.all(req.passengers[from_c] == 2)
    # new places, not copies of a record: few drawn requests repeat a record's two ends
    rec_pairs = set(zip(records.origin.tolist(), records.destination.tolist()))
    same = sum((o, d) in rec_pairs for o, d in zip(req.origin[drawn].tolist(), req.destination[drawn].tolist()))
    assert same < 0.05 * drawn.sum()


def test_deterministic_by_seed():
    net, base, records, zones = _setup()
    a, b, c = (compose_day(net, base, records, zones, counts={"A": 500, "B": 100}, base_region="A", seed=s)
               for s in (7, 7, 8))
    for f in ("request_id", "request_time_s", "origin", "destination", "passengers"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.request_time_s, c.request_time_s)


def test_a_region_without_records_is_said_and_bad_counts_are_errors():
    net, base, records, zones = _setup()
    req = compose_day(net, base, records, zones, counts={"A": 400, "D": 9}, base_region="A", outbound=False)
    assert req.cleaning["composite"]["not_composed"] == {"D (drawn)": "9 requests: no record starts there"}
    assert not np.any(req.request_id >= DRAWN_ID_OFFSET)
    with pytest.raises(StarsError, match="base region"):
        compose_day(net, base, records, zones, counts={"B": 10}, base_region="A")
    with pytest.raises(StarsError, match="factor of 0"):
        compose_day(net, base, records, zones, counts={"A": 0, "B": 5}, base_region="A", outbound=False)
    with pytest.raises(StarsError, match=">= 0"):
        compose_day(net, base, records, zones, counts={"A": 10, "B": -1}, base_region="A")


def test_a_window_of_the_composed_day_accounts_for_the_rest():
    from starsplus.inputs.compose import window

    net, base, records, zones = _setup()
    req = compose_day(net, base, records, zones, counts={"A": 500, "B": 100}, base_region="A", seed=4)
    part = window(req, "08:00", 10 * 3600.0)
    inside = (req.request_time_s >= 8 * 3600) & (req.request_time_s < 10 * 3600)
    assert len(part) == inside.sum() and part.period_s == 7200.0
    assert part.cleaning["outside_time_window"] == len(req) - len(part)
    assert part.cleaning["input_rows"] == len(req) and part.cleaning["composite"] == req.cleaning["composite"]
    np.testing.assert_allclose(np.sort(part.request_time_s), np.sort(req.request_time_s[inside]) - 8 * 3600)
    assert window(req, None, None) is req


def test_config_needs_the_compose_table_and_no_scale(tmp_path):
    def cfg(demand: str) -> None:
        p = tmp_path / "s.toml"
        p.write_text(f'[network]\nformat = "synthetic"\n[demand]\npath = "x.csv"\n{demand}\n')
        load_config(str(p))

    with pytest.raises(StarsError, match="needs a \\[demand.compose\\] table"):
        cfg('format = "composite"\nnodes = "n.csv"')
    with pytest.raises(StarsError, match="leave demand.scale unset"):
        cfg('format = "composite"\nnodes = "n.csv"\nscale = 2\n[demand.compose]\nrecords = "r.csv"')
    with pytest.raises(StarsError, match="only to demand.format = 'composite'"):
        cfg('format = "tlc"\n[demand.compose]\nrecords = "r.csv"')


@pytest.mark.slow
@pytest.mark.realdata
def test_nyc_day_is_a_composite_day_of_the_paper_size_and_shares(shared_data):
    from starsplus.sim.pipeline import input_files, load_inputs

    require(shared_data, "network/dimacs_ny/USA-road-d.NY.gr.gz")
    cfg, _ = load_config("nyc_day", [f"data_dir={json.dumps(str(shared_data))}"])
    assert cfg.demand.format == "composite" and cfg.network.oracle == "cache"
    assert {"demand.compose.records", "demand.compose.zones", "demand.nodes"} <= set(input_files(cfg, Path(".")))
    _net, req, files = load_inputs(cfg, Path("."))
    c = req.cleaning["composite"]
    assert c["label"].startswith("composite day")
    assert len(req) >= 250_000
    outside = 1 - c["composed_by_origin"]["Manhattan"] / len(req)
    assert 0.12 <= outside <= 0.25
    # the paper's borough table (2015-09-07): the drawn boroughs to the request
    for borough in ("Queens", "Brooklyn"):
        assert c["composed_by_origin"][borough] == cfg.demand.compose.counts[borough]
    assert abs(c["composed_by_origin"]["Manhattan"] - 246_029) < 0.01 * 246_029
    assert "Staten Island (drawn)" in c["not_composed"]  # the hour has no Staten Island pickup
    assert set(c["sources"]) == {"base day", "base day nodes", "records", "zones"}
    assert all(len(s["sha256"]) == 64 for s in c["sources"].values())
    assert len(files) == len(set(files)) == 6  # network, clip, base day, its nodes, records, zones


def test_the_written_day_reads_back_as_a_request_table(tmp_path):
    from starsplus.inputs.compose import write_composed
    from starsplus.inputs.demand import load_request_table

    net, base, records, zones = _setup()
    req = compose_day(net, base, records, zones, counts={"A": 500, "B": 80, "C": 20}, base_region="A", seed=3)
    meta = write_composed(req, net, zones, tmp_path / "day.csv.gz")
    back = load_request_table(tmp_path / "day.csv.gz", net)
    np.testing.assert_array_equal(back.request_id, req.request_id)
    np.testing.assert_array_equal(back.origin, req.origin)
    np.testing.assert_array_equal(back.destination, req.destination)
    np.testing.assert_allclose(back.request_time_s, req.request_time_s, atol=1e-6)
    prov = json.loads(meta.read_text())
    assert prov["label"] == LABEL and prov["requests"] == len(req)


@pytest.mark.slow
@pytest.mark.realdata
def test_a_window_of_nyc_day_runs_on_the_city_graph_and_passes_the_audit(shared_data, tmp_path, module_cache):
    """End to end on the real pieces: the city graph's cover cache (built here, in a private cache
    folder), twenty minutes of the composite day, RPMP, the audit; run.json says it is composed."""
    from starsplus.audit.runner import audit_run
    from starsplus.run.scenario import run_scenario

    require(shared_data, "network/dimacs_ny/USA-road-d.NY.gr.gz")
    cfg, base = load_config("nyc_day", ["demand.start=08:00", "demand.end=08:20", "fleet.size=800",
                                        "constraints.max_walk_m=400", f"data_dir={json.dumps(str(shared_data))}"])
    metrics, out = run_scenario(cfg, base, tmp_path / "run")
    report = audit_run(out)
    assert report.ok, [(c.name, c.violations[:3]) for c in report.checks if c.violations]
    run = json.loads((out / "run.json").read_text())
    c = run["demand"]["cleaning"]
    assert c["composite"]["label"].startswith("composite day") and c["kept"] == metrics["n_requests"]
    assert c["input_rows"] == c["kept"] + c["outside_time_window"]
    assert 1_000 < metrics["n_requests"] < 3_000 and metrics["n_served"] > 0 and metrics["w_pick_m"] > 0
