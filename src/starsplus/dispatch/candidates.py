"""Candidate vehicles for a request: a uniform grid over vehicle positions and the paper's pruning.

The grid is rebuilt every rebalancing interval at ``t_grid`` from the node each vehicle is
committed to then. A vehicle that was at ``loc`` at ``t_grid`` cannot reach the pickup before
``t_grid + |loc - o| / v_max`` (``v_max`` is the largest great-circle speed of any edge), so only
vehicles within the great-circle radius ``(latest_pickup - t_grid) * v_max`` (+ ``D_w`` when riders
walk) are looked at: the paper's great-circle bound, exact and safe even though vehicles move
between rebuilds. Survivors are then checked with the oracle's lower bound
``t_loc + tt(loc, o) <= latest_pickup`` *before* their state is brought up to date, so only the
vehicles that can really make it are updated and evaluated.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from starsplus._compile.cache import njit, njit_borrowing
from starsplus.dispatch.insertion import BOUND_SLACK_S
from starsplus.model.fleet import K_ROAM, advance
from starsplus.model.layouts import I64, ST_BOUND, ST_GRID, ST_RADIUS, ST_UPDATED
from starsplus.oracle.query import tt


class Grid(NamedTuple):
    """Vehicles bucketed by grid cell (built by :func:`build_grid` from :func:`grid_geometry`).

    ``start`` (int64, ``nx * ny + 1``) is a CSR index over the cells into ``items`` (int32, the
    vehicles sorted by cell); ``geom`` (float64, 5) is ``x0, y0, cell_m, nx, ny`` (metres, counts).
    """

    start: np.ndarray  # int64 (nx*ny + 1,) CSR over cells
    items: np.ndarray  # int32 (V,) vehicles sorted by cell
    geom: np.ndarray  # float64 (5,): x0, y0, cell_m, nx, ny


class Roads(NamedTuple):
    """What the candidate search reads of the network: the oracle and the nodes' coordinates."""

    time_to: object  # the travel times: the matrix or the cover cache's arrays (starsplus.oracle.query.tt)
    next_hop_to: object  # the next hops, from the same oracle (starsplus.oracle.query.next_hop)
    node_x: np.ndarray  # float64 (n,) metres
    node_y: np.ndarray  # float64 (n,) metres


class Reach(NamedTuple):
    """How far the candidate search looks (the same for every request of an interval)."""

    prune: bool  # the grid and the great-circle radius (dispatch.pruning); else every vehicle
    t_grid: float  # s, when the grid was built (vehicles were at their cell then)
    vmax: float  # m/s, the largest great-circle speed of any edge
    walk_m: float  # D_w, which widens the radius for meeting points


