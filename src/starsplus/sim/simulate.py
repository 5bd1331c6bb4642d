"""The simulation loop: time moves in rebalancing intervals of Δ seconds.

For each interval ``[kΔ, (k+1)Δ)``: take vehicles offline whose shift starts; hand the requests
whose decision time (request time + C_run) falls in the interval to the dispatcher; bring every
vehicle up to ``(k+1)Δ``; run the rebalancer on what was left unserved; rebuild the candidate
grid. After the last request every vehicle finishes its stop list. The loop itself knows no
strategy: dispatchers and rebalancers are plug-ins behind two protocols
(:class:`starsplus.dispatch.protocol.Dispatcher`, :class:`starsplus.dispatch.rebalance.Rebalancer`), and
the oracle is any :class:`starsplus.oracle.protocol.Oracle`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from starsplus._compile.ahead import CompileAhead, compile_ahead, is_cached
from starsplus.config import ScenarioConfig
from starsplus.dispatch.candidates import Grid, build_grid, grid_geometry
from starsplus.dispatch.insertion import SEARCHES
from starsplus.dispatch.protocol import Dispatcher
from starsplus.dispatch.rebalance import Rebalancer, make_rebalancer
from starsplus.dispatch.registry import make_dispatcher
from starsplus.dispatch.state import Simulation
from starsplus.errors import StarsError
from starsplus.model.fleet import (
    advance_all,
    assign_deactivate,
    ensure_log_space,
    finish,
    leg_lengths,
    log_order,
    new_fleet,
    new_requests,
    vehicle_legs,
)
from starsplus.model.layouts import (
    C_INVALID_TRANSITIONS,
    C_LOG_OVERFLOW,
    N_PARAMS,
    N_STATS,
    P_C1,
    P_C2,
    P_CRUN,
    P_INSERTION,
    P_MAX_EXTRA,
    P_MAX_TOTAL,
    P_VMAX,
    P_WALK,
    P_WALK_SPEED,
)
from starsplus.oracle.protocol import Oracle
from starsplus.oracle.walking import MeetingPoints, meeting_points
from starsplus.sim.checkpoint import Checkpoint
from starsplus.types import Network, Requests, max_speed_mps


def max_speed_bound(net: Network) -> float:
    """Largest great-circle speed of any edge (m/s): a sound bound for the pruning radius."""
    # 0.1% headroom covers the local projection's error against the great circle over a city
    return max_speed_mps(net) * 1.001 + 1e-9


MAX_VEHICLES_PER_NODE = 50


def check_fleet_fits(cfg: ScenarioConfig, net: Network) -> None:
    """A fleet larger than the network can hold (over 50 vehicles per node) is a config error."""
    if cfg.fleet.size > net.n_nodes * MAX_VEHICLES_PER_NODE:
        raise StarsError(f"fleet of {cfg.fleet.size:,} vehicles is larger than the network can hold "
                         f"({net.n_nodes:,} nodes, at most {MAX_VEHICLES_PER_NODE} vehicles per node)",
                         source="fleet.size")


def initial_positions(n_nodes: int, size: int, seed: int, origins: np.ndarray | None = None) -> np.ndarray:
    """Random but seeded initial nodes: uniform over the nodes (the paper: random intersections),
    or, given ``origins`` (``fleet.start = "demand"``), the origins of requests drawn uniformly
    with replacement, so the fleet starts spread like the demand."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xF1EE7]))
    if origins is not None and origins.size:
        return np.asarray(origins, np.int32)[rng.integers(0, origins.size, size=size)]
    return rng.integers(0, n_nodes, size=size).astype(np.int32)


def _grid(node_x: np.ndarray, node_y: np.ndarray, loc: np.ndarray, geom: np.ndarray) -> Grid:
    """The vehicles at nodes ``loc`` bucketed by the cells of ``geom``."""
    start, items = build_grid(node_x, node_y, loc, geom)
    return Grid(start, items, geom)


def _compile_ahead(sim: Simulation, dispatcher: Dispatcher, rebalancer: Rebalancer, net: Network,
                   t_first: float) -> CompileAhead:
    """On a first run, a second process compiles what the loop calls later (:mod:`starsplus._compile.ahead`).

    First what the dispatcher's ``warmup`` hook names (kernels it reaches late, compiled by
    signature), then, on the child's copy of the state: the rebalancer's kernels, the fleet update
    (after the rebalancer, so that the parent's dispatcher, which compiles ``advance`` early, has
    most likely put it in the cache by then), the last vehicles' runs and the vehicle table's
    distances. The loop waits for ``"advance"`` after the first dispatch, ``"finish"`` at the end.
    """
    warmup = getattr(dispatcher, "warmup", None)  # optional: dispatchers without it compile as they go
    first = warmup(sim) if warmup is not None else None
    f, rq = sim.fleet, sim.rq

    def rebalance() -> None:
        start, items = build_grid(sim.node_x, sim.node_y, f.loc, sim.grid.geom)
        sim.grid = sim.grid._replace(start=start, items=items)  # the parent builds its own after the fork
        # a few requests of the first interval count as unserved, so the rebalancer has targets
        rebalancer.rebalance(sim, t_first, 0, min(rq.time.shape[0], 16))

    def update() -> None:
        advance_all(f, rq, sim.time_to, sim.next_hop_to, t_first)
        build_grid(sim.node_x, sim.node_y, f.loc, sim.grid.geom)

    stages = [("dispatcher", first or (lambda: None)), ("rebalance", rebalance), ("advance", update),
              ("finish", lambda: finish(f, rq, sim.time_to, sim.next_hop_to)),
              ("legs", lambda: vehicle_legs(f, sim.next_hop_to, net.indptr, net.indices, net.length_m, log_order(f)))]
    return compile_ahead(stages, needed=first is not None or not (is_cached(advance_all) and is_cached(leg_lengths)))


