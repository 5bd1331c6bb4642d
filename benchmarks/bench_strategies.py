"""Strategies (issue 4, partly): STaRS+, USTaRS+, WSTaRS+ x RP / RPMP on the real Manhattan Sunday.

Prints the paper's Table "Comparing STaRS+ and ILP-method" columns with our values, the paper's
beside them (from ../shared/paper/tables.json when present).

Usage: python benchmarks/bench_strategies.py [--set key=value ...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COLS = ["service_rate_pct", "t_wait_s", "t_total_s", "t_extra_s", "w_pick_m", "w_drop_m", "w_total_m", "vmt_mi",
        "vmt_plus_d_hold_mi", "t_iteration_s", "t_exe_s", "bph", "occ"]
NAMES = {"stars+": "STaRS+", "ustars+": "USTaRS+", "wstars+": "WSTaRS+"}


def run(out: Path, sets: list[str]) -> dict:
    cmd = [sys.executable, "-m", "starsplus.cli", "run", "manhattan_sunday",
           "--out", str(out), "--no-progress", "--json"] + [x for s in sets for x in ("--set", s)]
    return json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4f}" if abs(v) < 0.1 else f"{v:,.2f}"
    return str(v)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", dest="sets", action="append", default=[])
    a = ap.parse_args()
    paper = {}
    tables = ROOT.parent / "shared" / "paper" / "tables.json"
    if tables.exists():
        paper = json.loads(tables.read_text())["strategies_manhattan"]
    print("| service | model | " + " | ".join(COLS) + " |")
    print("|---" * (len(COLS) + 2) + "|")
    with tempfile.TemporaryDirectory() as tmp:
        for service, walk in (("RP", 0), ("RPMP", 400)):
            for strategy in NAMES:
                m = run(Path(tmp) / f"{service}{strategy}", a.sets + [f"constraints.max_walk_m={walk}",
                                                                       f'dispatch.strategy="{strategy}"'])
                if walk == 0:
                    for k in ("w_pick_m", "w_drop_m", "w_total_m", "vmt_plus_d_hold_mi"):
                        m[k] = None
                print(f"| {service} | {NAMES[strategy]} (ours) | " + " | ".join(fmt(m.get(c)) for c in COLS) + " |",
                      flush=True)
                ref = paper.get(service, {}).get(NAMES[strategy])
                if ref:
                    print(f"| {service} | {NAMES[strategy]} (paper) | " + " | ".join(fmt(x) for x in ref) + " |")


if __name__ == "__main__":
    main()
