"""Where the ILP baseline's batch time goes: per-step means and maxima from ``batches.parquet``.

Runs the ILP dispatcher (with the paper's rebalancing LP) on a window of the real Sunday, or reads
finished run directories, and prints, per run: batches, mean and max batch time (s), the mean of
each step (candidates, RV, RR, RTV, ILP, apply), the ILP's statuses, and whether the run passes
the audit. Issue 14's target: mean at most 10 s and no batch over the 30 s window (00:00-02:00,
3.5x demand, 1000 vehicles, D_w = 400 m).

Usage::

    python benchmarks/ilp_batches.py --end 00:30 --scale 3.5 --walk 400 --out /tmp/ilp   # run, then summarise
    python benchmarks/ilp_batches.py --read RUN_DIR [RUN_DIR ...]                          # summarise only
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd
from _machine import cpu_name

from starsplus.audit.runner import audit_run
from starsplus.config import load_config
from starsplus.run.scenario import run_scenario

STEPS = ("candidates_s", "rv_s", "rr_s", "rtv_s", "ilp_s", "apply_s")


def summary(run: Path) -> dict:
    """Batch-time figures of one ILP run directory."""
    b = pd.read_parquet(run / "batches.parquet")
    metrics = json.loads((run / "metrics.json").read_text())
    out = {"run": str(run), "batches": len(b), "mean_s": round(float(b["total_s"].mean()), 2),
           "max_s": round(float(b["total_s"].max()), 2), "over_30_s": int((b["total_s"] > 30).sum()),
           "served_pct": round(float(metrics["service_rate_pct"]), 2), "n_served": int(metrics["n_served"])}
    out.update({f"mean_{s}": round(float(b[s].mean()), 2) for s in STEPS})
    out["ilp_status"] = b["ilp_status"].value_counts().to_dict()
    out["audit_ok"] = bool(audit_run(run).ok)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--read", nargs="*", type=Path, help="summarise these run directories, run nothing")
    ap.add_argument("--start", default="00:00")
    ap.add_argument("--end", default="02:00")
    ap.add_argument("--scale", type=float, default=3.5)
    ap.add_argument("--walk", type=float, default=400.0, help="D_w in metres (0: RP)")
    ap.add_argument("--set", action="append", default=[], help="further config overrides, key=value")
    ap.add_argument("--out", type=Path, default=Path("/tmp/ilp-batches"))
    a = ap.parse_args()
    runs = a.read
    if not runs:
        cfg, base = load_config("manhattan_sunday", [
            f'demand.start="{a.start}"', f'demand.end="{a.end}"', f"demand.scale={a.scale}",
            f"constraints.max_walk_m={a.walk}", 'dispatch.strategy="ilp"', 'rebalance.strategy="lp"', *a.set])
        run_scenario(cfg, base, a.out)
        runs = [a.out]
    print(f"# {cpu_name()}")
    for run in runs:
        print(json.dumps(summary(run)))


if __name__ == "__main__":
    main()
