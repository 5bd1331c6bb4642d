"""Experiments: a grid of runs from one TOML file, run in parallel, resumable, tabulated.

A grid file names a base scenario and the axes to vary (dotted config keys, lists of values)::

    name = "rebalancing"
    base = "manhattan_sunday"      # a built-in scenario, or a TOML path (relative to this file, or {data}/...)
    columns = ["service_rate_pct", "vmt_mi"]
    paper = "rebalancing"          # which paper table to put beside ours
    [axes]
    "constraints.max_walk_m" = [0, 400]
    "rebalance.strategy" = ["none", "stars", "stars+"]

An optional ``[set]`` table fixes config keys for every cell (e.g. a demand window), and an axis
value may be a table ``{value = ..., set = {...}}`` that brings its own settings. ``regions``
(a polygon file of named regions: GeoJSON in any coordinate system it names, a ``.shp`` or a
zipped shapefile; :func:`starsplus.inputs.clip.read_named_polygons`) adds
``OUT/<name>_by_region.md``, every cell by region of origin, the regions named by their
``region_field`` property (default: the first of ``name``, ``borough``, ``zone``, ``region``...
every feature has), with ``region_groups = {"Other boroughs" = ["Bronx", ...]}`` adding rows
for regions combined;
``note`` is a sentence printed under the tables (e.g. what the paper's values are of).
``fleet_use``, ``borough_table`` and ``split_figures`` add the city-scale case study's outputs
(:mod:`starsplus.analysis.cityscale`).

Every cell (the Cartesian product of the axes) is one ``starsplus run`` whose run directory is
kept under ``OUT/cells/<cell>``, so it can be audited; a cell whose ``metrics.json`` exists is
skipped, so an interrupted experiment resumes. Cells run in parallel on the local cores
(processes). The result is ``OUT/<name>.md``: one row per cell, the chosen metrics, and the
paper's values beside ours where the paper has that cell (``../shared/paper/tables.json``).
Cells run on a Dask cluster instead with ``cluster=ADDRESS`` (``--cluster``). Each metric
column also becomes a PNG figure (:mod:`starsplus.analysis.figures`). Built-in grids live in
``starsplus/grids/`` (see :func:`builtin_grids`); ``synthetic`` runs on the synthetic city of the
default scenario, with no data files (a few seconds a cell).
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import as_completed
from pathlib import Path

import pandas as pd

from starsplus._pool import process_pool
from starsplus.analysis.grid import (  # noqa: F401 (re-exported: the grids' names, as they were here)
    LABEL_AXIS,
    SEED_AXIS,
    Cell,
    _suite_member,
    builtin_grids,
    cells_of,
    grid_cells,
    load_grid,
    select_cells,
)
from starsplus.analysis.tables import (  # noqa: F401 (re-exported: experiments' tables, as they were here)
    DEFAULT_COLUMNS,
    aggregate,
    cell_values,
    region_table,
    table_rows,
    tabulate,
    tabulate_regions,
)
from starsplus.config import load_config, scenario_file
from starsplus.datadir import resolve_path
from starsplus.diskcache import write_atomic
from starsplus.errors import StarsError

#: wall-clock seconds between checkpoints of a cell's run (``output.checkpoint_s``, unless the cell sets it)
CELL_CHECKPOINT_S = 600.0


def _run_cell(base: str, overrides: list[str], out_dir: str) -> dict:
    """One cell: run it, then audit it (a cell that fails its audit fails the experiment). A cell
    interrupted after its first checkpoint resumes from it when the experiment runs again."""
    from starsplus.audit.runner import audit_run
    from starsplus.run.scenario import run_scenario

    cfg, folder = load_config(base, overrides)
    if cfg.output.checkpoint_s is None:  # a cell killed after this long resumes where it was
        cfg.output.checkpoint_s = CELL_CHECKPOINT_S
    metrics, out = run_scenario(cfg, folder, Path(out_dir) / "partial")
    report = audit_run(out)
    if not report.ok:
        raise StarsError(f"audit failed with {report.n_violations} violation(s)", source=str(out))
    os.replace(out, Path(out_dir + ".done"))  # only complete, audited cells count as done
    return metrics


def _identity(base: str, overrides: list[str]) -> str:
    """The identity of a cell's run (:func:`starsplus.sim.pipeline.run_identity`)."""
    from starsplus.sim.pipeline import run_identity

    cfg, folder = load_config(base, overrides)
    return run_identity(cfg, folder)


