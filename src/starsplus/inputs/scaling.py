"""Demand scaling: approximate a busier day by resampling real trips (deterministic by seed).

The real Sunday in the shared data is a light day (110,784 trips; the paper's Thursday had
391,284). ``scale_demand(req, 3.5)`` keeps every trip ``floor(3.5) = 3`` times and a fourth copy
of half of them (drawn at random), each copy shifted in time by a uniform jitter of
``± jitter_s`` seconds (clipped to the window), with the same origin and destination. The copy
``c`` of request ``id`` gets the id ``id * 16 + c``, so ids stay unique and traceable.
A factor below 1 keeps a random subset.
"""

from __future__ import annotations

import numpy as np

from starsplus.errors import StarsError
from starsplus.types import Requests

MAX_FACTOR = 16


def scale_demand(req: Requests, factor: float, *, seed: int = 0, jitter_s: float = 300.0) -> Requests:
    """Resample ``req`` to about ``factor`` times as many requests (see the module docstring)."""
    if not 0 < factor <= MAX_FACTOR:
        raise StarsError(f"must be in (0, {MAX_FACTOR}] (got {factor})", source="demand.scale")
    if factor == 1:
        return req
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CA1E]))
    n = len(req)
    whole, frac = int(np.floor(factor)), factor - np.floor(factor)
    copies = np.full(n, whole, dtype=np.int64) + (rng.random(n) < frac)
    src = np.repeat(np.arange(n), copies)
    copy_no = np.arange(src.size) - np.repeat(np.cumsum(copies) - copies, copies)
    t = req.request_time_s[src] + np.where(copy_no > 0, rng.uniform(-jitter_s, jitter_s, src.size), 0.0)
    t = np.clip(t, 0.0, float(req.request_time_s.max()) if n else 0.0)
    order = np.lexsort((copy_no, src, t))
    src, copy_no, t = src[order], copy_no[order], t[order]
    cleaning = dict(req.cleaning, scale_factor=factor, scaled_from=n, kept=int(src.size))
    return Requests(
        request_id=req.request_id[src] * MAX_FACTOR + copy_no, request_time_s=t, origin=req.origin[src],
        destination=req.destination[src], passengers=req.passengers[src],
        origin_snap_m=None if req.origin_snap_m is None else req.origin_snap_m[src],
        destination_snap_m=None if req.destination_snap_m is None else req.destination_snap_m[src],
        cleaning=cleaning, source_files=req.source_files, start_datetime=req.start_datetime,
    )
