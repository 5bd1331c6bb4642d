"""Meeting points (issue 3): the real Manhattan Sunday with D_w = 0, 200, 400, 600 m.

For each walking limit: service rate, VMT, walks, delays, holds and runtime of
``starsplus run manhattan_sunday --set constraints.max_walk_m=D`` (a fresh process
each, warm caches), printed as a Markdown table. ``--window 17:00 19:00`` limits the demand;
``--extra`` adds the heuristic-loss and pruning comparisons (two-stage vs exhaustive, pruning
on vs off) on that window.

Usage: python benchmarks/bench_meeting_points.py [--walks 0 200 400 600] [--window START END] [--extra]
       [--set key=value ...]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(out: Path, sets: list[str]) -> dict:
    cmd = [sys.executable, "-m", "starsplus.cli", "run", "manhattan_sunday",
           "--out", str(out), "--no-progress", "--json"] + [x for s in sets for x in ("--set", s)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    m = json.loads(proc.stdout)
    m["wall_s"] = time.perf_counter() - t0
    m["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    m["stats"] = json.loads((out / "run.json").read_text())["dispatch_stats"]
    return m


def row(label: str, m: dict) -> str:
    n = m["n_requests"]
    return (f"| {label} | {m['service_rate_pct']:.2f} | {m['vmt_mi']:.1f} | {m['vmt_plus_d_hold_mi']:.1f} | "
            f"{m['w_pick_m']:.0f} | {m['w_drop_m']:.0f} | {m['t_wait_s']:.0f} | {m['t_extra_s']:.0f} | "
            f"{m['t_total_s']:.0f} | {m['occ']:.2f} | {m['t_exe_s']:.1f} | {n / m['wall_s']:,.0f} |")


HEADER = ("| run | service % | VMT mi | VMT+d_hold | w_pick m | w_drop m | t_wait s | t_extra s | t_total s | occ "
          "| t_exe s | req/s end to end |\n|---|---|---|---|---|---|---|---|---|---|---|---|")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--walks", type=float, nargs="*", default=[0, 200, 400, 600])
    ap.add_argument("--window", nargs=2, default=None)
    ap.add_argument("--extra", action="store_true")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="more config overrides")
    a = ap.parse_args()
    base = ([f"demand.start={a.window[0]}", f"demand.end={a.window[1]}"] if a.window else []) + a.sets
    with tempfile.TemporaryDirectory() as tmp:
        run(Path(tmp) / "warm", ["constraints.max_walk_m=400", "demand.end=00:30"])  # compile, fill caches
        print(HEADER)
        for w in a.walks:
            m = run(Path(tmp) / f"w{w:g}", base + [f"constraints.max_walk_m={w:g}"])
            print(row(f"D_w = {w:g} m", m), flush=True)
        if a.extra:
            m = run(Path(tmp) / "exh", base + ["constraints.max_walk_m=400", 'dispatch.meeting_points="exhaustive"'])
            print(row("D_w = 400 m, exhaustive", m), flush=True)
            m = run(Path(tmp) / "nop", base + ["constraints.max_walk_m=400", "dispatch.pruning=false"])
            print(row("D_w = 400 m, no pruning", m), flush=True)
            st = m["stats"]
            print(f"\nwithout pruning: {st['grid_candidates'] / st['requests']:.0f} vehicles scanned per request")
        print(f"\npeak RSS of the largest run: {m['peak_rss_mb']:,.0f} MB")


if __name__ == "__main__":
    main()
