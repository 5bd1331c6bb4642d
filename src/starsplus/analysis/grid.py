"""Experiment grids: a grid file, its cells (the Cartesian product of its axes, with seeds) and slices.

A grid file names a base scenario and the axes to vary (dotted config keys, lists of values); see
:mod:`starsplus.analysis.experiments` for running one. This module only reads and expands grids.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

from starsplus.config import read_toml
from starsplus.datadir import resolve_path
from starsplus.errors import StarsError, did_you_mean

#: the replicate axis: the scenario's ``seed`` (demand jitter, scaling, fleet start, rebalancing draws)
SEED_AXIS = "seed"


@dataclass
class Cell:
    """One cell of an experiment grid: a folder name, its ``--set`` overrides, its axis values and
    every setting the grid gives it (``[set]``, the axis values and what axis values bring)."""

    key: str  #: folder name, e.g. "max_walk_m=400__strategy=stars+"
    overrides: list[str]
    values: dict[str, Any]
    settings: dict[str, Any] = field(default_factory=dict)  #: dotted key -> value


def builtin_grids() -> dict[str, Path]:
    """The grids shipped with the package, by name."""
    folder = files("starsplus").joinpath("grids")
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


def load_grid(name_or_path: str) -> tuple[dict, Path]:
    """A grid by built-in name or TOML path; returns (grid, its folder)."""
    grids = builtin_grids()
    path = grids.get(name_or_path) or Path(name_or_path)
    if not path.is_file():
        raise StarsError(f"no such experiment{did_you_mean(str(name_or_path), grids)}; built-in ones: "
                         f"{', '.join(sorted(grids))}, or a grid TOML path", source=name_or_path)
    grid = read_toml(path)
    if "suite" in grid:  # a suite of grids (e.g. ``paper``): each run in its own folder, one report
        if not isinstance(grid["suite"], list) or not all(isinstance(g, str) for g in grid["suite"]) \
                or not grid["suite"] or "name" not in grid:
            raise StarsError("a suite needs a name and suite = [grid names or paths]", source=str(path))
        return grid, path.parent
    for key in ("name", "base", "axes"):
        if key not in grid:
            raise StarsError(f"missing key {key!r}", source=str(path))
    if not isinstance(grid["axes"], dict) or not all(isinstance(v, list) and v for v in grid["axes"].values()):
        raise StarsError("[axes] must map config keys to non-empty lists of values", source=str(path))
    for key, what in (("regions", "a polygon file's path"), ("region_field", "the property naming the regions")):
        if key in grid and not isinstance(grid[key], str):
            raise StarsError(f"{key!r} must be a string ({what}), got {grid[key]!r}", source=str(path))
    return grid, path.parent


#: An axis that only names its cells (no config key): each value brings its settings with ``set``.
LABEL_AXIS = "variant"


def toml_value(v: Any) -> str:
    """``v`` as a TOML value for a ``--set`` override: JSON's scalars, lists and strings are TOML's
    too; a table is written inline (``{"Manhattan" = 246029}``)."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return json.dumps(v)


