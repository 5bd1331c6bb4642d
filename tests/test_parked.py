"""The parked vehicles' index (:mod:`starsplus.dispatch.parked`): its heap, its cells, and that visiting
the parked vehicles nearest first and stopping at the cost bound changes no assignment."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.config import load_config
from starsplus.dispatch.candidates import Grid, Probe, bucket, grid_geometry
from starsplus.dispatch.parked import FleetIndex, heap_pop, heap_push, parked_cells
from starsplus.run.scenario import run_scenario

OUTPUTS = ("requests.parquet", "stops.parquet", "vehicles.parquet", "metrics.json")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=200))
def test_the_heap_pops_in_order(keys):
    k, it = np.empty(len(keys)), np.empty(len(keys), np.int32)
    n = 0
    for i, x in enumerate(keys):
        n = heap_push(k, it, n, x, i)
    out = []
    while n:
        key, item, n = heap_pop(k, it, n)
        assert keys[item] == key
        out.append(key)
    assert out == sorted(keys)


def test_cells_come_nearest_first_and_bound_their_vehicles():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 5000, 400), rng.uniform(0, 3000, 400)
    geom = grid_geometry(x, y, 450.0)
    loc = rng.integers(0, 400, 300).astype(np.int32)
    ids = np.arange(0, 300, 2, dtype=np.int32)  # every other vehicle is parked
    start, items = bucket(x, y, loc, ids, geom)
    assert sorted(items.tolist()) == ids.tolist()
    n_cells = int(geom[3] * geom[4])
    grid = Grid(start, items, geom)
    index = FleetIndex(grid, grid, np.ones(300, np.int8), np.empty(300, np.int32), np.zeros(1, np.int64),
                       np.empty(n_cells, np.int64), np.empty(n_cells), np.empty(300), np.empty(300, np.int32),
                       np.zeros(4, np.int64))
    o = 17
    probe = Probe(o, 0.0, 0.0, x[o], y[o], 1800.0, True, 0.0, 0.0)
    n = parked_cells(index, probe)
    d = index.dmin[:n]
    assert n > 0 and (np.diff(d) >= 0).all()
    seen = set()
    for q in range(n):
        c = index.cells[q]
        for v in items[start[c]:start[c + 1]]:
            assert np.hypot(x[loc[v]] - x[o], y[loc[v]] - y[o]) >= d[q] - 1e-9
            seen.add(int(v))
    near = {int(v) for v in ids if np.hypot(x[loc[v]] - x[o], y[loc[v]] - y[o]) <= 1800.0}
    assert near <= seen  # every parked vehicle within the radius is in a listed cell


@pytest.fixture(scope="module")
def big_fleet(tmp_path_factory):
    """A fleet mostly parked (600 vehicles, 1500 requests an hour), RP and RPMP, pruning on and off."""
    tmp = tmp_path_factory.mktemp("parked")
    base = ["demand.n_requests=1500", "fleet.size=600", "demand.duration_s=3600"]
    runs = {}
    with pytest.MonkeyPatch.context() as m:
        m.setenv("STARSPLUS_CACHE", str(tmp / "cache"))
        for mode, extra in (("rp", []), ("rpmp", ["constraints.max_walk_m=300"])):
            for prune in ("true", "false"):
                cfg, where = load_config(None, base + extra + [f"dispatch.pruning={prune}"])
                runs[mode, prune] = run_scenario(cfg, where, tmp / f"{mode}-{prune}")[1]
    return runs


@pytest.mark.parametrize("mode", ["rp", "rpmp"])
def test_the_parked_vehicles_bound_changes_no_assignment(big_fleet, mode):
    on, off = big_fleet[mode, "true"], big_fleet[mode, "false"]
    for name in OUTPUTS:
        assert (on / name).read_bytes() == (off / name).read_bytes(), name
    s_on = json.loads((on / "run.json").read_text())["dispatch_stats"]
    s_off = json.loads((off / "run.json").read_text())["dispatch_stats"]
    assert s_on["served"] == s_off["served"] > 0
    assert s_on["skipped_by_cost_bound"] > 0
    # most of the fleet is never looked at: far fewer priced, and fewer even listed
    assert s_on["insertions_evaluated"] < s_off["insertions_evaluated"] / 3
    assert s_on["grid_candidates"] < s_off["grid_candidates"] / 3
