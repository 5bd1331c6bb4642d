"""How cost grows (issue 14, item 6): requests/s and peak memory against fleet, demand and network.

Around one base point (the Manhattan Sunday graph, 1000 vehicles, the real demand, one window of
the day), one axis moves at a time:

* fleet: 1000, 2000, 5000, 10000 vehicles;
* demand: 1x, 2x, 3.5x, 7x the real trips (``demand.scale``, resampled copies);
* network: Manhattan (4,091 nodes, matrix), the five boroughs (``nyc_dimacs``, 57,387 nodes,
  cover cache) and the whole DIMACS NY graph (``dimacs_ny``, 264,346 nodes, cover cache), the
  same Manhattan trips snapped onto each;

each for RP and RPMP (``--walk``, 400 m). ``--grid`` runs every combination instead. Each point
is a fresh ``starsplus run`` process on warm caches (one warm-up run per network and mode compiles
the kernels and builds its caches first; a network whose cache is not built yet is built then, which
for the whole DIMACS graph takes about half an hour: ``--networks`` leaves it out). Per point:
requests, service rate, ``t_exe`` (the simulation, s), wall time of the process, requests/s of
the simulation (requests / ``t_exe``) and end to end (requests / wall), and the process's peak
RSS (MB, from ``wait4``). Results go to ``--out`` as JSON lines, appended as they finish (a
point already there is not run again, so a killed sweep resumes), and ``--plot`` draws them.

Usage::

    python benchmarks/cost_sweep.py --window 17:00 18:00 --out docs/figures/cost_sweep.jsonl
    python benchmarks/cost_sweep.py --networks manhattan nyc_dimacs ...   # leave the big graph out
    python benchmarks/cost_sweep.py --plot docs/figures/cost_sweep.jsonl  # the figure only
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_name

FLEETS = (1000, 2000, 5000, 10000)
DEMANDS = (1.0, 2.0, 3.5, 7.0)
NETWORKS = {"manhattan": "manhattan_sunday", "nyc_dimacs": "nyc_dimacs", "dimacs_ny": "dimacs_ny"}
NODES = {"manhattan": 4091, "nyc_dimacs": 57387, "dimacs_ny": 264346}
BASE = {"fleet": 1000, "demand": 1.0, "network": "manhattan"}


def points(networks: list[str], walks: list[float], grid: bool, axes: tuple[str, ...] = ("fleet", "demand", "network"),
           base_network: str = "manhattan") -> list[dict]:
    """The sweep's points: one axis at a time around ``BASE`` (those of ``axes``), or every combination.

    ``base_network`` moves the base point's network (the fleet and demand axes then run there).
    """
    base = {**BASE, "network": base_network}
    out: list[dict] = []
    for walk in walks:
        if grid:
            combos = itertools.product(FLEETS, DEMANDS, networks)
            out += [{"fleet": f, "demand": d, "network": n, "walk_m": walk} for f, d, n in combos]
            continue
        row = [{**base, "fleet": f} for f in FLEETS] * ("fleet" in axes)
        row += [{**base, "demand": d} for d in DEMANDS] * ("demand" in axes)
        row += [{**base, "network": n} for n in networks] * ("network" in axes)
        for p in row:
            q = {**p, "walk_m": walk}
            if q not in out and q["network"] in networks:
                out.append(q)
    return out


def key(p: dict, window, sets) -> tuple:
    return p["fleet"], p["demand"], p["network"], p["walk_m"], tuple(window), tuple(sets)


def run_point(p: dict, window: tuple[str, str], out_dir: Path, extra: list[str]) -> dict:
    """One ``starsplus run`` process for point ``p``: its metrics, wall time and peak RSS."""
    sets = [f"demand.start={window[0]}", f"demand.end={window[1]}", f"fleet.size={p['fleet']}",
            f"demand.scale={p['demand']}", f"constraints.max_walk_m={p['walk_m']}", *extra]
    cmd = [sys.executable, "-m", "starsplus.cli", "run", NETWORKS[p["network"]], "--out", str(out_dir),
           "--no-progress", "--json"] + [x for s in sets for x in ("--set", s)]
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage: its peak RSS alone
        wall = time.perf_counter() - t0
        out.seek(0), err.seek(0)
        stdout, stderr = out.read(), err.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{stderr[-2000:]}")
    m = json.loads(stdout)
    return {**p, "n_requests": m["n_requests"], "service_rate_pct": round(m["service_rate_pct"], 2),
            "t_exe_s": round(m["t_exe_s"], 2), "wall_s": round(wall, 2),
            "req_per_s": round(m["n_requests"] / m["t_exe_s"], 1),
            "req_per_s_end_to_end": round(m["n_requests"] / wall, 1), "peak_rss_mb": round(usage.ru_maxrss / 1024)}


def plot(rows: list[dict], path: Path) -> None:
    """Requests/s (simulation) and peak RSS against each axis, RP and RPMP, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = (("fleet", "vehicles", lambda r: r["demand"] == BASE["demand"]),  # a line per network
            ("demand", "demand (x the real trips)", lambda r: r["fleet"] == BASE["fleet"]
             and r["network"] == BASE["network"]),
            ("network", "network nodes", lambda r: r["fleet"] == BASE["fleet"] and r["demand"] == BASE["demand"]))
    spread = any('fleet.start="demand"' in r.get("sets", []) for r in rows)
    fig, ax = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for col, (axis, label, on_axis) in enumerate(axes):
        nets = sorted({r["network"] for r in rows}, key=NODES.get) if axis == "fleet" else [None]
        for walk, window, sets, net in sorted({(r["walk_m"], tuple(r["window"]), tuple(r.get("sets", [])), n)
                                               for r in rows for n in nets}, key=str):
            sel = sorted((r for r in rows if r["walk_m"] == walk and tuple(r["window"]) == window
                          and tuple(r.get("sets", [])) == sets and on_axis(r) and net in (None, r["network"])),
                         key=lambda r: NODES[r["network"]] if axis == "network" else r[axis])
            if len(sel) < 2 or (axis == "network" and spread and 'fleet.start="demand"' not in sets):
                continue  # across networks, a fleet spread over the five boroughs is mostly stranded
            x = [NODES[r["network"]] if axis == "network" else r[axis] for r in sel]
            span = "whole day" if window == ("00:00", "24:00") else "-".join(window)
            name = f"{'RP' if walk == 0 else f'RPMP {walk:g} m'}, {span}" + "".join(f", {x}" for x in sets)
            name += f", {net}" if net not in (None, BASE["network"]) else ""
            ax[0, col].plot(x, [r["req_per_s"] for r in sel], "o-", label=name)
            ax[1, col].plot(x, [r["peak_rss_mb"] for r in sel], "o-", label=name)
        ticks = sorted({NODES[r["network"]] if axis == "network" else r[axis] for r in rows if on_axis(r)})
        for row in (0, 1):
            ax[row, col].set_xscale("log")
            ax[row, col].set_xticks(ticks, [f"{t:,g}" for t in ticks])
            ax[row, col].minorticks_off()
            ax[row, col].grid(True, alpha=0.3)
            ax[row, col].set_xlabel(label)
        ax[0, col].set_yscale("log")
        ax[1, col].set_ylim(bottom=0)
        ax[0, col].set_ylabel("requests/s (simulation, t_exe)")
        ax[1, col].set_ylabel("peak RSS, MB")
        ax[0, col].legend(fontsize=8)
    fig.suptitle(f"starsplus cost sweep ({cpu_name()}, {os.cpu_count()} cores)")
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", nargs=2, default=("17:00", "18:00"), help="demand window, HH:MM HH:MM")
    ap.add_argument("--networks", nargs="*", default=list(NETWORKS), choices=list(NETWORKS))
    ap.add_argument("--walk", type=float, default=400.0, help="RPMP's D_w, metres (RP is always run)")
    ap.add_argument("--grid", action="store_true", help="every combination, not one axis at a time")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="config overrides of every point")
    ap.add_argument("--base-network", default=BASE["network"], choices=list(NETWORKS),
                    help="the base point's network: the fleet and demand axes run on it")
    ap.add_argument("--axes", nargs="*", default=["fleet", "demand", "network"], choices=["fleet", "demand", "network"])
    ap.add_argument("--out", type=Path, default=Path("docs/figures/cost_sweep.jsonl"))
    ap.add_argument("--plot", type=Path, help="draw this results file (next to it, .png) and run nothing")
    a = ap.parse_args()
    if a.plot:
        plot([json.loads(x) for x in a.plot.read_text().splitlines() if x.strip()], a.plot.with_suffix(".png"))
        return
    lines = a.out.read_text().splitlines() if a.out.exists() else []
    done = {key(r, r["window"], r.get("sets", [])) for r in map(json.loads, filter(str.strip, lines))}
    todo = [p for p in points(a.networks, [0.0, a.walk], a.grid, tuple(a.axes), a.base_network)
            if key(p, a.window, a.sets) not in done]
    print(f"# {cpu_name()}, {os.cpu_count()} cores; {len(todo)} points to run, {len(done)} done", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        warm = set()
        for i, p in enumerate(todo):
            if (p["network"], p["walk_m"]) not in warm:  # compile the mode's kernels, build the caches, untimed
                run_point({**p, "fleet": 1000, "demand": 1.0}, ("00:00", "00:10"), Path(tmp) / "warm", a.sets)
                warm.add((p["network"], p["walk_m"]))
            r = run_point(p, tuple(a.window), Path(tmp) / f"p{i}", a.sets)
            r.update(window=list(a.window), sets=a.sets, cpu=cpu_name())
            with a.out.open("a") as fh:
                fh.write(json.dumps(r) + "\n")
            print(json.dumps(r), flush=True)
    rows = [json.loads(x) for x in a.out.read_text().splitlines() if x.strip()]
    plot(rows, a.out.with_suffix(".png"))


if __name__ == "__main__":
    main()
