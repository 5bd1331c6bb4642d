"""Make the paper report's cells over several sittings, at one commit, keeping what is done in git.

A whole ``starsplus experiment paper`` is about 16 core-hours on 2 cores (448 cells, whole-day
ILP cells among them): longer than one sitting on a machine whose untracked files do not last.
So the finished cells' summaries are kept in ``docs/paper/cells/<member>/<cell>/`` and committed
(:mod:`starsplus.analysis.paper.keep`); a later sitting restores them into the run folder and goes
on. Run it from a worktree at the commit the cells are made at (``docs/paper/cells/COMMIT``), so
that every cell records that one commit::

    git worktree add --detach ../wt-run $(cat docs/paper/cells/COMMIT) && cd ../wt-run && make install
    .venv/bin/python benchmarks/paper_suite.py restore --cells ../main/docs/paper/cells --out runs/experiments/paper
    .venv/bin/python benchmarks/paper_suite.py run --cells ../main/docs/paper/cells --out runs/experiments/paper \\
        --only 'strategy!=ilp' --members paper-strategies paper-rebalancing
    # then in ../main: git add docs/paper/cells && git commit

``status`` tells what is kept and what is left. ``run`` runs the chosen members (default: all) in the suite's order, each cell audited as in
``starsplus experiment``, archiving the finished cells after each member and every ``--archive-s``
seconds. A cell longer than a sitting (the whole-day ILP: hours) checkpoints every 10 minutes;
``checkpoints --keep DIR`` copies each unfinished cell's last checkpoint, xz-compressed (about
15 MB against 83 MB), into ``DIR``, a folder outside the repository that outlasts the machine
(checkpoints are data, not source: never commit them), and ``restore --keep DIR`` puts them back,
so the cell resumes where it was (a checkpoint is only read back by the same source, config and
inputs). The
report is then written from the cells alone::

    .venv/bin/python benchmarks/paper_suite.py restore --cells docs/paper/cells --out runs/experiments/paper
    starsplus experiment paper --out runs/experiments --tables-only
"""
from __future__ import annotations

import argparse
import lzma
import shutil
import threading
import time
from pathlib import Path

from starsplus.analysis.experiments import run_experiment
from starsplus.analysis.paper.keep import archive_cells, restore_cells, suite_cells


#: an unfinished cell's checkpoint (``output.checkpoint_s``): ``<cell>/partial.checkpoint``
CHECKPOINT = "partial.checkpoint"


def keep_checkpoints(suite: str, out: Path, cells: Path, keep: Path) -> list[Path]:
    """Compress each unfinished cell's checkpoint into ``keep/<member>/<cell>/partial.checkpoint.xz``
    (and drop those of cells kept as finished in ``cells``)."""
    kept = []
    for name, _, _, c in suite_cells(suite):
        if (cells / name / c.key / "metrics.json").is_file():  # finished and kept: its checkpoint is spent
            shutil.rmtree(keep / name / c.key, ignore_errors=True)
            continue
        src = out / name / "cells" / c.key / CHECKPOINT
        if not src.is_file() or (out / name / "cells" / c.key / "metrics.json").is_file():
            continue
        dst = keep / name / c.key / f"{CHECKPOINT}.xz"
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_suffix(".tmp")
        with open(src, "rb") as fin, lzma.open(tmp, "wb", preset=6) as fout:
            shutil.copyfileobj(fin, fout, 1 << 24)
        tmp.replace(dst)
        kept.append(dst)
    return kept


def restore_checkpoints(suite: str, keep: Path, out: Path) -> list[Path]:
    """Put each kept checkpoint back where its cell resumes from, unless the cell is done or has a
    checkpoint of its own already."""
    put = []
    for name, _, _, c in suite_cells(suite):
        src = keep / name / c.key / f"{CHECKPOINT}.xz"
        cell = out / name / "cells" / c.key
        if not src.is_file() or (cell / "metrics.json").is_file() or (cell / CHECKPOINT).is_file():
            continue
        cell.mkdir(parents=True, exist_ok=True)
        with lzma.open(src, "rb") as fin, open(cell / f"{CHECKPOINT}.tmp", "wb") as fout:
            shutil.copyfileobj(fin, fout, 1 << 24)
        (cell / f"{CHECKPOINT}.tmp").replace(cell / CHECKPOINT)
        put.append(cell / CHECKPOINT)
    return put


