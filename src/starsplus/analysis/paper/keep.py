"""Keep a suite's finished cells as summaries, to write its report later without its run folders.

A suite's cells are whole run directories (``requests.parquet`` and the rest, megabytes each); its
report reads only each cell's ``metrics.json`` and ``run.json``, the stranding counts of a
``stranding`` member (:func:`starsplus.analysis.paper.sections.stranding_of`, kept for every
cell: a stranding member's cell may be a copy of another member's) and the city-scale members'
fleet use and requests by region of origin (:func:`starsplus.analysis.cityscale.city_summary`,
kept for a grid with ``fleet_use`` or ``regions``). :func:`archive_cells`
copies those into a small folder that can be committed (``docs/paper/cells``) and
:func:`restore_cells` puts them back into a run folder, each registered in the suite's index of
identical runs, so that a suite made over several sittings resumes where the last one stopped and
its report is written from the cells alone (``starsplus experiment paper --tables-only``).
"""
from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from starsplus.analysis.grid import Cell, grid_cells, load_grid

#: the files of a cell its report reads (the summaries stand for the parquet tables)
KEPT = ("metrics.json", "run.json", "stranding.json", "cityscale.json")


def suite_cells(suite: str) -> Iterator[tuple[str, dict, Path, Cell]]:
    """Every cell of a suite (a built-in name or a TOML path): ``(member name, grid, grid folder, cell)``."""
    from starsplus.analysis.experiments import _suite_member  # the experiments module imports the report

    grid, folder = load_grid(suite)
    for ref in grid["suite"]:
        member, member_folder = load_grid(_suite_member(ref, folder))
        for c in grid_cells(member, None, True, member["name"]):
            yield member["name"], member, member_folder, c


def archive_cells(suite: str, out: str | os.PathLike, cells: str | os.PathLike) -> int:
    """Copy each finished cell's summary from ``out/<member>/cells/<cell>`` to ``cells/<member>/<cell>``
    (a cell kept already is left as it is). Returns how many cells were new."""
    from starsplus.analysis.cityscale import KEPT as CITY
    from starsplus.analysis.cityscale import city_summary
    from starsplus.analysis.paper.sections import stranding_of
    from starsplus.datadir import resolve_path
    from starsplus.inputs.clip import read_named_polygons

    out, cells = Path(out), Path(cells)
    new = 0
    regions: dict[str, dict[str, list] | None] = {}  # each city-scale member's named polygons, read once
    for name, grid, folder, c in suite_cells(suite):
        src, dst = out / name / "cells" / c.key, cells / name / c.key
        if not (src / "metrics.json").is_file() or (dst / "metrics.json").is_file():
            continue
        tmp = dst.with_name(dst.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for f in ("run.json", "metrics.json"):
            shutil.copy2(src / f, tmp / f)
        if (src / "requests.parquet").is_file():  # every cell: a stranding member may copy any of them
            (tmp / "stranding.json").write_text(json.dumps(stranding_of(src), indent=1) + "\n")
        if grid.get("fleet_use") or grid.get("regions"):
            if name not in regions:
                regions[name] = (read_named_polygons(resolve_path(grid["regions"], base=folder), grid.get("region_field"))
                                 if grid.get("regions") else None)
            (tmp / CITY).write_text(json.dumps(city_summary(grid, src, regions[name]), indent=1) + "\n")
        shutil.rmtree(dst, ignore_errors=True)
        os.replace(tmp, dst)  # metrics.json last of all: a cell half copied is not a cell
        new += 1
    return new


def restore_cells(suite: str, cells: str | os.PathLike, out: str | os.PathLike) -> int:
    """Put the kept cells back into ``out/<member>/cells`` and register each in the suite's index of
    identical runs (``out/.runs``), so that a cell of another member that is the same run is copied,
    not run again. Returns how many cells were restored (a cell already there is left)."""
    from starsplus.analysis.experiments import _identity, _register
    from starsplus.config import scenario_file

    cells, out = Path(cells), Path(out)
    n = 0
    for name, grid, folder, c in suite_cells(suite):
        src, dst = cells / name / c.key, out / name / "cells" / c.key
        if not (src / "metrics.json").is_file() or (dst / "metrics.json").is_file():
            continue
        dst.mkdir(parents=True, exist_ok=True)
        for f in KEPT:
            if (src / f).is_file() and f != "metrics.json":
                shutil.copy2(src / f, dst / f)
        shutil.copy2(src / "metrics.json", dst / "metrics.json")  # last: the mark of a finished cell
        _register(out / ".runs", _identity(str(scenario_file(grid["base"], base=folder)), c.overrides), dst)
        n += 1
    return n
