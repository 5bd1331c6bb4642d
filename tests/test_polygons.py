"""The one point-in-polygon (starsplus.inputs.polygons): holes, islands in holes, multipolygons."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from starsplus.inputs.polygons import first_region, points_in_polygons


def square(half: float, cx: float = 0.0, cy: float = 0.0, clockwise: bool = False) -> np.ndarray:
    """A closed square ring of half-side ``half`` around (cx, cy)."""
    ring = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], float) * half + [cx, cy]
    return ring[::-1].copy() if clockwise else ring


# a square with a hole, and an island inside the hole (a MultiPolygon's second polygon)
OUTER, HOLE, ISLAND = square(10), square(6), square(2)
DONUT = [OUTER, HOLE]
DONUT_AND_ISLAND = [[OUTER, HOLE], [ISLAND]]


def test_hole_is_out_and_island_in_the_hole_is_in():
    x = np.array([0.0, 4.0, 8.0, 12.0, 1.0, -3.0, -7.5])  # island, hole, ring, outside, island, hole, ring
    y = np.zeros_like(x)
    assert points_in_polygons(x, y, [DONUT]).tolist() == [False, False, True, False, False, False, True]
    assert points_in_polygons(x, y, DONUT_AND_ISLAND).tolist() == [True, False, True, False, True, False, True]
    # ring orientation does not matter (GeoJSON's winding rule is advisory)
    flipped = [[OUTER[::-1], HOLE[::-1]], [ISLAND[::-1]]]
    assert points_in_polygons(x, y, flipped).tolist() == points_in_polygons(x, y, DONUT_AND_ISLAND).tolist()


def test_several_holes_multipolygon_and_nan():
    two_holes = [square(10), square(2, -5, 0), square(2, 5, 0)]
    far = [square(1, 100, 100)]
    x = np.array([-5.0, 5.0, 0.0, 100.0, 50.0, np.nan, 0.0])
    y = np.array([0.0, 0.0, 0.0, 100.0, 50.0, 0.0, np.nan])
    assert points_in_polygons(x, y, [two_holes, far]).tolist() == [False, False, True, True, False, False, False]
    assert points_in_polygons(x, y, []).tolist() == [False] * 7
    assert points_in_polygons(np.array([]), np.array([]), [two_holes]).shape == (0,)


def test_first_region_takes_the_first_and_minus_one_for_none():
    x = np.array([0.0, 4.0, 8.0, 30.0, np.nan])
    y = np.zeros_like(x)
    regions = [DONUT_AND_ISLAND, [[square(50)]]]  # the second covers everything, holes included
    assert first_region(x, y, regions).tolist() == [0, 1, 0, 1, -1]
    assert first_region(x, y, regions[::-1]).tolist() == [0, 0, 0, 0, -1]
    assert first_region(x, y, []).tolist() == [-1] * 5


@settings(max_examples=60, deadline=None)
@given(sizes=st.lists(st.integers(1, 40), min_size=1, max_size=7, unique=True),
       seed=st.integers(0, 2**31 - 1))
def test_nested_rings_follow_the_even_odd_rule(sizes, seed):
    """Concentric squares, largest first, grouped as GeoJSON does (outer, hole), (island, hole), ...:
    a point is inside exactly when an odd number of the rings contain it."""
    half = sorted(sizes, reverse=True)
    rings = [square(h) for h in half]
    polygons = [rings[k:k + 2] for k in range(0, len(rings), 2)]
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-45, 45, 500), rng.uniform(-45, 45, 500)
    x, y = np.round(x) + 0.5, np.round(y) + 0.5  # never on an edge (edges at integers)
    depth = (np.maximum(np.abs(x), np.abs(y))[:, None] < np.array(half)[None, :]).sum(axis=1)
    np.testing.assert_array_equal(points_in_polygons(x, y, polygons), depth % 2 == 1)
