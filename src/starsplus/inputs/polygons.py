"""Point in polygon: the one test every caller uses (clipping, regions of a report, taxi zones).

Polygons follow GeoJSON (and the OGC simple-features model): a polygon is a list of rings, each a
``(k, 2)`` array of lon/lat (or any planar x/y), the outer ring first and its holes after it; a
region is a list of such polygons (a MultiPolygon), and is their union. A point is inside a polygon
when it is inside the outer ring and inside none of the holes; for a valid polygon (holes inside
the outer ring, not overlapping one another) this is the even-odd rule over its rings. An island
inside a hole is a polygon of its own (a MultiPolygon's next member; pyshp's ``__geo_interface__``
groups a shapefile's rings so), so its points are inside the region.

Each ring is tested with matplotlib's ``Path.contains_points`` (already a dependency; vectorised
over the points), after a bounding-box filter. A point on a ring's edge is inside or outside as
matplotlib decides (consistently for the same ring); points with a NaN coordinate are never inside.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from matplotlib.path import Path as MplPath

from starsplus.errors import StarsError

Ring = np.ndarray  #: ``(k, 2)`` float coordinates, lon then lat
Polygon = Sequence[Ring]  #: the outer ring, then its holes
Region = Sequence[Polygon]  #: a MultiPolygon: the union of its polygons


def _in_ring(ring: Ring, pts: np.ndarray) -> np.ndarray:
    return MplPath(np.asarray(ring, dtype=np.float64)[:, :2]).contains_points(pts)


def points_in_polygons(lon: np.ndarray, lat: np.ndarray, polygons: Region) -> np.ndarray:
    """Which points lie inside any of the polygons (and outside its holes).

    Parameters
    ----------
    lon, lat : np.ndarray, shape (n,)
        Point coordinates, degrees (or the polygons' planar units).
    polygons : sequence of polygons
        Each a sequence of rings, ``(k, 2)`` arrays of ``[lon, lat]``: the outer ring first,
        then its holes (GeoJSON's Polygon coordinates; a MultiPolygon is a sequence of them).

    Returns
    -------
    np.ndarray of bool, shape (n,)
        True where the point is inside some polygon's outer ring and inside none of that
        polygon's holes.
    """
    lon = np.asarray(lon, dtype=np.float64).reshape(-1)
    lat = np.asarray(lat, dtype=np.float64).reshape(-1)
    mask = np.zeros(lon.shape[0], dtype=bool)
    for rings in polygons:
        if len(rings) == 0:
            continue
        lo, hi = _box([rings[0]])
        # only points in the outer ring's box, not already inside an earlier polygon (NaN: never)
        idx = np.flatnonzero((lon >= lo[0]) & (lon <= hi[0]) & (lat >= lo[1]) & (lat <= hi[1]) & ~mask)
        if idx.size == 0:
            continue
        pts = np.column_stack([lon[idx], lat[idx]])
        hit = _in_ring(rings[0], pts)
        for hole in rings[1:]:
            hit &= ~_in_ring(hole, pts)
        mask[idx[hit]] = True
    return mask


def _box(rings: Sequence[Ring]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the rings' bounding box."""
    pts = np.concatenate([np.asarray(r, dtype=np.float64)[:, :2] for r in rings])
    return pts.min(axis=0), pts.max(axis=0)


def check_lonlat(regions: Iterable[Region], source: str, fix: str) -> None:
    """Check that coordinates read without a coordinate system are lon/lat degrees.

    Parameters
    ----------
    regions : iterable of regions
        The polygons of a file (each region a sequence of polygons, as :func:`first_region` takes).
    source : str
        The file, named in the error.
    fix : str
        What would fix the file, ending the error (e.g. "add its .prj beside the .shp").

    Raises
    ------
    StarsError
        When a coordinate is not finite, or lies outside longitude [-180, 180] / latitude
        [-90, 90] degrees: the file is projected (metres, feet) and names no coordinate system.
    """
    rings = [np.asarray(r, dtype=np.float64)[:, :2] for region in regions for poly in region for r in poly]
    if not rings:
        return
    lo, hi = _box(rings)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise StarsError("some polygon coordinates are not finite numbers", source=source)
    if lo[0] >= -180 and hi[0] <= 180 and lo[1] >= -90 and hi[1] <= 90:
        return
    raise StarsError(f"the coordinates look projected, not lon/lat degrees (x {lo[0]:,.0f} to {hi[0]:,.0f}, "
                     f"y {lo[1]:,.0f} to {hi[1]:,.0f}), and the file names no coordinate system: {fix}",
                     source=source)


def first_region(lon: np.ndarray, lat: np.ndarray, regions: Sequence[Region]) -> np.ndarray:
    """The index of the first region that contains each point (regions may overlap).

    Parameters
    ----------
    lon, lat : np.ndarray, shape (n,)
        Point coordinates, as for :func:`points_in_polygons`.
    regions : sequence of regions
        Each a sequence of polygons, as ``polygons`` of :func:`points_in_polygons`.

    Returns
    -------
    np.ndarray of int64, shape (n,)
        The position in ``regions`` of the first region containing the point, -1 where none
        does (NaN coordinates included).
    """
    lon = np.asarray(lon, dtype=np.float64).reshape(-1)
    lat = np.asarray(lat, dtype=np.float64).reshape(-1)
    out = np.full(lon.shape[0], -1, dtype=np.int64)
    free = np.isfinite(lon) & np.isfinite(lat)  # not yet in a region
    for k, polys in enumerate(regions):
        outers = [rings[0] for rings in polys if len(rings)]
        if not outers:
            continue
        lo, hi = _box(outers)  # the region's box first: most regions are far from most points
        near = np.flatnonzero(free & (lon >= lo[0]) & (lon <= hi[0]) & (lat >= lo[1]) & (lat <= hi[1]))
        hit = near[points_in_polygons(lon[near], lat[near], polys)]
        out[hit] = k
        free[hit] = False
    return out
