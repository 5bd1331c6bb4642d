"""End-to-end benchmark of the core (issue 2): the real Manhattan Sunday, 1000 vehicles.

Runs ``starsplus run manhattan_sunday`` in a fresh process (so the figure includes
start-up, network load, the oracle from its disk cache, the simulation and the outputs), once to
warm numba's and the oracle's caches and then ``--repeat`` times, and prints requests per second
(end to end and simulation only), peak RSS and the time split from ``run.json``.

Usage: python benchmarks/bench_core.py [--repeat 3] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one_run(out: Path, extra: list[str]) -> dict:
    cmd = [sys.executable, "-m", "starsplus.cli", "run", "manhattan_sunday",
           "--out", str(out), "--no-progress", "--json", *extra]
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    rss_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    metrics = json.loads(proc.stdout)
    run = json.loads((out / "run.json").read_text())
    return {"wall_s": wall, "peak_rss_mb": max(rss_kb, before) / 1024, "metrics": metrics,
            "timings": run["timings_s"], "stats": run["dispatch_stats"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    args = ap.parse_args()
    extra = [x for s in args.sets for x in ("--set", s)]
    with tempfile.TemporaryDirectory() as tmp:
        one_run(Path(tmp) / "warm", extra)  # compiles kernels / fills the oracle cache if needed
        runs = [one_run(Path(tmp) / f"r{i}", extra) for i in range(args.repeat)]
    best = min(runs, key=lambda r: r["wall_s"])
    m, t, st = best["metrics"], best["timings"], best["stats"]
    n = m["n_requests"]
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"requests {n:,}  served {m['service_rate_pct']:.2f}%  VMT {m['vmt_mi']:.1f} mi/vehicle")
    walls = ", ".join(f"{r['wall_s']:.2f}" for r in runs)
    print(f"end to end: {best['wall_s']:.2f} s -> {n / best['wall_s']:,.0f} requests/s (best of {args.repeat}; "
          f"all: {walls})")
    print(f"simulation loop: {t['simulate_s']:.2f} s -> {n / t['simulate_s']:,.0f} requests/s")
    print(f"peak RSS {best['peak_rss_mb']:,.0f} MB")
    print("time split (s): " + ", ".join(f"{k} {v:.2f}" for k, v in sorted(t.items()) if k != "ticks"))
    print(f"candidates per request: grid {st['grid_candidates'] / n:.1f}, in radius {st['within_radius'] / n:.1f}, "
          f"evaluated {st['insertions_evaluated'] / n:.1f}")


if __name__ == "__main__":
    main()
