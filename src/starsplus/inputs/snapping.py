"""Snapping points onto a network: nearest node in the network's local projection.

Points go to the nearest node by Euclidean distance in the network's local projection
(:meth:`~starsplus.types.Network.projected`, metres), with :class:`scipy.spatial.cKDTree`.
"""

from __future__ import annotations

import numpy as np

from starsplus.errors import StarsError
from starsplus.geo import project_local
from starsplus.types import Network


def snap_points(net: Network, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest node of ``net`` for each point.

    Parameters
    ----------
    net : Network
    lat, lon : float arrays
        WGS84 degrees; must be finite.

    Returns
    -------
    node : int32 array
        Internal node ids.
    dist_m : float64 array
        Distance to that node in metres (local equirectangular projection around ``net.center``).
    """
    if net.n_nodes == 0:
        raise StarsError("the network has no nodes to snap requests onto", source=net.name)
    x, y = net.projected()
    # here, not at the top: scipy.spatial adds 0.3 s to every run's start
    from scipy.spatial import cKDTree

    tree = cKDTree(np.column_stack((x, y)))
    lat0, lon0 = net.center
    px, py = project_local(lat, lon, lat0, lon0)
    dist, idx = tree.query(np.column_stack((px, py)), k=1, workers=-1)
    return np.asarray(idx, dtype=np.int32), np.asarray(dist, dtype=np.float64)


def _snap_pairs(net: Network, olat, olon, dlat, dlon, rows: np.ndarray):
    """Snap origins and destinations of the selected ``rows``; others get node -1 and distance inf."""
    n = rows.shape[0]
    node = np.full(2 * n, -1, dtype=np.int32)
    dist = np.full(2 * n, np.inf)
    sel = np.flatnonzero(rows)
    if sel.size:
        nd, dd = snap_points(net, np.concatenate((olat[sel], dlat[sel])), np.concatenate((olon[sel], dlon[sel])))
        node[np.concatenate((sel, sel + n))] = nd
        dist[np.concatenate((sel, sel + n))] = dd
    return node[:n], node[n:], dist[:n], dist[n:]
