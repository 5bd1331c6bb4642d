"""Ten thousand vehicles against one thousand (issue 32): requests/s of the whole real Sunday, RP and RPMP.

For each source tree given (``--trees``; default: this checkout), each mode (RP, RPMP at 400 m) and
each fleet size (``--fleets``, default 1000 and 10000), one ``starsplus run manhattan_sunday`` in a
fresh process on warm caches (each tree gets its own cache folder, warmed by a first run of each
mode), interleaved tree by tree so that two versions see the same machine. Prints per run the
simulation time and wall time with requests/s, the dispatcher's counters per request (listed,
priced), then per tree and mode the ratio of 10k's requests/s to 1k's (end to end and simulation),
and whether the trees' outputs are the same (``starsplus.rundir.digest``, the search counters and
the commit aside).

Usage::

    python benchmarks/bench_fleet.py --trees /tmp/before /work/main --out /tmp/fleet
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from _machine import cpu_name

MODES = {"rp": [], "rpmp400": ["--set", "constraints.max_walk_m=400"],
         "wstars": ["--set", "dispatch.strategy=wstars+"], "ustars": ["--set", "dispatch.strategy=ustars+"],
         "wstars-cheapest": ["--set", "dispatch.strategy=wstars+", "--set", "dispatch.batch_candidates=cheapest"]}


def run(tree: Path, cache: Path, out: Path, fleet: int, extra: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), STARSPLUS_CACHE=str(cache))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "starsplus.cli", "run", "manhattan_sunday", "--no-progress",
                    "--set", f"fleet.size={fleet}", *extra, "--out", str(out)], env=env, check=True,
                   stdout=subprocess.DEVNULL, cwd=str(tree))
    wall = time.perf_counter() - t0
    info = json.loads((out / "run.json").read_text())
    return {"wall_s": wall, "simulate_s": info["timings_s"]["simulate_s"], "stats": info["dispatch_stats"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", nargs="+", type=Path, default=[Path(__file__).resolve().parents[1]])
    ap.add_argument("--fleets", nargs="+", type=int, default=[1000, 10000])
    ap.add_argument("--modes", nargs="+", choices=list(MODES), default=["rp", "rpmp400"])
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_fleet"))
    args = ap.parse_args()
    sys.path.insert(0, str(args.trees[-1] / "src"))
    from starsplus.rundir.digest import SEARCH_COUNTERS, VERSION, run_digests

    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, python {platform.python_version()}")
    results: dict[tuple, dict] = {}
    for mode in args.modes:
        for k, tree in enumerate(args.trees):  # warm-up: compile and build the caches
            run(tree, args.out / f"cache{k}", args.out / "warm" / f"{k}-{mode}", 200, MODES[mode])
        for fleet in args.fleets:
            for k, tree in enumerate(args.trees):
                out = args.out / f"{k}" / f"{mode}-{fleet}"
                r = results[k, mode, fleet] = run(tree, args.out / f"cache{k}", out, fleet, MODES[mode])
                n = r["stats"]["requests"]
                print(f"{tree} {mode} {fleet:>6} vehicles: simulation {r['simulate_s']:6.2f} s "
                      f"({n / r['simulate_s']:8,.0f} req/s), end to end {r['wall_s']:6.2f} s "
                      f"({n / r['wall_s']:8,.0f} req/s); per request listed "
                      f"{r['stats']['grid_candidates'] / n:7.1f}, priced {r['stats']['insertions_evaluated'] / n:6.1f}",
                      flush=True)
    lo, hi = min(args.fleets), max(args.fleets)
    for mode in args.modes:
        for k, tree in enumerate(args.trees):
            a, b = results[k, mode, lo], results[k, mode, hi]
            print(f"{tree} {mode}: {hi} vehicles at {a['wall_s'] / b['wall_s']:.2f}x the requests/s of {lo} "
                  f"end to end, {a['simulate_s'] / b['simulate_s']:.2f}x in simulation")
        if len(args.trees) > 1:
            for fleet in args.fleets:
                digests = [run_digests(args.out / f"{k}" / f"{mode}-{fleet}", SEARCH_COUNTERS + VERSION)
                           for k in range(len(args.trees))]
                same = all(d == digests[0] for d in digests[1:])
                print(f"{mode} {fleet}: outputs {'identical' if same else 'DIFFER'} across the trees "
                      f"({len(digests[0])} files; search counters and commit aside)")


if __name__ == "__main__":
    main()
