"""RPMP's own walking network (``[walk]``), linked to the driving network's nodes.

The paper walks on OpenStreetMap's walking network; without a ``[walk]`` section we walk on the
driving network made undirected (:func:`starsplus.oracle.walking.walking_graph`). With one, the
walking network is any network file (an OSM extract read for walking: footways, pedestrian
streets, steps; both directions always), and meeting points stay driving-network nodes: each
driving node is *linked* to its nearest walking node (straight line, metres) when that is within
``max_link_m``, and the walk between driving nodes ``u`` and ``v`` is ``link(u) + shortest walk
on the walking network + link(v)``. A driving node with no walking node near it has no walk
(its meeting-point set is itself).

Both are one graph for the bounded searches: driving nodes ``0..n-1``, walking nodes
``n..n+W-1``, the links as edges between them (:func:`combined_graph`). A driving node's only
edge is its link, so no walk passes *through* a driving node that the walking network does not
have. The run directory keeps the walking network (``walk_nodes.parquet``,
``walk_edges.parquet``, ``walk_links.parquet``) so the audit re-checks every walk on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from starsplus.inputs.snapping import snap_points
from starsplus.types import Network

__all__ = ["WalkNetwork", "combined_graph", "link_walk_network", "walk_tables"]


@dataclass
class WalkNetwork:
    """A walking network and the links of the driving nodes to it.

    Attributes
    ----------
    net : Network
        The walking network (its edges are walked both ways; ``length_m`` in metres).
    link : int64 array (n_drive,)
        The walking node (internal id of ``net``) each driving node is linked to, -1 for none.
    link_m : float64 array (n_drive,)
        Metres from the driving node to that walking node (straight line; NaN for none).
    max_link_m : float
        The largest link kept, metres.
    """

    net: Network
    link: np.ndarray
    link_m: np.ndarray
    max_link_m: float

    @property
    def linked(self) -> int:
        """Driving nodes with a walk."""
        return int((self.link >= 0).sum())


def link_walk_network(drive: Network, walk: Network, max_link_m: float) -> WalkNetwork:
    """Link every node of ``drive`` to its nearest node of ``walk`` within ``max_link_m`` metres."""
    node, dist = snap_points(walk, drive.lat, drive.lon)
    ok = dist <= max_link_m
    return WalkNetwork(walk, np.where(ok, node, -1).astype(np.int64), np.where(ok, dist, np.nan), float(max_link_m))


def combined_graph(n_drive: int, wn: WalkNetwork) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected CSR (indptr, indices, length_m) over driving nodes ``0..n-1`` and walking nodes
    ``n..n+W-1``: the walking edges both ways (the shortest of parallel ones) and the links."""
    w = wn.net
    n_walk = w.n_nodes
    ws = np.repeat(np.arange(n_walk, dtype=np.int64), np.diff(w.indptr)) + n_drive
    wt = w.indices.astype(np.int64) + n_drive
    drv = np.flatnonzero(wn.link >= 0).astype(np.int64)
    lk = wn.link[drv] + n_drive
    src = np.concatenate([ws, wt, drv, lk])
    dst = np.concatenate([wt, ws, lk, drv])
    length = np.concatenate([w.length_m, w.length_m, wn.link_m[drv], wn.link_m[drv]]).astype(np.float64)
    order = np.lexsort((length, dst, src))
    src, dst, length = src[order], dst[order], length[order]
    keep = np.r_[True, (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])][: src.size]
    src, dst, length = src[keep], dst[keep], length[keep]
    n = n_drive + n_walk
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, src + 1, 1)
    return np.cumsum(indptr), dst.astype(np.int32), length


def walk_tables(drive: Network, wn: WalkNetwork) -> dict[str, pd.DataFrame]:
    """The run directory's walking tables: ``walk_nodes`` (``node_id, lat, lon``), ``walk_edges``
    (``source, target, length_m``: walked both ways) and ``walk_links`` (``node_id`` of the driving
    network, ``walk_node_id``, ``length_m``), ids being the files' own."""
    w = wn.net
    src = np.repeat(np.arange(w.n_nodes), np.diff(w.indptr))
    drv = np.flatnonzero(wn.link >= 0)
    return {
        "walk_nodes": pd.DataFrame({"node_id": w.node_ids, "lat": w.lat, "lon": w.lon}),
        "walk_edges": pd.DataFrame({"source": w.node_ids[src], "target": w.node_ids[w.indices],
                                    "length_m": w.length_m}),
        "walk_links": pd.DataFrame({"node_id": drive.node_ids[drv], "walk_node_id": w.node_ids[wn.link[drv]],
                                    "length_m": wn.link_m[drv]}),
    }
