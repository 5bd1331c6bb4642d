"""Figures of an experiment (matplotlib, PNG): one per metric column.

When the last axis of the grid is numeric (fleet size, walking limit, capacity...), each figure
draws the metric against it, one line per combination of the other axes; otherwise it is a bar
chart over the cells. Figures are written next to the experiment's table.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt

from starsplus.diskcache import write_atomic


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def plot_experiment(name: str, axes: dict[str, list], rows: list[tuple[dict, dict]], columns: list[str],
                    out: Path) -> list[Path]:
    """Write ``<name>_<column>.png`` for each column; ``rows`` = (axis values, metrics) per cell."""
    keys = list(axes)
    x_key = keys[-1]
    paths = []
    for col in columns:
        fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
        if _numeric(axes[x_key]):
            groups: dict[tuple, list[tuple[float, float]]] = {}
            for values, m in rows:
                if m.get(col) is None:
                    continue
                label = tuple(values[k] for k in keys[:-1])
                groups.setdefault(label, []).append((values[x_key], m[col]))
            for label, pts in groups.items():
                pts.sort()
                name_ = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(keys[:-1], label)) or col
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=name_)
            ax.set_xlabel(x_key)
            if len(groups) > 1 or keys[:-1]:
                ax.legend(fontsize=8)
        else:
            labels = ["\n".join(f"{k.split('.')[-1]}={v[k]}" for k in keys) for v, _ in rows]
            ax.bar(range(len(rows)), [m.get(col) or 0.0 for _, m in rows], color="#4C72B0")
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