def grid_geometry(node_x: np.ndarray, node_y: np.ndarray, cell_m: float) -> np.ndarray:
    """Cell layout covering the network's bounding box (metres)."""
    x0, y0 = float(node_x.min()), float(node_y.min())
    nx = int((node_x.max() - x0) // cell_m) + 1
    ny = int((node_y.max() - y0) // cell_m) + 1
    return np.array([x0, y0, cell_m, nx, ny], dtype=np.float64)


@njit(cache=True)
def build_grid(node_x, node_y, loc, geom):
    """Bucket vehicles by the cell of their ``loc`` (counting sort, O(V))."""
    x0, y0, cell = geom[0], geom[1], geom[2]
    nx, ny = int(geom[3]), int(geom[4])
    nv = loc.shape[0]
    cell_of = np.empty(nv, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for v in range(nv):
        cx = int((node_x[loc[v]] - x0) / cell)
        cy = int((node_y[loc[v]] - y0) / cell)
        c = min(max(cy, 0), ny - 1) * nx + min(max(cx, 0), nx - 1)
        cell_of[v] = c
        start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(nv, dtype=np.int32)
    for v in range(nv):
        c = cell_of[v]
        items[fill[c]] = v
        fill[c] += 1
    return start, items


@njit(cache=True, inline="always")
def _reachable(f, roads, points, v, o, t_now, latest_p, ox, oy, r2, prune, reach_o):
    """0: pruned by the great-circle radius; 1: pruned by the oracle bound; 2: a candidate.

    ``reach_o`` (s): the longest drive from a point of ``M_o`` to ``o``; by the triangle inequality
    no point of ``M_o`` is nearer to the vehicle than ``tt(loc, o) - reach_o``, so one lookup
    prunes most of the vehicles the loop over ``M_o`` would (and only those).
    """
    active, loc, t_loc, n_stops, s_kind = f.active, f.loc, f.t_loc, f.n_stops, f.s_kind
    time_to, node_x, node_y = roads.time_to, roads.node_x, roads.node_y
    mp_indptr, mp_nodes = points.indptr, points.nodes
    if active[v] == 0:
        return 0
    lv = loc[v]
    if prune:
        dx = node_x[lv] - ox
        dy = node_y[lv] - oy
        if dx * dx + dy * dy > r2:
            return 0
    idle = n_stops[v] == 0 or s_kind[v, 0] == K_ROAM
    t_start = max(t_loc[v], t_now) if idle else t_loc[v]
    if t_start + tt(time_to, lv, o) - reach_o > latest_p + BOUND_SLACK_S:
        return 1
    for k in range(mp_indptr[o], mp_indptr[o + 1]):
        if t_start + tt(time_to, lv, mp_nodes[k]) <= latest_p:
            return 2
    return 1  # lower bound: even driving straight to any pickup point is too late


@njit_borrowing(cache=True)
def vehicles_in_reach(f, rq, roads, grid, points, reach, o, t_now, latest_p, out, stats):
    """Vehicles that may reach a pickup point of ``o`` by ``latest_p``, brought up to ``t_now``.

    The grid and the great-circle radius first (``reach``), then the oracle's bound on the
    nearest point of ``M_o``; the survivors are brought up to ``t_now`` (:func:`advance`).

    Parameters
    ----------
    f : Fleet
    rq : RequestState
    roads : Roads
        The oracle and the nodes' coordinates.
    grid : Grid
        The vehicles by grid cell, as they were at ``reach.t_grid``.
    points : Points
        The meeting-point sets (``points.dist`` is not read).
    reach : Reach
        Pruning on or off, the grid's time, ``v_max`` and ``D_w`` (which widens the radius: the
        rider walks towards the vehicle).
    o : int
        The request's origin node.
    t_now : float, s
        Decision time.
    latest_p : float, s
        Latest boarding time.
    out : int array (V,)
        Receives the candidates.
    stats : int64 array
        Counters (``ST_*``), added to.

    Returns
    -------
    int
        The number of candidates written to ``out``.
    """
    time_to, next_hop_to, node_x, node_y = roads
    g_start, g_items, geom = grid
    mp_indptr, mp_nodes = points.indptr, points.nodes
    prune, t_grid, vmax, walk_m = reach
    ox = node_x[o]
    oy = node_y[o]
    radius = max(latest_p - t_grid, 0.0) * vmax + walk_m
    r2 = radius * radius
    n_stops, t_loc = f.n_stops, f.t_loc
    reach_o = 0.0
    for k in range(mp_indptr[o], mp_indptr[o + 1]):
        x = tt(time_to, mp_nodes[k], o)
        if x > reach_o:
            reach_o = x
    cnt = 0
    if prune:
        x0, y0, cell = geom[0], geom[1], geom[2]
        nx, ny = int(geom[3]), int(geom[4])
        cx0 = max(int((ox - radius - x0) / cell), 0)
        cx1 = min(int((ox + radius - x0) / cell), nx - 1)
        cy0 = max(int((oy - radius - y0) / cell), 0)
        cy1 = min(int((oy + radius - y0) / cell), ny - 1)
        for cy in range(cy0, cy1 + 1):
            for k in range(g_start[cy * nx + cx0], g_start[cy * nx + cx1 + 1]):
                out[cnt] = g_items[k]
                cnt += 1
    else:
        for v in range(f.loc.shape[0]):
            out[v] = v
        cnt = f.loc.shape[0]
    stats[ST_GRID] += cnt
    kept = 0
    n_radius = 0
    for k in range(cnt):
        v = out[k]
        res = _reachable(f, roads, points, v, o, t_now, latest_p, ox, oy, r2, prune, reach_o)
        if res == 0:
            continue
        n_radius += 1
        if res == 1:
            continue
        out[kept] = v
        kept += 1
    stats[ST_RADIUS] += n_radius
    stats[ST_BOUND] += kept
    for k in range(kept):
        v = out[k]
        if n_stops[v] > 0 and t_loc[v] <= t_now:
            advance(f, rq, time_to, next_hop_to, I64(v), t_now)  # only when something happened since
            stats[ST_UPDATED] += 1
    return kept
