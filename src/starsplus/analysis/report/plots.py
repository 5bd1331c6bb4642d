"""The report's charts (matplotlib, PNG): each takes one run or several, drawn side by side or overlaid.

One function per figure; each returns a :class:`matplotlib.figure.Figure` (the caller saves and
closes it). With several runs the same chart overlays them (distributions, time series) or puts
them next to each other (bars), so ``starsplus report`` and ``starsplus compare`` share every
figure.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from starsplus.analysis.report import series as S
from starsplus.geo import METRES_PER_MILE
from starsplus.rundir.read import RunDir

STATE_COLOURS = {"For-hire": "#4C72B0", "For-share": "#55A868", "Transition-hold": "#DD8452", "offline": "#8C8C8C"}
RUN_COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _hours(t: np.ndarray, run: RunDir | None = None, first: RunDir | None = None) -> np.ndarray:
    """Hours since the first run's start: runs that start later are shifted, so clock times line up."""
    shift = 0.0
    if run is not None and first is not None and run.start and first.start:
        shift = (run.start - first.start).total_seconds()
    return (np.asarray(t, dtype=np.float64) + shift) / 3600.0


def label(run: RunDir) -> str:
    """A run's label, safe for matplotlib legends (``_``-prefixed labels are hidden, ``$`` starts maths)."""
    return " " + run.label.replace("$", r"\$") if run.label.startswith("_") else run.label.replace("$", r"\$")


def _clock_label(run: RunDir) -> str:
    start = run.start
    return f"hours since {start:%Y-%m-%d %H:%M}" if start else "hours since the start"


def distributions(runs: list[RunDir]) -> Figure:
    """Histograms of wait, in-vehicle delay, total delay (s) and walks (m) of served requests."""
    panels = [("wait_s", "wait (s)"), ("extra_s", "in-vehicle delay (s)"), ("total_delay_s", "total delay (s)"),
              ("walk", "walk, pickup + dropoff (m)")]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), dpi=100)
    for ax, (col, title) in zip(axes.ravel(), panels):
        values = []
        for run in runs:
            served = run.requests[run.requests["status"] == "served"]
            v = (served["walk_pickup_m"] + served["walk_dropoff_m"]) if col == "walk" else served[col]
            values.append(v.to_numpy(np.float64))
        finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
        hi = float(np.percentile(finite, 99.9)) if finite.size else 1.0
        bins = np.linspace(0.0, max(hi, 1.0), 41)
        for i, (run, v) in enumerate(zip(runs, values)):
            if v.size:
                ax.hist(v, bins=bins, histtype="step" if len(runs) > 1 else "stepfilled", lw=1.6,
                        color=RUN_COLOURS[i % len(RUN_COLOURS)], alpha=1.0 if len(runs) > 1 else 0.75,
                        label=f"{label(run)} (mean {np.nanmean(v):.0f})")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("requests")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def requests_over_time(runs: list[RunDir], step_s: float = 900.0) -> Figure:
    """Served and rejected requests per period of request time (and the service rate with several runs)."""
    fig, ax = plt.subplots(figsize=(10, 3.6), dpi=100)
    if len(runs) == 1:
        per = S.requests_per_period(runs[0].requests, runs[0].horizon_s, step_s)
        x = _hours(per["time_s"])
        w = step_s / 3600.0
        ax.bar(x, per["served"], width=w, align="edge", color="#55A868", label="served")
        ax.bar(x, per["rejected"], width=w, align="edge", bottom=per["served"], color="#C44E52", label="rejected")
        ax.set_ylabel(f"requests per {step_s / 60:.0f} min")
    else:
        for i, run in enumerate(runs):
            per = S.requests_per_period(run.requests, run.horizon_s, step_s)
            ax.step(_hours(per["time_s"], run, runs[0]), per["service_rate_pct"], where="post", lw=1.5,
                    color=RUN_COLOURS[i % len(RUN_COLOURS)], label=label(run))
        ax.set_ylabel(f"service rate per {step_s / 60:.0f} min (%)")
    ax.set_xlabel(_clock_label(runs[0]))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def fleet_states(runs: list[RunDir], step_s: float = 300.0) -> Figure:
    """Vehicles in each state over time: stacked for one run, one panel per run otherwise."""
    fig, axes = plt.subplots(len(runs), 1, figsize=(10, 2.8 * len(runs) + 0.6), dpi=100, squeeze=False,
                             sharex=True)
    for ax, run in zip(axes[:, 0], runs):
        iv = S.state_intervals(run.stops, run.horizon_s)
        states = S.fleet_states(iv, S.sample_times(run.horizon_s, step_s))
        labels = [f"{s} (mean {states[s].mean():,.1f})" for s in S.STATES]
        ax.stackplot(_hours(states["time_s"], run, runs[0]), *[states[s] for s in S.STATES], labels=labels,
                     colors=[STATE_COLOURS[s] for s in S.STATES], alpha=0.9)
        ax.set_ylabel("vehicles")
        ax.set_title(label(run), fontsize=10)
        ax.set_ylim(0, max(len(run.vehicles), 1))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right", ncol=4)
    axes[-1, 0].set_xlabel(_clock_label(runs[0]))
    fig.tight_layout()
    return fig


