"""Figures of an experiment (matplotlib, PNG): one per metric column.

When the last axis of the grid is numeric (fleet size, walking limit, capacity...), each figure
draws the metric against it, one line per combination of the other axes; otherwise it is a bar
chart over the cells. A grid with seeds draws each point at the seeds' mean with a bar from the
least to the largest value. Figures are written next to the experiment's table.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt

from starsplus.diskcache import write_atomic


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _spread(m: dict, col: str) -> tuple[float, float, float]:
    """``(mean, mean - least, largest - mean)`` of a metric over a cell's seeds (0s for one value; a
    missing value draws as 0)."""
    mid = float(m.get(col) or 0.0)
    lo, hi = m.get(f"{col} min"), m.get(f"{col} max")
    return mid, mid - (mid if lo is None else float(lo)), (mid if hi is None else float(hi)) - mid


def plot_experiment(name: str, axes: dict[str, list], rows: list[tuple[dict, dict]], columns: list[str],
                    out: Path) -> list[Path]:
    """Write ``<name>_<column>.png`` for each column; ``rows`` = (axis values, metrics) per cell, the
    metrics with ``"<column> min"`` and ``"<column> max"`` where the cell is a mean over seeds."""
    keys = list(axes)
    x_key = keys[-1]
    paths = []
    for col in columns:
        fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
        if _numeric(axes[x_key]):
            groups: dict[tuple, list[tuple[float, float, float, float]]] = {}
            for values, m in rows:
                if m.get(col) is None:
                    continue
                label = tuple(values[k] for k in keys[:-1])
                groups.setdefault(label, []).append((values[x_key], *_spread(m, col)))
            for label, pts in groups.items():
                pts.sort()
                name_ = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(keys[:-1], label)) or col
                ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[[p[2] for p in pts], [p[3] for p in pts]],
                            marker="o", capsize=3, label=name_)
            ax.set_xlabel(x_key)
            if len(groups) > 1 or keys[:-1]:
                ax.legend(fontsize=8)
        else:
            labels = ["\n".join(f"{k.split('.')[-1]}={v[k]}" for k in keys) for v, _ in rows]
            bars = [_spread(m, col) for _, m in rows]
            ax.bar(range(len(rows)), [b[0] for b in bars], yerr=[[b[1] for b in bars], [b[2] for b in bars]], capsize=3,
                   color="#4C72B0")
            ax.set_xticks(range(len(rows)), labels, fontsize=7, rotation=30, ha="right")
        ax.set_ylabel(col)
        ax.set_title(f"{name}: {col}")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f"{name}_{col}.png"
        write_atomic(path, fig.savefig)
        plt.close(fig)
        paths.append(path)
    return paths
