"""starsplus against ridepy on the same instance, side by side in one run (issue 32).

ridepy (https://github.com/PhysicsOfMobility/ridepy) is the closest open simulator: vehicles with
stop lists, insertion dispatchers in C++, a graph space. This script builds one instance, runs it
in both, and prints each one's simulation time:

* the instance: the Manhattan Sunday graph (``manhattan_sunday``, 4,091 nodes, edge times in
  seconds), the real trips of one window of the day (``--window``), the fleet at the nodes where
  starsplus starts it (``vehicles.parquet``'s ``initial_node``), capacity 4, one passenger each;
* the constraints as time windows: pickup by ``t + T_wait`` and dropoff by
  ``t + tt(o, d) + T_total`` (300 and 600 s), the request decided when it arrives;
* starsplus: STaRS+ RP (``dispatch.strategy = "stars+"``) with ``rebalance.strategy = "none"`` and
  ``constraints.compute_delay_s = 0`` (ridepy has neither); its time is the simulation's
  ``t_exe_s`` (the loop, not loading the network, the demand or the oracle), after a short run of
  the same scenario in the same process (so that no kernel is compiled or loaded in the timed one);
* ridepy: ``SlowSimpleFleetState`` with the Cython ``VehicleState``, the C++
  ``BruteForceTotalTravelTimeMinimizingDispatcher`` and the C++ ``Graph`` space (Boost Dijkstra
  with an LRU cache of shortest-path trees); its time is exhausting ``simulate(requests)``. Its
  cache of trees is filled first, untimed, from every node, so it queries a table as starsplus does.

The two differ in the objective (ridepy adds the least total travel time; STaRS+ ranks by the
paper's cost, with great-circle pruning) and so in what they serve; both numbers are printed.
ridepy needs its own environment (``--ridepy-python``): it is an sdist whose C++ core needs the
Boost headers, which the ``boost-headers`` wheel provides::

    python -m venv /tmp/rpvenv && /tmp/rpvenv/bin/pip install boost-headers
    CPLUS_INCLUDE_PATH=$(/tmp/rpvenv/bin/python -c "import boost_headers, os; \\
        print(os.path.join(os.path.dirname(boost_headers.__file__), 'include'))") \\
        /tmp/rpvenv/bin/pip install ridepy==2.10.1
    python benchmarks/bench_ridepy.py --ridepy-python /tmp/rpvenv/bin/python --fleets 1000 10000

This file is also ridepy's worker (``--worker INSTANCE.npz``, run by the ridepy interpreter): that
part imports only NumPy and ridepy.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def ridepy_worker(path: Path) -> dict:
    """Run the instance in ``path`` (an ``.npz``) in ridepy; its counts and seconds."""
    from ridepy.data_structures_cython import LocType, TransportationRequest
    from ridepy.fleet_state import SlowSimpleFleetState
    from ridepy.util.dispatchers_cython import BruteForceTotalTravelTimeMinimizingDispatcher
    from ridepy.util.spaces_cython import Graph
    from ridepy.vehicle_state_cython import VehicleState

    x = np.load(path)
    n = int(x["n_nodes"])
    t0 = time.perf_counter()
    space = Graph(vertices=list(range(n)), edges=list(zip(x["u"].tolist(), x["v"].tolist())),
                  weights=x["w"].tolist(), velocity=1.0)
    for s in range(n):  # fill the cache of shortest-path trees, one per source node
        space.t(s, (s + 1) % n)
    warm_s = time.perf_counter() - t0
    times, o, d, direct = x["t"], x["o"], x["d"], x["direct"]
    wait, total = float(x["max_wait_s"]), float(x["max_total_delay_s"])
    requests = [TransportationRequest(request_id=i, creation_timestamp=float(times[i]), origin=int(o[i]),
                                      destination=int(d[i]), pickup_timewindow_min=float(times[i]),
                                      pickup_timewindow_max=float(times[i]) + wait,
                                      delivery_timewindow_min=float(times[i]),
                                      delivery_timewindow_max=float(times[i] + direct[i]) + total)
                for i in range(len(times))]
    start = x["start"]
    fleet = SlowSimpleFleetState(initial_locations={k: int(start[k]) for k in range(len(start))},
                                 seat_capacities=int(x["capacity"]), space=space,
                                 dispatcher=BruteForceTotalTravelTimeMinimizingDispatcher(LocType.INT),
                                 vehicle_state_class=VehicleState)
    t1 = time.perf_counter()
    accepted = rejected = 0
    for ev in fleet.simulate(requests):
        kind = ev["event_type"] if isinstance(ev, dict) else type(ev).__name__
        accepted += kind == "RequestAcceptanceEvent"
        rejected += kind == "RequestRejectionEvent"
    sim_s = time.perf_counter() - t1
    return {"n_requests": len(requests), "accepted": accepted, "rejected": rejected,
            "service_rate_pct": round(100.0 * accepted / max(len(requests), 1), 2),
            "t_exe_s": round(sim_s, 3), "warm_s": round(warm_s, 2)}


def _plus_minutes(hhmm: str, minutes: int) -> str:
    h, m = map(int, hhmm.split(":"))
    t = h * 60 + m + minutes
    return f"{t // 60:02d}:{t % 60:02d}"


def instance(fleet: int, window: tuple[str, str], out: Path) -> tuple[Path, dict]:
    """Run starsplus on the instance and write it for ridepy; the instance's path and starsplus's row."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from starsplus.api import Scenario, build_oracle, load_demand, simulate

    sc = Scenario.builtin("manhattan_sunday", {
        "demand.start": window[0], "demand.end": window[1], "fleet.size": fleet,
        "rebalance.strategy": "none", "constraints.compute_delay_s": 0.0, "constraints.max_walk_m": 0.0})
    network, requests = load_demand(sc)
    oracle = build_oracle(sc, network)
    # a short run first, untimed, so that the timed one loads no kernel (ridepy's is compiled ahead)
    simulate(sc.with_overrides({"demand.end": _plus_minutes(window[0], 2)}), progress=False)
    res = simulate(sc, network=network, requests=requests, oracle=oracle, progress=False)
    cons = sc.config.constraints
    n = network.n_nodes
    graph = csr_matrix((network.travel_time_s, network.indices, network.indptr), shape=(n, n))
    sources, inv = np.unique(requests.origin, return_inverse=True)
    direct = dijkstra(graph, indices=sources)[inv, requests.destination]
    start = res.vehicles.sort_values("vehicle_id")["initial_node"].to_numpy()
    path = out / f"instance_{fleet}.npz"
    np.savez(path, n_nodes=n, u=network.edge_sources, v=network.indices, w=network.travel_time_s,
             t=requests.request_time_s, o=requests.origin, d=requests.destination, direct=direct,
             start=start, capacity=sc.config.fleet.capacity, max_wait_s=cons.max_wait_s,
             max_total_delay_s=cons.max_total_delay_s)
    m = res.metrics
    return path, {"n_requests": int(m["n_requests"]), "service_rate_pct": round(m["service_rate_pct"], 2),
                  "t_exe_s": round(res.run_info["timings_s"]["simulate_s"], 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--ridepy-python", default=sys.executable, help="an interpreter with ridepy installed")
    ap.add_argument("--fleets", type=int, nargs="+", default=[1000])
    ap.add_argument("--window", nargs=2, default=("17:00", "18:00"), help="demand window, HH:MM HH:MM")
    ap.add_argument("--out", type=Path, help="append the rows here as JSON lines")
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(ridepy_worker(a.worker)))
        return
    sys.path.insert(0, str(Path(__file__).parent))
    from _machine import cpu_name

    print(f"# {cpu_name()}; window {a.window[0]}-{a.window[1]} of the Manhattan Sunday", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for fleet in a.fleets:
            path, ours = instance(fleet, tuple(a.window), Path(tmp))
            out = subprocess.run([a.ridepy_python, __file__, "--worker", str(path)], capture_output=True,
                                 text=True)
            if out.returncode != 0:
                raise SystemExit(f"ridepy failed:\n{out.stderr[-3000:]}")
            theirs = json.loads(out.stdout.strip().splitlines()[-1])
            row = {"fleet": fleet, "window": list(a.window), "cpu": cpu_name(), "starsplus": ours,
                   "ridepy": theirs, "speedup": round(theirs["t_exe_s"] / max(ours["t_exe_s"], 1e-9), 1)}
            print(json.dumps(row), flush=True)
            if a.out:
                with a.out.open("a") as fh:
                    fh.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
