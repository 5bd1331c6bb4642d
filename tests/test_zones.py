"""Taxi zones as cover-cache partitions: the shapefile reader, the EPSG:2263 inversion, exactness."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require
from matplotlib.path import Path as MplPath

from starsplus.inputs.network import load_network
from starsplus.inputs.zones import (
    read_taxi_zones,
    state_plane_to_lonlat,
    zone_partition,
)
from starsplus.oracle.matrix import build_oracle
from starsplus.oracle.select import make_oracle


def test_state_plane_origin_and_scale():
    # the projection's origin: x0 = 300,000 m (984,250 ftUS) at 74 W, 40 10' N
    lon, lat = state_plane_to_lonlat(np.array([984250.0]), np.array([0.0]))
    assert lon[0] == pytest.approx(-74.0, abs=1e-9) and lat[0] == pytest.approx(40 + 10 / 60, abs=1e-9)
    # 1 km north along the central meridian is about 0.009 degrees of latitude
    _, lat2 = state_plane_to_lonlat(np.array([984250.0]), np.array([1000 / (1200 / 3937)]))
    assert (lat2[0] - lat[0]) * 111_000 == pytest.approx(1000, rel=0.01)


@pytest.fixture(scope="module")
def zones(shared_data):
    return read_taxi_zones(require(shared_data, "zones/taxi_zones.zip"))


def test_zones_read_and_land_on_the_map(zones):
    assert len(zones) == 263
    by_borough = {}
    for z in zones:
        by_borough[z["borough"]] = by_borough.get(z["borough"], 0) + 1
    assert by_borough == {"EWR": 1, "Queens": 69, "Bronx": 43, "Manhattan": 69, "Staten Island": 20,
                          "Brooklyn": 61}
    ewr = zones[0]["rings"][0]
    assert zones[0]["zone"] == "Newark Airport"
    assert -74.2 < ewr[:, 0].mean() < -74.15 and 40.66 < ewr[:, 1].mean() < 40.71


def test_manhattan_nodes_fall_in_manhattan_zones_and_the_cache_is_exact(zones, shared_data, tmp_path):
    net = load_network(require(shared_data, "network/manhattan_wallar"), "wallar")
    pts = np.column_stack([net.lon, net.lat])
    in_man = np.zeros(net.n_nodes, bool)
    for z in zones:
        if z["borough"] == "Manhattan":
            for ring in z["rings"]:
                in_man |= MplPath(ring).contains_points(pts)
    assert in_man.mean() > 0.99  # the projection is right to a few metres
    x, y = net.projected()
    labels = zone_partition(net.lon, net.lat, zones, x, y)
    assert labels.min() == 0 and np.unique(labels).size == labels.max() + 1
    orc = make_oracle(net, "cache", cache=tmp_path, min_len=2, jobs=1, zones=require(shared_data,
                                                                                   "zones/taxi_zones.zip"))
    assert orc.info["partitions"] == labels.max() + 1
    ref = build_oracle(net, cache=tmp_path).time_to
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, net.n_nodes, 20_000), rng.integers(0, net.n_nodes, 20_000)
    np.testing.assert_allclose(orc.travel_time(a, b), ref[b, a], rtol=1e-5, atol=1e-3)
