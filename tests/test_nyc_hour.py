"""The five-borough hour (built-in scenario ``nyc_hour``): its config and its raw TLC demand.

The scenario's own network (DIMACS NY clipped to the boroughs, 57k nodes) needs a cover cache
that takes tens of minutes to build, so the demand is loaded here onto a light stand-in: a
lattice of nodes about 280 m apart over the boroughs' box. What is checked is the loader on
the raw 2015 file: every input row accounted for (kept + dropped by reason + outside the hour)
and requests in several boroughs. Skipped, with the reason, when ../shared/data is absent. Also:
a grid's ``region_groups`` (the paper's Manhattan against the other boroughs combined).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import require

from starsplus.analysis.experiments import region_table
from starsplus.config import load_config
from starsplus.inputs.cleaning import REASONS
from starsplus.inputs.clip import read_named_polygons
from starsplus.inputs.demand import load_tlc
from starsplus.inputs.netbuild import build_network
from starsplus.rundir.metrics import ALL, OUTSIDE, region_of
from starsplus.types import Network

HOUR = "trips/tlc_yellow_2015-01-10_h00/yellow_tripdata_2015-01-10_h00.csv.gz"
BOROUGHS = "boundaries/borough.geojson.gz"
ROWS = 32_615  # raw rows of the file (SOURCES.md)


def city_lattice(step_deg: float = 0.0025) -> Network:
    """A 4-neighbour lattice over the five boroughs' box, nodes about 280 m apart (water included,
    so that it stays one strongly connected piece)."""
    lats = np.arange(40.49, 40.92, step_deg)
    lons = np.arange(-74.26, -73.69, step_deg * 1.3)
    lat, lon = (a.ravel() for a in np.meshgrid(lats, lons, indexing="ij"))
    grid = np.arange(lat.size).reshape(len(lats), len(lons))
    src = np.r_[grid[:, :-1].ravel(), grid[:-1, :].ravel()]
    dst = np.r_[grid[:, 1:].ravel(), grid[1:, :].ravel()]
    src, dst = np.r_[src, dst], np.r_[dst, src]
    length = np.hypot((lat[src] - lat[dst]) * 111_000, (lon[src] - lon[dst]) * 84_000)
    return build_network("city-lattice", np.arange(lat.size), lat, lon, src, dst, length)


@pytest.fixture(scope="module")
def hour(shared_data):
    path = require(shared_data, HOUR)
    boroughs = read_named_polygons(require(shared_data, BOROUGHS))
    cfg, _ = load_config("nyc_hour", [f"data_dir={json.dumps(str(shared_data))}"])
    dc = cfg.demand
    net = city_lattice()
    req = load_tlc(path, net, start=dc.start, end=dc.end, passengers=dc.passengers, max_snap_m=dc.max_snap_m,
                   max_duration_s=dc.max_duration_s, max_speed_mps=dc.max_speed_mps)
    return cfg, net, req, boroughs


@pytest.mark.realdata
def test_scenario_is_the_hour_on_the_five_boroughs(hour):
    cfg, _, _, _ = hour
    assert cfg.demand.format == "tlc" and cfg.demand.path.endswith("yellow_tripdata_2015-01-10_h00.csv.gz")
    assert (cfg.demand.start, cfg.demand.end) == ("2015-01-10T00:00:00", "2015-01-10T01:00:00")
    assert cfg.network.format == "dimacs" and cfg.network.oracle == "cache"
    assert cfg.network.clip.endswith("borough.geojson.gz") and cfg.network.clip_buffer_m == 1000


@pytest.mark.realdata
def test_every_row_is_kept_or_dropped_for_one_reason(hour):
    _, _, req, _ = hour
    c = req.cleaning
    assert c["input_rows"] == ROWS
    assert c["kept"] == len(req)
    assert c["input_rows"] == c["kept"] + c["outside_time_window"] + sum(c[r] for r in REASONS)
    # the real dirt of the file: zero coordinates (721 rows have one), day-long or negative durations
    assert c["zero_coordinates"] > 500 and c["absurd_duration"] > 0
    # 26,572 pickups in the hour (SOURCES.md); the cleaning and the lattice take some
    assert 24_000 < len(req) <= 26_572
    # the 5,942 pickups of 23:xx the evening before (and the strays) are outside the window
    assert c["outside_time_window"] > 5_500
    t = req.request_time_s
    assert t.min() >= 0 and t.max() < 3600 and np.all(np.diff(t) >= 0)
    assert req.start_datetime == "2015-01-10T00:00:00"


@pytest.mark.realdata
def test_requests_start_in_several_boroughs(hour):
    _, net, req, boroughs = hour
    where = region_of(net.lon[req.origin], net.lat[req.origin], boroughs)
    names, counts = np.unique(where, return_counts=True)
    count = dict(zip(names.tolist(), counts.tolist()))
    assert count["Manhattan"] > 0.7 * len(req)  # about 73 % of rows have both ends in Manhattan
    # yellow cabs pick up mostly in Manhattan, then Brooklyn and Queens (the airports), a few in the Bronx
    assert count["Brooklyn"] > 500 and count["Queens"] > 500 and count["Bronx"] >= 10


def test_region_groups_add_rows_for_regions_combined():
    """The by-region table of a grid with ``region_groups`` (the paper's Manhattan against the
    other boroughs combined): one row per group, before the total."""
    rq = pd.DataFrame({"status": ["served", "rejected", "served", "served", "served"],
                       "wait_s": [10.0, np.nan, 30.0, 50.0, 70.0], "extra_s": [1.0, np.nan, 2.0, 3.0, 4.0],
                       "total_delay_s": [11.0, np.nan, 32.0, 53.0, 74.0],
                       "walk_pickup_m": [0.0, np.nan, 100.0, 0.0, 0.0], "walk_dropoff_m": [0.0] * 5})
    where = np.array(["Manhattan", "Queens", "Brooklyn", "Manhattan", OUTSIDE], dtype=object)
    t = region_table(rq, where, {"Queens": "Other boroughs", "Brooklyn": "Other boroughs"})
    assert t["region"].tolist() == ["Brooklyn", "Manhattan", "Queens", OUTSIDE, "Other boroughs", ALL]
    other = t.set_index("region").loc["Other boroughs"]
    assert other["n_requests"] == 2 and other["service_rate_pct"] == 50.0 and other["t_wait_s"] == 30.0
    assert region_table(rq, where)["region"].tolist() == ["Brooklyn", "Manhattan", "Queens", OUTSIDE, ALL]
