"""OSMnx GraphML loader (``.graphml`` or ``.graphml.gz``), parsed with ``xml.etree`` (no networkx).

``<key>`` declarations map key ids to attribute names; without them the raw key ids are the
names. Coordinates: node ``lat``/``lon``, else ``y``/``x`` when they look like degrees. Edge
``length`` (m) is required; ``travel_time`` or ``time_mean`` (s) is used for
``weights="network"``. Parallel MultiDiGraph edges are reduced by
:func:`~starsplus.inputs.netbuild.build_network`.
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from collections.abc import Callable

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.netfiles import (
    READ_ERRORS,
    PathLike,
    _check_unique,
    _existing,
    _is_gz,
)
from starsplus.types import Network


def load_graphml(path: PathLike, *, name: str | None = None, **kw) -> Network:
    """Load an OSMnx GraphML file (plain or gzipped).

    Parameters
    ----------
    path : path-like
        The ``.graphml`` or ``.graphml.gz`` file.
    name : str, optional
        Network name; defaults to the file name without suffixes.

    Returns
    -------
    Network
        Lengths from the edge ``length`` attribute (m); network times from ``travel_time``
        or else ``time_mean`` (s).
    """
    p = _existing(path)
    where = str(p)
    keys: dict[str, str] = {}
    nodes: list[tuple[str, dict[str, str]]] = []
    edges: list[tuple[str, str, dict[str, str]]] = []
    undirected = False
    try:
        with (gzip.open(p, "rb") if _is_gz(p) else open(p, "rb")) as fh:
            for event, el in ET.iterparse(fh, events=("start", "end")):
                tag = el.tag.rsplit("}", 1)[-1]
                if event == "start":
                    undirected = undirected or (tag == "graph" and el.get("edgedefault") == "undirected")
                elif tag == "key":
                    keys[el.get("id", "")] = el.get("attr.name", el.get("id", ""))
                elif tag in ("node", "edge"):
                    data = {d.get("key", ""): (d.text or "") for d in el if d.tag.rsplit("}", 1)[-1] == "data"}
                    if tag == "node":
                        nodes.append((el.get("id", ""), data))
                    else:
                        s, t = el.get("source", ""), el.get("target", "")
                        edges.append((s, t, data))
                        if el.get("directed", "false" if undirected else "true") == "false":
                            edges.append((t, s, data))
                    el.clear()
    except READ_ERRORS as exc:
        raise StarsError(f"cannot parse GraphML: {exc}", source=where) from None
    node_attrs = sorted({keys.get(k, k) for _, d in nodes for k in d})
    edge_attrs = sorted({keys.get(k, k) for _, _, d in edges for k in d})

    def values(items: list[dict[str, str]], attr: str, label: Callable[[int], str],
               missing_ok: bool = False) -> np.ndarray:
        ids = [k for k, v in keys.items() if v == attr] + [attr]
        texts = [next((d[k] for k in ids if k in d), None) for d in items]
        arr = pd.to_numeric(pd.Series(texts, dtype=object), errors="coerce").to_numpy(dtype=np.float64)
        if np.isnan(arr).any() and not missing_ok:  # missing edge times: build_network replaces them
            raise StarsError(f"{label(int(np.flatnonzero(np.isnan(arr))[0]))} has no numeric {attr!r} attribute",
                             source=where)
        return arr

    node_data = [d for _, d in nodes]
    coords = None
    for la, lo in (("lat", "lon"), ("y", "x")):
        if la in node_attrs and lo in node_attrs:
            cand = [values(node_data, c, lambda i: f"node {nodes[i][0]}") for c in (la, lo)]
            if la == "lat" or (np.abs(cand[0]).max() <= 90 and np.abs(cand[1]).max() <= 180):
                coords = cand
                break
    if coords is None:
        raise StarsError(f"the graph has no node coordinates (x/y or lat/lon in degrees); node attributes "
                         f"found: {node_attrs or 'none'}; edge attributes found: {edge_attrs or 'none'}",
                         source=where)
    raw_ids = [i for i, _ in nodes]
    try:
        node_ids = np.array([int(i) for i in raw_ids], dtype=np.int64)
    except (ValueError, OverflowError):  # OverflowError: past int64
        bad = next((i for i in raw_ids if not i.lstrip("-").isdigit() or abs(int(i)) >= 2**63), raw_ids[0])
        raise StarsError(f"node ids must be integers (OSM ids, 64-bit), found {bad!r}", source=where) from None
    _check_unique(node_ids, p, lambda i: i + 1)
    index = {s: i for i, s in enumerate(raw_ids)}
    unknown = next(((k, s if s not in index else t) for k, (s, t, _) in enumerate(edges)
                    if s not in index or t not in index), None)
    if unknown is not None:
        k, bad = unknown
        raise StarsError(f"edge #{k + 1} ({edges[k][0]} -> {edges[k][1]}) refers to unknown node id {bad}",
                         source=where)
    src = np.array([index[s] for s, _, _ in edges], dtype=np.int64)
    dst = np.array([index[t] for _, t, _ in edges], dtype=np.int64)
    edge_data = [d for _, _, d in edges]
    edge_label = lambda k: f"edge #{k + 1} ({edges[k][0]} -> {edges[k][1]})"
    length = values(edge_data, "length", edge_label)
    times = None
    if kw.get("weights", "auto") != "speed":
        attr = next((a for a in ("travel_time", "time_mean") if a in edge_attrs), None)
        times = values(edge_data, attr, edge_label, missing_ok=True) if attr else None
    return build_network(name or p.name.split(".")[0], node_ids, coords[0], coords[1], src, dst, length,
                         times, source_files=(where,), **kw)
