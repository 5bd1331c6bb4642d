"""The paper report's figures: one metric per row of a paper table, ours (the seeds' mean, a bar from
their least to their largest value) beside the paper's (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only
import matplotlib.pyplot as plt

from starsplus.analysis.paper.sections import mode_of
from starsplus.diskcache import write_atomic


def _end(r: dict[str, Any], column: str, which: str, default: float) -> float:
    """The seeds' least (``which = "min"``) or largest value of ``column``, ``default`` for one seed."""
    value = r.get(f"{column} {which}")
    return default if value is None else float(value)


def beside(rows: list[dict[str, Any]], label_key: str, names: dict[str, str], column: str, ylabel: str,
           path: Path) -> Path | None:
    """A bar pair per row (its name and mode under it): ours and the paper's ``column``; None without rows."""
    rows = [r for r in rows if r.get(column) is not None]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(8.0, 3.6), dpi=110)
    labels = [f"{names.get(str(r[label_key]), r[label_key])}\n{mode_of(r).split(' ')[0]}" for r in rows]
    x = range(len(rows))
    mean = [float(r[column]) for r in rows]

    lo = [m - _end(r, column, "min", m) for m, r in zip(mean, rows)]
    hi = [_end(r, column, "max", m) - m for m, r in zip(mean, rows)]
    ax.bar([i - 0.2 for i in x], mean, 0.4, yerr=[lo, hi], capsize=3, label="ours (mean, range over the seeds)",
           color="#4C72B0")
    paper = [r.get(f"{column} (paper)") for r in rows]
    ax.bar([i + 0.2 for i in x], [p if p is not None else 0.0 for p in paper], 0.4, label="paper", color="#DD8452")
    ax.set_xticks(list(x), labels, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", metadata={"Software": None}))
    plt.close(fig)
    return path


def against(rows: list[dict[str, Any]], x_key: str, column: str, ylabel: str, path: Path,
            label: str = "ours") -> Path | None:
    """``column`` against ``x_key`` (e.g. the fleet size), a line per mode: ours (the seeds' mean and
    range) solid, the paper's dashed; None without rows."""
    rows = [r for r in rows if r.get(column) is not None]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    for i, mode in enumerate(sorted({mode_of(r) for r in rows})):
        part = sorted((r for r in rows if mode_of(r) == mode), key=lambda r: r[x_key])
        x = [r[x_key] for r in part]
        y = [float(r[column]) for r in part]
        lo = [v - _end(r, column, "min", v) for v, r in zip(y, part)]
        hi = [_end(r, column, "max", v) - v for v, r in zip(y, part)]
        ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, color=f"C{i}", label=f"{label}, {mode}")
        paper = [(r[x_key], float(r[f"{column} (paper)"])) for r in part if r.get(f"{column} (paper)") is not None]
        if paper:
            ax.plot([p[0] for p in paper], [p[1] for p in paper], marker="s", linestyle="--", color=f"C{i}",
                    alpha=0.7, label=f"paper, {mode.split(' ')[0]}")
    ax.set_xlabel(x_key)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", metadata={"Software": None}))
    plt.close(fig)
    return path
