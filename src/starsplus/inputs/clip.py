"""Clipping a network to polygons (e.g. the five NYC boroughs), keeping the largest SCC.

Polygons come from a GeoJSON file (optionally gzipped) of Polygon / MultiPolygon features in
lon/lat; ``names`` picks features by their ``name`` (or ``borough``) property, case-insensitive.
A node is kept when it lies inside any picked polygon, outside its holes
(:func:`starsplus.inputs.polygons.points_in_polygons`); an edge is kept when both its ends are.
The clipped graph is then restricted to its largest strongly connected component, as every
network is.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np

from starsplus.errors import StarsError
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.polygons import points_in_polygons
from starsplus.types import Network


def _features(path: str | Path) -> list[tuple[str, set[str], list[list[np.ndarray]]]]:
    """Each Polygon / MultiPolygon feature: its name, its lower-cased ``name`` / ``borough`` labels,
    and its polygons (each a list of rings, outer first, as ``(k, 2)`` lon/lat arrays)."""
    p = Path(path)
    if not p.is_file():
        raise StarsError("polygon file does not exist", source=str(p))
    try:
        opener = gzip.open if p.suffix == ".gz" else open
        with opener(p, "rt", encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as e:
        raise StarsError(f"not a readable GeoJSON file ({e})", source=str(p)) from None
    if not isinstance(data, dict):
        raise StarsError("expected a GeoJSON object (a FeatureCollection or a Feature)", source=str(p))
    out = []
    for i, f in enumerate(data.get("features", [data] if data.get("type") == "Feature" else [])):
        props = f.get("properties") or {}
        labels = {str(props.get(k, "")).lower() for k in ("name", "borough")} - {""}
        geom = f.get("geometry") or {}
        coords = geom.get("coordinates", [])
        if geom.get("type") == "Polygon":
            coords = [coords]
        elif geom.get("type") != "MultiPolygon":
            continue
        try:  # rings of at least three [lon, lat] points; an empty or broken ring is an error
            polys = [[_ring(ring) for ring in poly] for poly in coords]
        except (TypeError, ValueError) as e:
            raise StarsError(f"feature {i}: bad polygon coordinates ({e})", source=str(p)) from None
        out.append((str(props.get("name") or props.get("borough") or f"feature {i}"), labels, polys))
    if not out:
        raise StarsError("no Polygon or MultiPolygon features", source=str(p))
    return out


def _ring(ring) -> np.ndarray:
    a = np.asarray(ring, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 3 or a.shape[1] < 2:
        raise ValueError(f"a ring needs at least 3 [lon, lat] points, got shape {a.shape}")
    return a[:, :2]


def read_named_polygons(path: str | Path) -> dict[str, list[list[np.ndarray]]]:
    """The polygons of every feature by its ``name`` (else ``borough``) property, in file order."""
    named: dict[str, list[list[np.ndarray]]] = {}
    for name, _, polys in _features(path):
        named.setdefault(name, []).extend(polys)
    return named


def read_polygons(path: str | Path, names: list[str] | None = None) -> list[list[np.ndarray]]:
    """Polygons of the features whose ``name`` or ``borough`` is in ``names`` (case-insensitive; default all)."""
    wanted = {n.lower() for n in names} if names else None
    polys, found = [], set()
    for _, labels, p in _features(path):
        if wanted is None or labels & wanted:
            polys.extend(p)
            found |= labels
    if wanted is not None and wanted - found:
        raise StarsError(f"no feature named {sorted(wanted - found)} (names: 'name' or 'borough' properties)",
                         source=str(path))
    return polys


def clip_network(net: Network, polygons: list[list[np.ndarray]], name: str | None = None,
                 buffer_m: float = 0.0) -> Network:
    """The sub-network inside the polygons, restricted to its largest strongly connected component.

    ``buffer_m`` also keeps the nodes within that distance of a node inside: bridges and tunnels
    whose middle nodes lie over water (outside every polygon) would otherwise cut a borough off
    (Staten Island, with the DIMACS graph); nodes beyond the water stay out when the buffer is
    narrower than it.
    """
    keep = points_in_polygons(net.lon, net.lat, polygons)
    if not keep.any():
        raise StarsError("no node of the network lies inside the clipping polygons", source=net.name)
    if buffer_m > 0:
        from scipy.spatial import cKDTree

        x, y = net.projected()
        d, _ = cKDTree(np.column_stack([x[keep], y[keep]])).query(np.column_stack([x, y]), k=1,
                                                                    distance_upper_bound=buffer_m)
        keep |= np.isfinite(d)
    src = np.repeat(np.arange(net.n_nodes), np.diff(net.indptr))
    dst = net.indices.astype(np.int64)
    e = keep[src] & keep[dst]
    new = np.cumsum(keep) - 1
    clipped = build_network(name or f"{net.name}-clipped", net.node_ids[keep], net.lat[keep], net.lon[keep],
                            new[src[e]], new[dst[e]], net.length_m[e], net.travel_time_s[e], weights="network",
                            min_edge_time_s=0.0, source_files=net.source_files)
    clipped.info.update({"clipped_from_nodes": net.n_nodes, "kept_by_polygons_and_buffer": int(keep.sum()),
                         "buffer_m": buffer_m, "parent": net.info})
    return clipped