def _register(index: Path, identity: str, cell: Path) -> None:
    """Point ``index/identity`` at a finished cell (a relative symbolic link, replaced atomically)."""
    index.mkdir(parents=True, exist_ok=True)
    tmp = index / f".{identity}.{os.getpid()}"
    tmp.unlink(missing_ok=True)
    os.symlink(os.path.relpath(cell, index), tmp)
    os.replace(tmp, index / identity)


def _copy_run(src: Path, dst: Path) -> None:
    """Copy a run directory, its files as hard links where the file system allows."""
    def link(a: str, b: str) -> None:
        try:
            os.link(a, b)
        except OSError:
            shutil.copy2(a, b)

    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst, copy_function=link)


class _Pace:
    """The progress of an experiment's runs and the time left at its pace so far (wall clock: with
    ``jobs`` in parallel, elapsed time over runs finished already counts the parallelism)."""

    def start(self, total: int) -> None:
        self.total, self.done, self.t0 = total, 0, time.monotonic()

    def tick(self) -> str:
        """One run more finished: ``"k/N runs, about 12 min left"``."""
        self.done += 1
        left = (time.monotonic() - self.t0) / self.done * (self.total - self.done)
        return f"{self.done}/{self.total} runs" + (f", about {_duration(left)} left" if self.done < self.total else "")


def _duration(s: float) -> str:
    """``s`` seconds as ``"45 s"``, ``"12 min"`` or ``"2 h 05 min"``."""
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


def _clear_cell(cell: Path) -> None:
    """Remove what an interrupted cell left (its ``.done`` sibling, its partial run directory) except
    the checkpoint of its run, from which the cell resumes."""
    from starsplus.run.scenario import checkpoint_of

    done = cell.with_name(cell.name + ".done")
    if done.exists():
        shutil.rmtree(done)
    if cell.exists():
        keep = checkpoint_of(cell / "partial")
        for item in cell.iterdir():
            if item != keep:
                shutil.rmtree(item) if item.is_dir() and not item.is_symlink() else item.unlink()


