"""Demand scaling: a plausible busier day made from the real trips (deterministic by seed).

The real Sunday in the shared data is a light day (110,784 trips; the paper's Thursday had
391,284). ``scale_demand(req, 3.5)`` keeps every trip, makes two copies of each and a third copy of
half of them (drawn at random): ``floor(factor)`` trips per original, one more with probability
``factor - floor(factor)``. The original keeps its time, origin and
destination; each copy is a trip of its own:

* ``method = "displace"`` (the default): its origin is a node drawn uniformly among the nodes within
  ``radius_m`` metres (straight line, on the network's local projection) of the original's origin,
  and its destination likewise around the original's destination, so the busier day keeps the
  day's spatial pattern without twins. A copy never keeps both ends of its original unless no other
  node is that close. Its time is the original's plus a uniform jitter of ``± jitter_s`` seconds,
  wrapped into the demand's day ``[0, window_s)``, by default the whole hours the request times
  span (:func:`starsplus.types.day_span_s`), not clipped (clipping piled copies up at
  t = 0 and at the window's end).
* ``method = "clone"`` (what starsplus did before): the copy keeps the original's origin and
  destination and only its time moves (clipped to the window). With the real Sunday at 3.5x, every
  scaled request then has a twin with the same origin and destination within 300 s (1.4 % on the
  real day): a vehicle already headed there takes the twin at no added driving, so service and
  occupancy are inflated. Kept as a named option to reproduce earlier figures.

The copy ``c`` of request ``id`` gets the id ``id * 16 + c``, so ids stay unique and traceable. A
factor below 1 keeps a random subset. :func:`same_od_share` measures the twins, and the pipeline
reports it in ``run.json`` (``demand.cleaning.same_od_within_300s_pct``).
"""

from __future__ import annotations

import numpy as np

from starsplus.errors import StarsError
from starsplus.types import Network, Requests, day_span_s

MAX_FACTOR = 16
METHODS = ("displace", "clone")


def _neighbour_draw(net: Network, nodes: np.ndarray, radius_m: float, rng: np.random.Generator) -> np.ndarray:
    """For each node of ``nodes``, a node drawn uniformly among the others within ``radius_m`` metres.

    A node with no other node that close keeps itself.
    """
    x, y = net.projected()
    # here, not at the top: scipy.spatial adds 0.3 s to every run's start
    from scipy.spatial import cKDTree

    tree = cKDTree(np.column_stack([x, y]))
    uniq, inverse = np.unique(nodes, return_inverse=True)
    near = tree.query_ball_point(np.column_stack([x[uniq], y[uniq]]), r=radius_m)
    out = np.empty(nodes.size, dtype=nodes.dtype)
    u = rng.random(nodes.size)  # one draw per copy, in the copies' order: reproducible
    by_node = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[by_node], np.arange(uniq.size + 1))
    for k, (node, cand) in enumerate(zip(uniq, near)):
        rows = by_node[bounds[k]:bounds[k + 1]]
        others = np.sort(np.asarray([c for c in cand if c != node], dtype=np.int64))
        if others.size == 0:
            out[rows] = node
        else:
            out[rows] = others[np.minimum((u[rows] * others.size).astype(np.int64), others.size - 1)]
    return out


