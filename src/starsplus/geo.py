"""Small geodesy helpers shared by the loaders and the dispatcher.

Coordinates are WGS84 degrees. For snapping and pruning we use a local equirectangular
projection around a reference point: over a city (tens of km) its error is far below the
snapping tolerance, and it keeps the code dependency-free (no pyproj).
"""

from __future__ import annotations

import numpy as np

EARTH_RADIUS_M = 6_371_008.8
METRES_PER_MILE = 1609.344


def haversine_m(lat1, lon1, lat2, lon2) -> np.ndarray:
    """Great-circle distance in metres between arrays of points given in degrees."""
    lat1, lon1, lat2, lon2 = (np.radians(np.asarray(a, dtype=np.float64)) for a in (lat1, lon1, lat2, lon2))
    a = np.sin((lat2 - lat1) / 2) ** 2 + np.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.minimum(a, 1.0)))


def project_local(lat, lon, lat0: float, lon0: float) -> tuple[np.ndarray, np.ndarray]:
    """Project degrees to metres (x east, y north) around (lat0, lon0), equirectangular."""
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    k = np.pi / 180.0 * EARTH_RADIUS_M
    x = (lon - lon0) * k * np.cos(np.radians(lat0))
    y = (lat - lat0) * k
    return x, y


def mph_to_mps(mph: float) -> float:
    """Miles per hour to metres per second."""
    return mph * METRES_PER_MILE / 3600.0
