"""Demand scaling: deterministic, the right size, ids unique and traceable, and no clones by default."""

from __future__ import annotations

import numpy as np
import pytest

from starsplus.errors import StarsError
from starsplus.inputs.scaling import MAX_FACTOR, same_od_share, scale_demand
from starsplus.inputs.synthetic import default_scenario


@pytest.fixture(scope="module")
def day():
    return default_scenario(seed=1)


def test_scale_factor_size_ids_and_determinism(day):
    net, req = day
    big = scale_demand(req, 3.5, seed=7, net=net)
    assert abs(len(big) - 3.5 * len(req)) < 0.02 * len(req)
    assert np.unique(big.request_id).size == len(big)
    assert set(np.unique(big.request_id // MAX_FACTOR)) == set(req.request_id)
    assert (np.diff(big.request_time_s) >= 0).all()
    span = 3600.0 * np.ceil(req.request_time_s.max() / 3600.0)
    assert big.request_time_s.min() >= 0 and big.request_time_s.max() < span
    again = scale_demand(req, 3.5, seed=7, net=net)
    for a, b in ((big.request_time_s, again.request_time_s), (big.origin, again.origin),
                 (big.destination, again.destination), (big.request_id, again.request_id)):
        np.testing.assert_array_equal(a, b)
    other = scale_demand(req, 3.5, seed=8, net=net)
    assert not np.array_equal(big.request_time_s, other.request_time_s)
    assert big.cleaning["scale_factor"] == 3.5 and big.cleaning["scaled_from"] == len(req)
    assert big.cleaning["scale_method"] == "displace"


def test_originals_kept_and_copies_have_their_own_ends_nearby(day):
    net, req = day
    big = scale_demand(req, 3.0, seed=3, net=net, radius_m=400.0)
    copy_no = big.request_id % MAX_FACTOR
    orig = np.searchsorted(req.request_id, big.request_id // MAX_FACTOR)
    assert (np.diff(req.request_id) > 0).all()  # searchsorted above needs sorted ids
    first = copy_no == 0
    # the originals are untouched
    np.testing.assert_array_equal(big.origin[first], req.origin[orig[first]])
    np.testing.assert_array_equal(big.destination[first], req.destination[orig[first]])
    np.testing.assert_allclose(big.request_time_s[first], req.request_time_s[orig[first]])
    # every copy moved at least one end, never further than the radius (straight line)
    x, y = net.projected()
    moved = ~first
    same_both = (big.origin[moved] == req.origin[orig[moved]]) & (big.destination[moved] == req.destination[orig[moved]])
    assert not same_both.any()
    for ends, base in ((big.origin, req.origin), (big.destination, req.destination)):
        d = np.hypot(x[ends[moved]] - x[base[orig[moved]]], y[ends[moved]] - y[base[orig[moved]]])
        assert d.max() <= 400.0 + 1e-6
        assert np.median(d) > 50.0  # they really move


def test_no_twins_unlike_cloning(day):
    """Cloning gives every copy a same-OD twin within 300 s; displacement keeps the day's share."""
    net, req = day
    base = same_od_share(req)
    displaced = same_od_share(scale_demand(req, 3.5, seed=1, net=net))
    cloned = same_od_share(scale_demand(req, 3.5, seed=1, method="clone"))
    assert cloned > 95.0
    assert displaced < base + 5.0, (base, displaced)


def test_time_profile_kept_and_wrapped_not_clipped(day):
    net, req = day
    big = scale_demand(req, 4.0, seed=2, net=net, jitter_s=300.0)
    bins = np.arange(0.0, np.ceil(req.request_time_s.max()) + 1800.0, 1800.0)
    h0 = np.histogram(req.request_time_s, bins)[0] / len(req)
    h1 = np.histogram(big.request_time_s, bins)[0] / len(big)
    assert np.abs(h1 - h0).max() < 0.02
    # clipping piled copies up at t = 0; wrapping does not
    at_zero = np.count_nonzero(big.request_time_s == 0.0)
    assert at_zero <= 4 * np.count_nonzero(req.request_time_s == 0.0)
    clipped = scale_demand(req, 4.0, seed=2, method="clone", jitter_s=300.0)
    assert np.count_nonzero(clipped.request_time_s == 0.0) > at_zero


def test_same_od_share_by_hand():
    net, req = default_scenario(seed=1)
    sub = type(req)(request_id=np.arange(4), request_time_s=np.array([0.0, 100.0, 500.0, 900.0]),
                    origin=np.array([1, 1, 1, 2], np.int32), destination=np.array([5, 5, 5, 5], np.int32),
                    passengers=np.ones(4, np.int32))
    # 0 and 100 s are twins (100 s apart); 500 s is 400 s from its nearest; 900 s has another origin
    assert same_od_share(sub) == 50.0
    assert same_od_share(sub, within_s=400.0) == 75.0


def test_scale_one_is_identity_and_bad_input_errors(day):
    net, req = day
    assert scale_demand(req, 1.0) is req
    assert 0.4 * len(req) < len(scale_demand(req, 0.5, net=net)) < 0.6 * len(req)
    with pytest.raises(StarsError, match="demand.scale"):
        scale_demand(req, 40)
    with pytest.raises(StarsError, match="demand.scale_method"):
        scale_demand(req, 2.0, method="twins")
    with pytest.raises(StarsError, match="needs the network"):
        scale_demand(req, 2.0)
