"""sha256 of every output file of a tree of run directories, wall-clock timings aside.

For a change that must not change behaviour (a refactor): run the same scenarios before and after
(`benchmarks/before_after.sh`) and compare the two listings. Timings are left out: ``run.json``'s
``timings_s`` and ``t_exe*`` / ``t_iteration*`` keys, the output folder, and the time columns of
``batches.parquet`` (``t_*`` or ``*_s``); everything else is hashed as written
(:mod:`starsplus.rundir.digest`). ``--ignore-oracle`` also leaves out the oracle's settings, to
compare a run on the matrix with the same run on the cover cache; ``--ignore-search`` the dispatcher's
search counters (a faster search making the same assignments); ``--ignore-version`` the commit.

Usage: python benchmarks/output_hashes.py RUNS_ROOT [--ignore-oracle] [--ignore-search] [--ignore-version] > hashes.txt
"""

from __future__ import annotations

import sys

from starsplus.rundir.digest import ORACLE_SETTINGS, SEARCH_COUNTERS, VERSION, run_digests


def main() -> None:
    flags = sys.argv[2:]
    ignore = ((ORACLE_SETTINGS if "--ignore-oracle" in flags else ()) + (SEARCH_COUNTERS if "--ignore-search" in flags
              else ()) + (VERSION if "--ignore-version" in flags else ()))
    for rel, h in run_digests(sys.argv[1], ignore).items():
        print(h, rel)


if __name__ == "__main__":
    main()