def occupancy(runs: list[RunDir], step_s: float = 300.0) -> Figure:
    """Riders on board per vehicle, and per carrying vehicle (For-share), over time."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), dpi=100)
    for i, run in enumerate(runs):
        iv = S.state_intervals(run.stops, run.horizon_s)
        times = S.sample_times(run.horizon_s, step_s)
        riders = S.riders_on_board(iv, times)
        carrying = S.vehicles_carrying(iv, times)  # For-share, and holding with riders on board
        c = RUN_COLOURS[i % len(RUN_COLOURS)]
        x = _hours(times, run, runs[0])
        axes[0].plot(x, riders / max(len(run.vehicles), 1), color=c, lw=1.4, label=label(run))
        with np.errstate(invalid="ignore", divide="ignore"):
            axes[1].plot(x, np.where(carrying > 0, riders / carrying, np.nan), color=c, lw=1.4, label=label(run))
    axes[0].set_ylabel("riders on board per vehicle")
    axes[1].set_ylabel("riders per carrying vehicle")
    for ax in axes:
        ax.set_xlabel(_clock_label(runs[0]))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def vmt_split(runs: list[RunDir]) -> Figure:
    """Miles per vehicle, split into occupied, empty (to pickups, roaming) and rebalancing."""
    fig, ax = plt.subplots(figsize=(max(4.5, 1.6 * len(runs) + 2.5), 3.6), dpi=100)
    x = np.arange(len(runs))
    parts: dict[str, list[float]] = {"occupied": [], "empty": [], "rebalancing": []}
    for run in runs:
        v = run.vehicles
        k = max(len(v), 1) * METRES_PER_MILE
        rebalance = float(v["distance_rebalance_m"].sum()) / k
        parts["occupied"].append(float(v["distance_occupied_m"].sum()) / k)
        parts["empty"].append(float(v["distance_empty_m"].sum()) / k - rebalance)
        parts["rebalancing"].append(rebalance)
    bottom = np.zeros(len(runs))
    for name, colour in zip(parts, ("#55A868", "#4C72B0", "#8172B3")):
        vals = np.asarray(parts[name])
        ax.bar(x, vals, bottom=bottom, color=colour, label=name, width=0.6)
        bottom += vals
    for xi, total in zip(x, bottom):
        ax.text(float(xi), total, f"{total:.1f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, [label(r) for r in runs], fontsize=8, rotation=15 if len(runs) > 2 else 0)
    ax.set_ylabel("miles per vehicle")
    ax.set_ylim(0, max(bottom.max() * 1.15, 1.0))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig
