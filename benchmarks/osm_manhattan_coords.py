"""Give the OSMnx Manhattan graph (``network/manhattan_osm_4426``, no coordinates) lon/lat.

The GraphML has 4,426 OSM node ids and 9,626 edges with one value each, the length in metres
(key ``d1``, no ``<key>`` declarations), and no node coordinates, so neither our GraphML loader
nor a demand given by lon/lat can use it as it is. Two other files pin its nodes down:

* ``network/manhattan_fimdp_subset`` (an OSMnx graph with lat/lon) shares 991 of its node ids:
  the seeds, placed exactly;
* the Wallar Manhattan graph (``network/manhattan_wallar``, 4,091 points) is an OSM extract too:
  the FiMDP nodes lie a median 1.1 m from a Wallar point.

The seeds are matched to their Wallar points (within 5 m); then, repeatedly, an unmatched OSM node
next to matched ones takes the one unused Wallar neighbour of their Wallar points whose distance
agrees with every OSM edge length (4 m or 4 %), when that is unambiguous. Nodes left (OSM nodes
that the Wallar simplification merged away) are placed by stress majorisation on the shortest-path
lengths (within 250 m, and every edge) with the placed nodes fixed, and take a free Wallar point within 8 m when
every edge length agrees. Seeds keep their own FiMDP position. ``--holdout-north LAT`` keeps the seeds north of LAT out and reports how
far their reconstructed positions are from the true ones (the validation).

Usage::

    python benchmarks/osm_manhattan_coords.py [--data DIR] [--out FILE.graphml.gz] [--holdout-north 40.795]

Writes a GraphML with ``lat``, ``lon`` (nodes) and ``length`` (edges, the file's own) declared,
which ``network.format = "graphml"`` reads.
"""

from __future__ import annotations

import argparse
import gzip
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

LAT0, LON0, R = 40.78, -73.97, 6371008.8
LIMIT_M = 250.0  # stress layout: pairs within this shortest-path length (m), and every edge
K = np.pi / 180


def to_xy(lat, lon):
    """Local equirectangular metres around (LAT0, LON0): < 0.1 % error over Manhattan."""
    return np.c_[(np.asarray(lon) - LON0) * np.cos(LAT0 * K) * R * K, (np.asarray(lat) - LAT0) * R * K]


def to_lonlat(p):
    return p[:, 0] / (np.cos(LAT0 * K) * R * K) + LON0, p[:, 1] / (R * K) + LAT0


def parse(path):
    keys, nodes, edges = {}, {}, []
    for _, el in ET.iterparse(gzip.open(path, "rb")):
        tag = el.tag.rsplit("}", 1)[-1]
        if tag == "key":
            keys[el.get("id")] = el.get("attr.name")
        elif tag in ("node", "edge"):
            d = {keys.get(x.get("key"), x.get("key")): x.text for x in el}
            if tag == "node":
                nodes[el.get("id")] = d
            else:
                edges.append((el.get("source"), el.get("target"), d))
    return nodes, edges