def simulate(cfg: ScenarioConfig, net: Network, oracle: Oracle, requests: Requests,
             progress: Callable[[int, int, float], None] | None = None,
             mp: MeetingPoints | None = None, checkpoint: Checkpoint | None = None,
             dispatcher: Dispatcher | None = None, rebalancer: Rebalancer | None = None) -> Simulation:
    """Run the scenario; returns the final state (see :mod:`starsplus.rundir.write` for the files).

    ``dispatcher`` / ``rebalancer``: instances of the Protocols (:class:`~starsplus.dispatch.protocol.Dispatcher`,
    :class:`~starsplus.dispatch.rebalance.Rebalancer`) to run instead of the ones the config names.
    ``mp``: the meeting-point sets for ``constraints.max_walk_m`` (computed when not given).
    ``checkpoint``: save the loop's state there every so often, and resume from it when it holds
    this run's (:mod:`starsplus.sim.checkpoint`); the result is the same either way.
    """
    t_start = time.perf_counter()
    if mp is None:
        mp = meeting_points(net, cfg.constraints.max_walk_m, cache=cfg.network.cache_dir)
    check_fleet_fits(cfg, net)
    c = cfg.constraints
    time_to, next_hop_to = oracle.time_to, oracle.next_hop_to
    direct = oracle.travel_time(requests.origin, requests.destination)
    rq = new_requests(requests.request_time_s, requests.origin, requests.destination, requests.passengers,
                      direct, c.max_wait_s, c.max_total_delay_s)
    initial = initial_positions(net.n_nodes, cfg.fleet.size, cfg.fleet_seed,
                                requests.origin if cfg.fleet.start == "demand" else None)
    n_req = len(requests)
    fleet = new_fleet(np.full(cfg.fleet.size, cfg.fleet.capacity, np.int32), initial, cfg.dispatch.max_stops,
                      3 * n_req + 4 * cfg.fleet.size)
    node_x, node_y = net.projected()
    params = np.zeros(N_PARAMS)
    params[P_CRUN] = c.compute_delay_s
    params[P_C1] = cfg.dispatch.cost_drive
    params[P_C2] = cfg.dispatch.cost_hold
    params[P_MAX_EXTRA] = math.inf if c.max_extra_s is None else c.max_extra_s
    params[P_VMAX] = max_speed_bound(net)
    params[P_WALK] = c.max_walk_m
    params[P_WALK_SPEED] = c.walk_speed_mps
    params[P_MAX_TOTAL] = c.max_total_delay_s
    params[P_INSERTION] = float(SEARCHES[cfg.dispatch.insertion])
    dt = cfg.rebalance.interval_s
    # cells of about a third of the pruning radius keep the scanned area close to the circle
    geom = grid_geometry(node_x, node_y, max(200.0, params[P_VMAX] * c.max_wait_s / 3))
    # the grid of the initial positions is built once the process compiling ahead is forked (below)
    empty = Grid(np.zeros(int(geom[3]) * int(geom[4]) + 1, np.int64), np.zeros(0, np.int32), geom)
    sim = Simulation(fleet, rq, time_to, next_hop_to, node_x, node_y, empty,
                     params, np.zeros(N_STATS, np.int64), np.empty(cfg.fleet.size, np.int32), initial, mp)
    dispatcher = make_dispatcher(cfg) if dispatcher is None else dispatcher
    rebalancer = make_rebalancer(cfg, net.n_nodes, cfg.seed) if rebalancer is None else rebalancer
    decision = rq.time + c.compute_delay_s
    t_last = float(decision[-1]) if n_req else 0.0
    n_ticks = int(t_last // dt) + 1
    bounds = np.searchsorted(decision, np.arange(n_ticks + 1) * dt, side="left")
    bounds[-1] = n_req
    shifts = sorted(cfg.fleet.shifts, key=lambda s: s.start_s)
    shift_rng = np.random.default_rng(np.random.SeedSequence([cfg.fleet_seed, 0x5A1F7]))
    # Rows one interval can log: 3 per new request (pickup, dropoff, waypoint) plus, per vehicle,
    # every stop already in its list, a rebalancing trip and its waypoint, and shift rows.
    log_per_vehicle = cfg.dispatch.max_stops + 4
    t_setup = time.perf_counter()
    t_dispatch = t_advance = t_rebalance = 0.0
    k0 = 0
    saved = checkpoint.load(sim) if checkpoint is not None else None
    if saved is not None:  # the state of the loop at the start of interval k0, from an earlier process
        sim, loop = saved
        rq = sim.rq
        dispatcher, rebalancer, shifts, shift_rng = loop["dispatcher"], loop["rebalancer"], loop["shifts"], loop["rng"]
        k0, (t_dispatch, t_advance, t_rebalance) = loop["k"], loop["spent_s"]
    with _compile_ahead(sim, dispatcher, rebalancer, net, dt) as ahead:  # a first run: a second process compiles too
        if saved is None:
            sim.grid = _grid(node_x, node_y, initial, geom)
        for k in range(k0, n_ticks):
            t_lo, t_hi = k * dt, (k + 1) * dt
            lo, hi = int(bounds[k]), int(bounds[k + 1])
            sim.fleet = ensure_log_space(sim.fleet, 3 * (hi - lo) + log_per_vehicle * cfg.fleet.size)
            while shifts and shifts[0].start_s < t_hi:
                s = shifts.pop(0)
                for v in shift_rng.permutation(cfg.fleet.size)[: s.vehicles]:
                    assign_deactivate(sim.fleet, int(v), max(s.end_s, t_lo), t_lo)
            a = time.perf_counter()
            dispatcher.dispatch_window(sim, lo, hi, t_lo)
            b = time.perf_counter()
            if k == k0:
                ahead.wait("advance")  # the fleet update's and the rebalancer's kernels are in the cache now
            advance_all(sim.fleet, rq, time_to, next_hop_to, t_hi)
            c_ = time.perf_counter()
            rebalancer.rebalance(sim, t_hi, *(getattr(dispatcher, "decided", None) or (lo, hi)))
            sim.grid = _grid(node_x, node_y, sim.fleet.loc, geom)
            d = time.perf_counter()
            t_dispatch += b - a
            t_advance += c_ - b
            t_rebalance += d - c_
            if progress is not None:
                progress(hi, n_req, t_hi)
            if checkpoint is not None and k + 1 < n_ticks and checkpoint.due():
                checkpoint.save(sim, {"k": k + 1, "dispatcher": dispatcher, "rebalancer": rebalancer,
                                      "shifts": shifts, "rng": shift_rng,
                                      "spent_s": (t_dispatch, t_advance, t_rebalance)})
        dispatcher.close(sim)  # dispatchers that hold requests back (batch carry-over) settle them
        sim.fleet = ensure_log_space(sim.fleet, log_per_vehicle * cfg.fleet.size)
        ahead.wait("finish")
        finish(sim.fleet, rq, time_to, next_hop_to)
        ahead.wait()  # the vehicle table's kernels too, compiled while this process simulated
    if sim.fleet.counters[C_LOG_OVERFLOW]:
        raise StarsError(f"internal error: the stop log overflowed by {int(sim.fleet.counters[C_LOG_OVERFLOW])} rows")
    if sim.fleet.counters[C_INVALID_TRANSITIONS]:
        raise StarsError(f"internal error: {int(sim.fleet.counters[C_INVALID_TRANSITIONS])} invalid vehicle state transitions")
    sim.rebalanced = rebalancer.moved
    sim.timings = {"setup_s": t_setup - t_start, "dispatch_s": t_dispatch, "advance_s": t_advance,
                   "rebalance_s": t_rebalance, "simulate_s": time.perf_counter() - t_start, "ticks": n_ticks}
    if checkpoint is not None and checkpoint.resumed_at is not None:
        # simulate_s is this process's alone; the three steps' times include the earlier processes'
        sim.timings["resumed_at_tick"] = checkpoint.resumed_at
    sim.batch_log = list(dispatcher.batches)
    sim.limits_from = getattr(dispatcher, "limits_from", None)
    if sim.batch_log:  # the ILP: mean time of each step per batch, and how the solver did
        log = sim.batch_log
        steps = [k for k in log[0] if k.endswith("_s") and k != "t_decision_s"]
        sim.timings["ilp_step_mean_s"] = {k: float(np.mean([b[k] for b in log])) for k in steps}
        sim.timings["ilp_mip_gap_mean"] = float(np.mean([b["mip_gap"] for b in log]))
        sim.timings["ilp_not_optimal_batches"] = sum(b["ilp_status"] != "optimal" for b in log)
    batches = dispatcher.iterations
    if batches:  # batch dispatchers: the paper's t_iteration, computation time per batch
        sim.timings.update({"batches": len(batches), "t_iteration_mean_s": float(np.mean(batches)),
                            "t_iteration_max_s": float(np.max(batches))})
    return sim