def cells_of(grid: dict) -> list[Cell]:
    """The Cartesian product of the axes; ``[set]`` applies to every cell.

    An axis value may be a table ``{value = ..., set = {"key" = ...}}``: the cell takes ``value``
    on that axis and the extra settings (e.g. the ILP with its own rebalancing LP). The axis
    ``variant`` is a label, not a config key: its values are such tables (an ablation: one
    choice changed per value).

    ``exclude = [{axis = value, ...}, ...]`` leaves out the combinations that match every axis
    value of one entry (e.g. an ILP cell that would take a day).

    ``seeds = [...]`` (grid level) repeats every cell once per scenario seed, as a last axis
    ``seed`` (folder names end in ``__seed=<s>``); the tables then give each metric's mean and
    range over the seeds. An axis value's table may bring its own ``seeds`` (fewer, e.g. one for
    a cell that takes hours): the first value's wins when several do.
    """
    keys = list(grid["axes"])
    fixed = [f"{k}={toml_value(v)}" for k, v in grid.get("set", {}).items()]
    seeds = grid.get(SEED_AXIS + "s")
    out = []
    for combo in itertools.product(*(grid["axes"][k] for k in keys)):
        values, extra = {}, {}
        own_seeds = None
        for k, v in zip(keys, combo):
            if isinstance(v, dict):
                extra.update(v.get("set", {}))
                if own_seeds is None and "seeds" in v:
                    own_seeds = v["seeds"]
                v = v["value"]
            values[k] = v
        if any(all(values.get(k) == v for k, v in ex.items()) for ex in grid.get("exclude", [])):
            continue
        name = "__".join(f"{k.split('.')[-1]}={v}" for k, v in values.items())
        own = {k: v for k, v in values.items() if k != LABEL_AXIS}
        overrides = fixed + [f"{k}={toml_value(v)}" for k, v in own.items()] + \
            [f"{k}={toml_value(v)}" for k, v in extra.items()]
        settings = {**grid.get("set", {}), **own, **extra}
        if seeds is None:
            out.append(Cell(name.replace("/", "_"), overrides, values, settings))
            continue
        for seed in (own_seeds if own_seeds is not None else seeds):
            out.append(Cell(f"{name}__{SEED_AXIS}={seed}".replace("/", "_"), overrides + [f"{SEED_AXIS}={int(seed)}"],
                            {**values, SEED_AXIS: int(seed)}, {**settings, SEED_AXIS: int(seed)}))
    return out



def select_cells(cells: list[Cell], only: list[str] | None) -> list[Cell]:
    """The cells whose axis values match every ``KEY=VALUE`` of ``only`` (a slice of a grid), and
    differ from every ``KEY!=VALUE`` (e.g. ``strategy!=ilp``: the slice without the ILP).

    ``KEY`` is an axis's dotted key (or its last part, e.g. ``max_walk_m``); ``VALUE`` is compared
    as text with the cell's value (``0`` matches ``0`` and ``0.0``). A key no cell has is an error.
    """
    if not only:
        return cells
    keep = cells
    for item in only:
        if "=" not in item:
            raise StarsError(f"--only {item!r} must look like axis=value or axis!=value", source="--only")
        key, want = (x.strip() for x in item.split("=", 1))
        negate = key.endswith("!")
        key = key.rstrip("!").strip()
        axes = {k for c in cells for k in c.values if k == key or k.split(".")[-1] == key}
        if not axes:
            raise StarsError(f"no axis {key!r} in this grid", source="--only")

        def match(v: Any, want: str = want) -> bool:
            try:
                return float(v) == float(want)
            except (TypeError, ValueError):
                return str(v) == want

        keep = [c for c in keep if any(match(c.values[a]) for a in axes if a in c.values) != negate]
    return keep



def _suite_member(ref: str, folder: Path) -> str:
    """A suite's member: a built-in grid's name, or a TOML path relative to the suite's file."""
    return ref if ref in builtin_grids() else str(resolve_path(ref, base=folder))


def grid_cells(grid: dict, only: list[str] | None = None, suite_member: bool = False, source: str = "grid") -> list[Cell]:
    """The grid's cells, or the slice ``only`` selects (in a suite, only the filters whose axis the
    member has apply to it)."""
    cells = cells_of(grid)
    if only:
        cells = select_cells(cells, [o for o in only if _has_axis(cells, o)] if suite_member else only)
        if not cells:
            raise StarsError(f"no cell matches {' '.join(only)}", source=source)
    return cells


def _has_axis(cells: list[Cell], item: str) -> bool:
    """Whether some cell has the axis that the ``KEY=VALUE`` (or ``KEY!=VALUE``) filter ``item`` names."""
    key = item.split("=", 1)[0].strip().rstrip("!").strip()
    return any(k == key or k.split(".")[-1] == key for c in cells for k in c.values)