def scale_demand(req: Requests, factor: float, *, seed: int = 0, jitter_s: float = 300.0,
                 method: str = "displace", radius_m: float = 400.0, net: Network | None = None,
                 window_s: float | None = None) -> Requests:
    """Resample ``req`` to about ``factor`` times as many requests (see the module docstring).

    Parameters
    ----------
    req : Requests
        The real requests, sorted by time.
    factor : float
        How many times as many requests, in (0, 16].
    seed : int
        The seed of every draw (which trips get an extra copy, times, ends).
    jitter_s : float
        Half-width of the copies' uniform time jitter, seconds.
    method : {"displace", "clone"}
        ``displace``: copies get their own ends near the original's; ``clone``: same ends.
    radius_m : float
        ``displace``: how far (metres, straight line) a copy's ends may be from the original's.
    net : Network, optional
        The network the nodes belong to (needed by ``displace``).
    window_s : float, optional
        The demand window's length (seconds); ``displace`` wraps times into ``[0, window_s)``.
        Default: the demand's period (:attr:`~starsplus.types.Requests.period_s`: the window, or
        the hours the input's own times cover, 24 h for the real Sunday whatever its jitter), else
        the whole hours the request times span (:func:`starsplus.types.day_span_s`).

    Returns
    -------
    Requests
        Sorted by time; ``cleaning`` gains ``scale_factor``, ``scaled_from``, ``kept`` and
        ``scale_method``.
    """
    if not 0 < factor <= MAX_FACTOR:
        raise StarsError(f"must be in (0, {MAX_FACTOR}] (got {factor})", source="demand.scale")
    if method not in METHODS:
        raise StarsError(f"must be one of {', '.join(METHODS)} (got {method!r})", source="demand.scale_method")
    if factor == 1:
        return req
    if method == "displace" and factor > 1 and net is None:
        raise StarsError("scaling by displacement needs the network", source="demand.scale_method")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CA1E]))
    n = len(req)
    whole, frac = int(np.floor(factor)), factor - np.floor(factor)
    copies = np.full(n, whole, dtype=np.int64) + (rng.random(n) < frac)
    src = np.repeat(np.arange(n), copies)
    copy_no = np.arange(src.size) - np.repeat(np.cumsum(copies) - copies, copies)
    shift = np.where(copy_no > 0, rng.uniform(-jitter_s, jitter_s, src.size), 0.0)
    t = req.request_time_s[src] + shift
    origin, destination = req.origin[src].copy(), req.destination[src].copy()
    last = float(req.request_time_s.max()) if n else 0.0
    if method == "clone":
        t = np.clip(t, 0.0, last)
    else:
        span = float(window_s or req.period_s or day_span_s(req.request_time_s))
        t = np.mod(t, span)
        moved = np.flatnonzero(copy_no > 0)
        if moved.size:
            assert net is not None
            sub = np.random.default_rng(np.random.SeedSequence([seed, 0xD15C]))
            origin[moved] = _neighbour_draw(net, origin[moved], radius_m, sub)
            destination[moved] = _neighbour_draw(net, destination[moved], radius_m, sub)
    order = np.lexsort((copy_no, src, t))
    src, copy_no, t = src[order], copy_no[order], t[order]
    origin, destination = origin[order], destination[order]
    cleaning = dict(req.cleaning, scale_factor=factor, scaled_from=n, kept=int(src.size), scale_method=method)
    return Requests(
        request_id=req.request_id[src] * MAX_FACTOR + copy_no, request_time_s=t, origin=origin,
        destination=destination, passengers=req.passengers[src],
        origin_snap_m=None if req.origin_snap_m is None else req.origin_snap_m[src],
        destination_snap_m=None if req.destination_snap_m is None else req.destination_snap_m[src],
        cleaning=cleaning, source_files=req.source_files, start_datetime=req.start_datetime,
        period_s=req.period_s,
    )


def same_od_share(req: Requests, within_s: float = 300.0) -> float:
    """Share of requests (%) with another request of the same origin and destination within ``within_s``.

    Parameters
    ----------
    req : Requests
        The requests.
    within_s : float
        The time window, seconds (either side).

    Returns
    -------
    float
        Percentage of requests that have such a twin (0 for no requests).
    """
    n = len(req)
    if n < 2:
        return 0.0
    order = np.lexsort((req.request_time_s, req.destination, req.origin))
    o, d, t = req.origin[order], req.destination[order], req.request_time_s[order]
    close = (o[1:] == o[:-1]) & (d[1:] == d[:-1]) & (t[1:] - t[:-1] <= within_s)
    twin = np.zeros(n, dtype=bool)
    twin[1:] |= close
    twin[:-1] |= close
    return float(100.0 * twin.mean())
