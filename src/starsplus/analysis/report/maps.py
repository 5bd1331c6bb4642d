"""The report's maps (matplotlib on the run's own street network, so no basemap or internet is needed).

Coordinates are longitude / latitude (degrees) drawn with the local aspect ``1 / cos(latitude)``
so that distances look right. Each function draws one panel per run.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from starsplus.analysis.report.plots import label
from starsplus.rundir.read import RunDir


def _panels(runs: list[RunDir], kinds: int = 2, height: float = 5.6) -> tuple[Figure, np.ndarray]:
    """Axes ``[kind, run]``: one run's panels side by side, several runs' in one column each."""
    if len(runs) == 1:
        fig, axes = plt.subplots(1, kinds, figsize=(4.9 * kinds, height), dpi=100, squeeze=False)
        return fig, axes.T
    cols = len(runs)
    fig, axes = plt.subplots(kinds, cols, figsize=(min(4.9 * cols, 16), height * kinds), dpi=100, squeeze=False)
    return fig, axes


def _streets(ax, run: RunDir) -> None:
    """The street network in light grey, framed on where the requests are (a city-scale network
    with demand in one borough is shown around that borough)."""
    seg = run.street_segments()
    seg = seg[np.isfinite(seg).all(axis=(1, 2))]
    lo, hi = _extent(run)
    if lo is None and seg.size:
        lo, hi = seg.reshape(-1, 2).min(axis=0), seg.reshape(-1, 2).max(axis=0)
    if lo is not None:
        pad = 0.04 * np.maximum(hi - lo, 1e-3)
        lo, hi = lo - pad, hi + pad
        near = ((seg >= lo) & (seg <= hi)).all(axis=2).any(axis=1)  # a segment with an end in the frame
        ax.add_collection(LineCollection(seg[near], colors="#BBBBBB", linewidths=0.3, zorder=1))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect(1.0 / np.cos(np.radians(0.5 * (lo[1] + hi[1]))))
    ax.set_xticks([])
    ax.set_yticks([])


def _extent(run: RunDir) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The box (lon, lat) of the requests' origins and destinations, or (None, None)."""
    rq = run.requests
    lon, lat = run.lonlat(np.r_[rq["origin_node"].to_numpy(np.float64), rq["destination_node"].to_numpy(np.float64)])
    ok = np.isfinite(lon) & np.isfinite(lat)
    if not ok.any():
        return None, None
    return np.array([lon[ok].min(), lat[ok].min()]), np.array([lon[ok].max(), lat[ok].max()])


def _gridsize(run: RunDir) -> int:
    return 45 if len(run.nodes) < 20_000 else 70


def pickups_and_rejections(runs: list[RunDir]) -> Figure:
    """Top: pickup density (served requests per hexagon, log scale). Bottom: where requests were rejected."""
    fig, axes = _panels(runs)
    for k, run in enumerate(runs):
        rq = run.requests
        served = rq[rq["status"] == "served"]
        ax = axes[0, k]
        _streets(ax, run)
        lon, lat = run.lonlat(served["pickup_node"].to_numpy(np.float64))
        ok = np.isfinite(lon)
        if ok.any():
            hb = ax.hexbin(lon[ok], lat[ok], gridsize=_gridsize(run), bins="log", mincnt=1, cmap="viridis",
                           alpha=0.85, zorder=2, extent=(*ax.get_xlim(), *ax.get_ylim()))
            fig.colorbar(hb, ax=ax, shrink=0.7, label="pickups")
        ax.set_title(f"{label(run)}: {len(served):,} pickups", fontsize=9)
        ax = axes[1, k]
        _streets(ax, run)
        rej = rq[rq["status"] != "served"]
        lon, lat = run.lonlat(rej["origin_node"].to_numpy(np.float64))
        reasons = rej["reject_reason"].fillna("unknown").to_numpy(object)
        for i, reason in enumerate(sorted(set(reasons))):
            sel = reasons == reason
            ax.scatter(lon[sel], lat[sel], s=3, alpha=0.5, zorder=2, label=f"{reason} ({int(sel.sum()):,})",
                       color=plt.cm.tab10(3 + i))
        ax.set_title(f"{label(run)}: {len(rej):,} rejected (origins)", fontsize=9)
        if len(rej):
            ax.legend(fontsize=7, markerscale=3, loc="upper left")
    fig.tight_layout()
    return fig


def walks(runs: list[RunDir]) -> Figure:
    """RPMP: the mean walk to the pickup point by origin, and from the dropoff point by destination (m)."""
    fig, axes = _panels(runs)
    specs = (("origin_node", "walk_pickup_m", "walk to the pickup, by origin"),
             ("destination_node", "walk_dropoff_m", "walk from the dropoff, by destination"))
    for k, run in enumerate(runs):
        served = run.requests[run.requests["status"] == "served"]
        for row, (node_col, walk_col, title) in enumerate(specs):
            lon, lat = run.lonlat(served[node_col].to_numpy(np.float64))
            w = served[walk_col].to_numpy(np.float64)
            ok = np.isfinite(lon) & np.isfinite(w)
            ax = axes[row, k]
            _streets(ax, run)
            if ok.any():
                hb = ax.hexbin(lon[ok], lat[ok], C=w[ok], reduce_C_function=np.mean, gridsize=_gridsize(run),
                               mincnt=1, cmap="magma_r", alpha=0.85, zorder=2,
                               extent=(*ax.get_xlim(), *ax.get_ylim()))
                fig.colorbar(hb, ax=ax, shrink=0.7, label="mean walk (m)")
            share = 100.0 * float((w[ok] > 0).mean()) if ok.any() else 0.0
            ax.set_title(f"{label(run)}: {title}\n(mean {np.nanmean(w) if w.size else 0:.0f} m; {share:.0f} % walk)",
                         fontsize=9)
    fig.tight_layout()
    return fig