def run_experiment(name_or_path: str, out: str | os.PathLike, *, jobs: int = 2, extra: list[str] | None = None,
                   say: Callable[[str], None] = print, cluster: str | None = None,
                   only: list[str] | None = None, suite_member: bool = False, run: bool = True,
                   index_dir: str | os.PathLike | None = None) -> Path:
    """Run (or resume) an experiment; returns the Markdown table's path.

    Cells that are the same run (the same config but ``output``, the same input files and source:
    :func:`starsplus.sim.pipeline.run_identity`) run once: the others are copies of it (hard
    links). ``index_dir`` (default ``out/.runs``; a suite's members share the suite's) maps each
    finished run's identity to its cell.

    ``run = False`` runs nothing: the table and figures are written from the cells already
    finished (a partial table of a long grid); an error if none is.

    ``only``: ``KEY=VALUE`` filters that keep a slice of the grid (:func:`select_cells`); the
    table then holds that slice (in a suite, each member's cells that have the axis; members
    without it run whole).

    Cells run in ``jobs`` local processes, or on the Dask cluster at ``cluster`` (a scheduler
    address, e.g. ``tcp://10.0.0.5:8786``) when given: every worker must see the same files
    (data, cache folder and the output folder).
    """
    grid, folder = load_grid(name_or_path)
    if "suite" in grid:
        return run_suite(grid, folder, Path(out), jobs=jobs, extra=extra, say=say, cluster=cluster, only=only,
                         run=run)
    base = str(scenario_file(grid["base"], base=folder))
    out = Path(out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    cells = grid_cells(grid, only, suite_member, str(name_or_path))
    for c in cells:  # a cell run and audited whose move into place was interrupted: it is done
        done = out / "cells" / f"{c.key}.done"
        if (done / "metrics.json").exists() and not (out / "cells" / c.key / "metrics.json").exists():
            shutil.rmtree(out / "cells" / c.key, ignore_errors=True)
            os.replace(done, out / "cells" / c.key)
    todo = [c for c in cells if not (out / "cells" / c.key / "metrics.json").exists()]
    for c in todo:  # leftovers of an interrupted cell, but its checkpoint (output.checkpoint_s): it resumes
        _clear_cell(out / "cells" / c.key)
    say(f"experiment {grid['name']}: {len(cells)} cells, {len(cells) - len(todo)} already done")
    if not run:
        cells = [c for c in cells if c not in todo]
        if not cells:
            raise StarsError(f"no finished cell to tabulate in {out / 'cells'}", source=grid["name"])
        say(f"  not run (tables only): {', '.join(c.key for c in todo) or 'none'}")
        todo = []
    index = Path(index_dir) if index_dir is not None else out / ".runs"
    ids = {c.key: _identity(base, c.overrides + list(extra or [])) for c in todo}

    pace = _Pace()

    def finished(c: Cell, shared: Path | None = None) -> None:
        cell = out / "cells" / c.key
        if cell.exists():
            cell.rmdir()
        os.replace(out / "cells" / f"{c.key}.done", cell)
        if shared is None:
            _register(index, ids[c.key], cell)
        say(f"  done: {c.key}" + (f" (the same run as {shared.parent.parent.name}/{shared.name}: copied)" if shared
                                  else f" ({pace.tick()})"))

    def share(c: Cell) -> bool:
        """A run of the same identity finished before (this experiment or another of the suite): copy it."""
        src = index / ids[c.key]
        if not (src / "metrics.json").is_file():
            return False
        _copy_run(src.resolve(), out / "cells" / f"{c.key}.done")
        finished(c, src.resolve())
        return True

    leaders: dict[str, Cell] = {}
    followers: list[Cell] = []
    for c in todo:
        if share(c):
            continue
        if ids[c.key] in leaders:
            followers.append(c)  # the same run as a cell about to run: copied once that one is done
        else:
            leaders[ids[c.key]] = c
    todo = list(leaders.values())
    pace.start(len(todo))
    jobs_args = [(base, c.overrides + list(extra or []), str(out / "cells" / c.key)) for c in todo]
    if cluster and todo:
        from distributed import Client
        from distributed import as_completed as dask_completed

        with Client(cluster) as client:
            futures = {client.submit(_run_cell, *a, pure=False): c for a, c in zip(jobs_args, todo)}
            for fut in dask_completed(list(futures)):
                fut.result()  # a failed cell stops the experiment with its error
                finished(futures[fut])
    elif todo:
        with process_pool(jobs) as pool:  # Ctrl-C or a failed cell: stops now, not after every queued cell
            futures = {pool.submit(_run_cell, *a): c for a, c in zip(jobs_args, todo)}
            for fut in as_completed(futures):
                fut.result()
                finished(futures[fut])
    for c in followers:
        if not share(c):  # not reached: its leader finished (or the experiment stopped with its error)
            raise StarsError(f"cell {c.key}: the run it shares did not finish", source=grid["name"])
    table = tabulate(grid, cells, out)
    path = out / f"{grid['name']}.md"
    write_atomic(path, lambda tmp: tmp.write_text(table))
    regions_file = resolve_path(grid["regions"], base=folder) if grid.get("regions") else None
    if regions_file is not None:
        by_region = out / f"{grid['name']}_by_region.md"
        text = tabulate_regions(grid, cells, out, regions_file)
        write_atomic(by_region, lambda tmp: tmp.write_text(text))
        say(f"  by region: {by_region}")
    from starsplus.analysis.cityscale import write_cityscale

    for written in write_cityscale(grid, cells, out, regions_file):
        say(f"  city scale: {written}")
    columns = grid.get("columns", DEFAULT_COLUMNS)
    folded = aggregate(table_rows(grid, cells, out), list(grid["axes"]), columns)  # one point per seeds' mean
    rows = [({k: r[k] for k in grid["axes"]}, r) for r in folded]
    # matplotlib.pyplot takes 0.8 s to import: only an experiment's figures need it
    from starsplus.analysis.figures import plot_experiment

    for png in plot_experiment(grid["name"], grid["axes"], rows, columns, out):
        say(f"  figure: {png}")
    return path


def run_suite(suite: dict, folder: Path, out: Path, *, jobs: int = 2, extra: list[str] | None = None,
              say: Callable[[str], None] = print, cluster: str | None = None,
              only: list[str] | None = None, run: bool = True) -> Path:
    """Run (or resume) every grid of a suite into ``out/<grid name>/``; write ``out/<suite name>.md``.

    The report holds the suite's ``description`` and then each grid's table (ours beside the
    paper's), in the suite's order. Returns the report's path.
    """
    parts = [f"# {suite['name']}", "", str(suite.get("description", "")).strip(), ""]
    for ref in suite["suite"]:
        member = _suite_member(ref, folder)
        grid, _ = load_grid(member)
        try:
            path = run_experiment(member, out / grid["name"], jobs=jobs, extra=extra, say=say, cluster=cluster,
                                  index_dir=out / ".runs",
                                  only=only, suite_member=True, run=run)
        except StarsError:
            if run:
                raise
            parts += [f"## {grid['name']}", "", "(no cell run yet)", ""]  # tables only: a member not started
            continue
        text = path.read_text()
        parts += ["#" + text if text.startswith("# ") else text, ""]  # each table one level down
        note = str(grid.get("description", "")).strip()
        if note:
            parts += [note, ""]
    out.mkdir(parents=True, exist_ok=True)
    if suite.get("report") == "paper":  # the paper's own report: its tables, readings, gaps, every item's status
        from starsplus.analysis.paper.report import write_paper_report

        return write_paper_report(suite, folder, out, only)
    report = out / f"{suite['name']}.md"
    text = "\n".join(parts).rstrip() + "\n"
    write_atomic(report, lambda tmp: tmp.write_text(text))
    return report


def experiment_table(name_or_path: str, out: str | os.PathLike, only: list[str] | None = None,
                     suite_member: bool = False, done_only: bool = False) -> pd.DataFrame:
    """The table of a finished experiment as a DataFrame (the values of its Markdown table).

    Parameters
    ----------
    name_or_path
        A built-in grid's name or a grid TOML path (as for :func:`run_experiment`).
    out
        The experiment's output folder.
    only, suite_member
        The slice of the grid that was run (as for :func:`run_experiment`).
    done_only
        Only the cells that have finished (a partial experiment); else every cell must have.

    Returns
    -------
    pandas.DataFrame
        One row per cell, indexed by the cell's folder name (``cell``): the axes (columns named by
        their dotted config keys), the grid's metric columns and the paper's values
        (``"<column> (paper)"``) where the grid names a paper table; NaN or None where missing.
    """
    grid, folder = load_grid(name_or_path)
    if "suite" in grid:  # every member's rows, named by grid and cell
        frames = []
        for ref in grid["suite"]:
            member = _suite_member(ref, folder)
            sub, _ = load_grid(member)
            t = experiment_table(member, Path(out) / sub["name"], only, True, done_only).reset_index()
            if len(t):
                frames.append(t.assign(cell=sub["name"] + "/" + t["cell"]))
        return pd.concat(frames, ignore_index=True).set_index("cell") if frames else _no_rows()
    cells = grid_cells(grid, only, suite_member, str(name_or_path))
    if done_only:
        cells = [c for c in cells if (Path(out) / "cells" / c.key / "metrics.json").exists()]
        if not cells:
            return _no_rows()
    return pd.DataFrame(table_rows(grid, cells, Path(out))).set_index("cell")


def _no_rows() -> pd.DataFrame:
    """The table of an experiment with no finished cell."""
    return pd.DataFrame({"cell": pd.Series([], dtype=str)}).set_index("cell")