def status(suite: str, cells: Path, out: Path | None, keep: Path | None = None) -> None:
    """Print each member's cells kept (and finished in ``out`` but not kept yet) of its total, and
    the batch each kept checkpoint is at."""
    import pickle

    rows: dict[str, list[int]] = {}
    for name, _, _, c in suite_cells(suite):
        r = rows.setdefault(name, [0, 0, 0])
        r[0] += 1
        if (cells / name / c.key / "metrics.json").is_file():
            r[1] += 1
        elif out is not None and (out / name / "cells" / c.key / "metrics.json").is_file():
            r[2] += 1
    for name, (total, kept, done) in rows.items():
        print(f"{name:32s} {kept:3d} kept {f'+ {done} done ' if done else ''}of {total}")
    print(f"{'all':32s} {sum(r[1] for r in rows.values()):3d} kept of {sum(r[0] for r in rows.values())}")

    class _Header(pickle.Unpickler):  # the loop's counter only: the simulation's arrays are not needed
        def persistent_load(self, pid: object) -> None:
            return None

    for f in (sorted(keep.glob(f"*/*/{CHECKPOINT}.xz")) if keep is not None else []) + (sorted(out.glob(f"*/cells/*/{CHECKPOINT}"))
                                                                     if out is not None else []):
        with (lzma.open(f, "rb") if f.suffix == ".xz" else open(f, "rb")) as fh:
            k = _Header(fh).load()["loop"]["k"]
        print(f"checkpoint at interval {k}: {f}")


def run(suite: str, out: Path, cells: Path, chosen: list[str], only: list[str], jobs: int, archive_s: float) -> None:
    """Run the chosen members in the suite's order, archiving as cells finish."""
    stop = threading.Event()

    def keep() -> None:
        while not stop.wait(archive_s):
            print(time.strftime("%H:%M:%S"), f"archived {archive_cells(suite, out, cells)} new cell(s)", flush=True)

    if archive_s > 0:
        threading.Thread(target=keep, daemon=True).start()
    names = list(dict.fromkeys(name for name, *_ in suite_cells(suite)))
    try:
        for name in names:
            if chosen and name not in chosen:
                continue
            run_experiment(name, out / name, jobs=jobs, only=only or None, suite_member=True,
                           index_dir=out / ".runs", say=lambda s: print(time.strftime("%H:%M:%S"), s, flush=True))
    finally:
        stop.set()
        print(f"archived {archive_cells(suite, out, cells)} new cell(s)", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    for name in ("restore", "archive", "checkpoints", "run", "status"):
        s = sub.add_parser(name)
        s.add_argument("--suite", default="paper", help="the suite (a built-in name or a TOML path)")
        s.add_argument("--out", type=Path, required=name != "status",
                       help="the suite's run folder (runs/experiments/paper)")
        s.add_argument("--cells", type=Path, required=True, help="the kept cells (docs/paper/cells of a checkout)")
        s.add_argument("--keep", type=Path, required=name == "checkpoints",
                       help="where unfinished cells' checkpoints are kept: a folder outside the repository")
        if name == "run":
            s.add_argument("--members", nargs="*", default=[], help="the members to run (default: all)")
            s.add_argument("--only", nargs="*", default=[], help="cell filters, as starsplus experiment --only")
            s.add_argument("--jobs", type=int, default=2)
            s.add_argument("--archive-s", type=float, default=600.0, help="seconds between archivings (0: at the end)")
    a = p.parse_args()
    if a.what == "restore":
        print(f"restored {restore_cells(a.suite, a.cells, a.out)} cell(s)")
        for f in restore_checkpoints(a.suite, a.keep, a.out) if a.keep is not None else []:
            print(f"restored the checkpoint {f}")
    elif a.what == "status":
        status(a.suite, a.cells, a.out, a.keep)
    elif a.what == "checkpoints":
        for f in keep_checkpoints(a.suite, a.out, a.cells, a.keep):
            print(f"kept {f} ({f.stat().st_size / 1e6:.1f} MB)")
    elif a.what == "archive":
        print(f"archived {archive_cells(a.suite, a.out, a.cells)} new cell(s)")
    else:
        run(a.suite, a.out, a.cells, a.members, a.only, a.jobs, a.archive_s)


if __name__ == "__main__":
    main()