@njit(cache=False)
def _stress(x, fixed, ptr, nbr, dist, iters):
    """Localised stress majorisation (weights 1/d^2), Gauss-Seidel, fixed nodes kept."""
    for _ in range(iters):
        for i in range(x.shape[0]):
            if fixed[i]:
                continue
            sx = sy = sw = 0.0
            for k in range(ptr[i], ptr[i + 1]):
                j, d = nbr[k], dist[k]
                w = 1.0 / (d * d)
                ex, ey = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
                r = max((ex * ex + ey * ey) ** 0.5, 1e-6)
                sx += w * (x[j, 0] + d * ex / r)
                sy += w * (x[j, 1] + d * ey / r)
                sw += w
            x[i, 0], x[i, 1] = sx / sw, sy / sw
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--out", default="/tmp/manhattan_osm_4426_lonlat.graphml.gz")
    ap.add_argument("--holdout-north", type=float, default=None, help="validation: seeds north of this latitude left out")
    a = ap.parse_args()
    data = Path(a.data)
    nodes, edges = parse(data / "network/manhattan_osm_4426/manhattan.graphml.gz")
    ids = list(nodes)
    ix = {s: i for i, s in enumerate(ids)}
    n = len(ids)
    oadj: dict[int, dict[int, float]] = defaultdict(dict)  # undirected, shortest of both directions
    for s, t, d in edges:
        u, v, length = ix[s], ix[t], float(d["d1"])
        for p, q in ((u, v), (v, u)):
            oadj[p][q] = min(length, oadj[p].get(q, np.inf))
    fn, _ = parse(data / "network/manhattan_fimdp_subset/NYC.graphml.gz")
    seeds = np.array([ix[k] for k in fn if k in ix])
    seed_xy = to_xy([float(fn[ids[i]]["lat"]) for i in seeds], [float(fn[ids[i]]["lon"]) for i in seeds])
    pts = pd.read_csv(data / "network/manhattan_wallar/points.csv.gz", header=None, names=["id", "lat", "lng"])
    wxy = to_xy(pts["lat"].to_numpy(), pts["lng"].to_numpy())
    wid = {v: i for i, v in enumerate(pts["id"].to_numpy())}
    wadj: dict[int, dict[int, float]] = defaultdict(dict)
    wedges = pd.read_csv(data / "network/manhattan_wallar/edges.csv.gz", header=None, names=["e", "s", "t"])
    for s, t in zip(wedges["s"].to_numpy(), wedges["t"].to_numpy()):
        p, q = wid[s], wid[t]
        wadj[p][q] = wadj[q][p] = float(np.hypot(*(wxy[p] - wxy[q])))

    use = np.ones(len(seeds), bool)
    if a.holdout_north is not None:
        use = to_lonlat(seed_xy)[1] < a.holdout_north
    dist, near = cKDTree(wxy).query(seed_xy)
    match: dict[int, int] = {}
    for k in np.flatnonzero(use & (dist < 5)):
        if int(near[k]) not in match.values():
            match[int(seeds[k])] = int(near[k])
    used = set(match.values())
    print(f"seeds: {int(use.sum())} shared with FiMDP, {len(match)} on a Wallar point")

    def tol(length):
        return max(4.0, 0.04 * length)

    def reach(w0: int, length: float) -> dict[int, float]:
        """Wallar points up to 3 edges from ``w0`` by paths that run straight on (the Wallar
        extract keeps some nodes that the OSMnx simplification merged into longer edges)."""
        out, frontier = {}, {w0: 0.0}
        for _ in range(3):
            nxt = {}
            for p, acc in frontier.items():
                for q, lw in wadj[p].items():
                    total = acc + lw
                    straight = np.hypot(*(wxy[q] - wxy[w0]))
                    if q != w0 and total <= length + tol(length) and straight >= 0.9 * total and q not in out:
                        nxt[q] = total
            out.update(nxt)
            frontier = {q: t for q, t in nxt.items() if q in used or True}
        return out

    def propagate() -> None:
        changed = True
        while changed:
            changed = False
            for v in range(n):
                if v in match:
                    continue
                ms = [u for u in oadj[v] if u in match]
                cands: set[int] | None = None
                for u in ms:
                    c = {x for x, lw in reach(match[u], oadj[v][u]).items()
                         if abs(lw - oadj[v][u]) <= tol(oadj[v][u]) and x not in used}
                    cands = c if cands is None else cands & c
                if cands is not None and len(cands) == 1:
                    x = cands.pop()
                    match[v] = x
                    used.add(x)
                    changed = True

    # local shortest-path lengths for the stress layout of the nodes left
    rows = [(u, v, length) for u in oadj for v, length in oadj[u].items()]
    g = coo_matrix(([r[2] for r in rows], ([r[0] for r in rows], [r[1] for r in rows])), shape=(n, n)).tocsr()
    sp = dijkstra(g, directed=False, limit=LIMIT_M)
    direct = g.toarray() > 0  # every edge counts, even one longer than the limit
    sp[direct & ~np.isfinite(sp)] = g.toarray()[direct & ~np.isfinite(sp)]
    ii, jj = np.nonzero(np.isfinite(sp) & (sp > 0))
    ptr = np.searchsorted(ii, np.arange(n + 1)).astype(np.int64)
    nbr, sd = jj.astype(np.int64), sp[ii, jj]
    x = np.zeros((n, 2))
    for it in range(4):
        propagate()
        fixed = np.zeros(n, bool)
        for v, wp in match.items():
            fixed[v] = True
            x[v] = wxy[wp]
        fixed[seeds[use]] = True  # seeds away from any Wallar point keep their own position
        x[seeds[use]] = seed_xy[use]
        placed = fixed.copy()  # start the others at the mean of their placed graph neighbours, outwards
        rng = np.random.default_rng(it)
        while not placed.all():
            front = [v for v in np.flatnonzero(~placed) if any(placed[u] for u in oadj[v])]
            if not front:
                break
            for v in front:
                x[v] = np.mean([x[u] for u in oadj[v] if placed[u]], axis=0) + rng.normal(0, 10, 2)
            placed[front] = True
        x = _stress(x, fixed, ptr, nbr, sd, 500)
        free = [int(w) for w in range(len(wxy)) if w not in used]
        d, k = cKDTree(wxy[free]).query(x)
        added = 0
        for v in np.flatnonzero(~fixed):
            cand = free[k[v]]
            ok = d[v] < 8 and cand not in used and all(
                abs(np.hypot(*(wxy[cand] - x[u])) - oadj[v][u]) <= tol(oadj[v][u]) for u in oadj[v] if fixed[u])
            if ok:
                match[int(v)] = cand
                used.add(cand)
                added += 1
        print(f"round {it}: {len(match)} of {n} nodes on a Wallar point, {added} more by position")
        if not added:
            break
    for v, wp in match.items():
        x[v] = wxy[wp]
    x[seeds[use]] = seed_xy[use]
    ratio = np.array([np.hypot(*(x[u] - x[v])) / length for u in oadj for v, length in oadj[u].items() if u < v])
    print(f"straight line / OSM length over {ratio.size} edges: p1 {np.percentile(ratio, 1):.3f} "
          f"median {np.median(ratio):.3f} p99 {np.percentile(ratio, 99):.3f}, > 1.05: {(ratio > 1.05).sum()}")
    if a.holdout_north is not None:
        err = np.hypot(*(x[seeds[~use]] - seed_xy[~use]).T)
        print(f"held-out seeds (north of {a.holdout_north}): {err.size}, position error median {np.median(err):.1f} m, "
              f"p95 {np.percentile(err, 95):.1f} m, max {err.max():.1f} m")
    else:
        err = np.hypot(*(x[seeds] - seed_xy).T)
        print(f"seeds: position error median {np.median(err):.1f} m, max {err.max():.1f} m (Wallar point vs FiMDP)")
    lon, lat = to_lonlat(x)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<graphml xmlns="http://graphml.graphdrawing.org/xmlns">',
        '<key id="lat" for="node" attr.name="lat" attr.type="double"/>',
        '<key id="lon" for="node" attr.name="lon" attr.type="double"/>',
        '<key id="length" for="edge" attr.name="length" attr.type="double"/>',
        '<graph edgedefault="directed">',
    ]
    out += [f'<node id="{s}"><data key="lat">{lat[i]:.7f}</data><data key="lon">{lon[i]:.7f}</data></node>'
            for i, s in enumerate(ids)]
    out += [f'<edge source="{s}" target="{t}"><data key="length">{d["d1"]}</data></edge>' for s, t, d in edges]
    out += ["</graph>", "</graphml>"]
    with gzip.open(a.out, "wt") as fh:
        fh.write("\n".join(out) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
