"""The metrics of a run still under way, from its checkpoint, beside finished runs on the same requests.

A whole day of the ILP at the paper's demand takes longer than a session on 2 cores. Its checkpoint
(``output.checkpoint_s``) holds every request's state at tick ``k``: a request whose pickup window
closed an hour before the checkpoint's clock is decided for good (picked up and dropped off, or
not), so the service and delays over those requests (the day's prefix) are the run's own, final
values. The same requests in finished whole-day runs (the same demand and seed: the heuristics'
cells) give the comparison on equal terms.

Usage (with the source of the commit that wrote the checkpoint first on PYTHONPATH)::

    python benchmarks/checkpoint_prefix.py CHECKPOINT RUN_DIR [RUN_DIR ...] [--margin-s 3600]

Prints one row per run: requests in the prefix, service %, t_wait, t_total, t_extra (s).
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np
import pandas as pd


def _load(path: Path) -> dict:
    class _U(pickle.Unpickler):
        def persistent_load(self, pid: object) -> None:  # the oracle's arrays are not in the file
            return None

    with open(path, "rb") as fh:
        return _U(fh).load()


def _row(name: str, served: np.ndarray, wait: np.ndarray, extra: np.ndarray) -> str:
    n = served.size
    return (f"{name:<58} {n:>8d} {100 * served.mean():8.2f} {np.nanmean(wait[served]):8.1f} "
            f"{np.nanmean((wait + extra)[served]):8.1f} {np.nanmean(extra[served]):8.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("runs", type=Path, nargs="*")
    ap.add_argument("--margin-s", type=float, default=3600.0,
                    help="requests whose latest pickup is this long before the checkpoint's clock")
    ap.add_argument("--interval-s", type=float, default=30.0, help="the run's dispatch interval (Δ)")
    ap.add_argument("--start-s", type=float, default=0.0, help="the clock at tick 0 (the demand window's start)")
    args = ap.parse_args()
    data = _load(args.checkpoint)
    sim, loop = data["sim"], data["loop"]
    rq = sim.rq
    clock = args.start_s + float(loop["k"]) * args.interval_s
    final = rq.latest_pickup <= clock - args.margin_s
    status = rq.status[final]
    if np.any(status == 2):  # ONBOARD: the margin is too short for some ride
        raise SystemExit("riders of the prefix are still on board: raise --margin-s")
    served = status == 3  # DELIVERED
    wait = (rq.board_time - rq.time)[final]
    extra = ((rq.drop_time - rq.board_time) - rq.direct)[final]
    last = float(rq.time[final].max())
    print(f"checkpoint at tick {loop['k']} ({clock / 3600:.2f} h); prefix: requests until {last / 3600:.2f} h")
    print(f"{'run':<58} {'requests':>8} {'service':>8} {'t_wait':>8} {'t_total':>8} {'t_extra':>8}")
    print(_row(f"{args.checkpoint.parent.name} (checkpoint)", served, wait, extra))
    times = rq.time[final]
    for run in args.runs:
        df = pd.read_parquet(run / "requests.parquet").sort_values("request_time", kind="stable")
        df = df[df.request_time <= last]  # the same requests (ties in time may come in another order)
        # (direct_time_s is not compared: in RPMP it is the chosen points' pickup -> dropoff time)
        if len(df) != final.sum() or not np.array_equal(df.request_time.to_numpy(), times):
            raise SystemExit(f"{run}: not the checkpoint's requests (another demand or seed)")
        s = (df.status == "served").to_numpy()
        print(_row(run.name, s, df.wait_s.to_numpy(), df.extra_s.to_numpy()))


if __name__ == "__main__":
    main()
