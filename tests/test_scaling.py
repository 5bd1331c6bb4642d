"""Demand scaling: deterministic, the right size, ids unique and traceable."""

from __future__ import annotations

import numpy as np
import pytest

from starsplus.errors import StarsError
from starsplus.inputs.scaling import MAX_FACTOR, scale_demand
from starsplus.inputs.synthetic import default_scenario


def test_scale_factor_size_ids_and_determinism():
    _, req = default_scenario(seed=1)
    big = scale_demand(req, 3.5, seed=7)
    assert abs(len(big) - 3.5 * len(req)) < 0.02 * len(req)
    assert np.unique(big.request_id).size == len(big)
    assert set(np.unique(big.request_id // MAX_FACTOR)) == set(req.request_id)
    assert (np.diff(big.request_time_s) >= 0).all()
    assert big.request_time_s.min() >= 0 and big.request_time_s.max() <= req.request_time_s.max()
    again = scale_demand(req, 3.5, seed=7)
    np.testing.assert_array_equal(big.request_time_s, again.request_time_s)
    np.testing.assert_array_equal(big.origin, again.origin)
    other = scale_demand(req, 3.5, seed=8)
    assert not np.array_equal(big.request_time_s, other.request_time_s)
    assert big.cleaning["scale_factor"] == 3.5 and big.cleaning["scaled_from"] == len(req)


def test_scale_one_is_identity_and_bad_factor_errors():
    _, req = default_scenario(seed=1)
    assert scale_demand(req, 1.0) is req
    assert 0.4 * len(req) < len(scale_demand(req, 0.5)) < 0.6 * len(req)
    with pytest.raises(StarsError, match="demand.scale"):
        scale_demand(req, 40)
