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

``run`` runs the chosen members (default: all) in the suite's order, each cell audited as in
``starsplus experiment``, archiving the finished cells after each member and every ``--archive-s``
seconds. The report is then written from the cells alone::

    .venv/bin/python benchmarks/paper_suite.py restore --cells docs/paper/cells --out runs/experiments/paper
    starsplus experiment paper --out runs/experiments --tables-only
"""
from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from starsplus.analysis.experiments import run_experiment
from starsplus.analysis.paper.keep import archive_cells, restore_cells, suite_cells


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
    for name in ("restore", "archive", "run"):
        s = sub.add_parser(name)
        s.add_argument("--suite", default="paper", help="the suite (a built-in name or a TOML path)")
        s.add_argument("--out", type=Path, required=True, help="the suite's run folder (runs/experiments/paper)")
        s.add_argument("--cells", type=Path, required=True, help="the kept cells (docs/paper/cells of a checkout)")
        if name == "run":
            s.add_argument("--members", nargs="*", default=[], help="the members to run (default: all)")
            s.add_argument("--only", nargs="*", default=[], help="cell filters, as starsplus experiment --only")
            s.add_argument("--jobs", type=int, default=2)
            s.add_argument("--archive-s", type=float, default=600.0, help="seconds between archivings (0: at the end)")
    a = p.parse_args()
    if a.what == "restore":
        print(f"restored {restore_cells(a.suite, a.cells, a.out)} cell(s)")
    elif a.what == "archive":
        print(f"archived {archive_cells(a.suite, a.out, a.cells)} new cell(s)")
    else:
        run(a.suite, a.out, a.cells, a.members, a.only, a.jobs, a.archive_s)


if __name__ == "__main__":
    main()
