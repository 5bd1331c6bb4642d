"""One run, in memory: config -> network -> oracle -> demand -> simulate.

:func:`simulate_scenario` returns the final state and what ``run.json`` holds; the tables are made
by :mod:`starsplus.run.tables` and written by :mod:`starsplus.rundir.write` (the sim layer writes
no files).
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from starsplus import __version__
from starsplus.config import ScenarioConfig
from starsplus.datadir import resolve_path
from starsplus.diskcache import file_sha256
from starsplus.errors import StarsError
from starsplus.inputs.demand import load_demand
from starsplus.inputs.network import load_network
from starsplus.inputs.scaling import same_od_share, scale_demand
from starsplus.inputs.synthetic import gravity_demand, manhattan_grid
from starsplus.model.layouts import P_VMAX, STAT_NAMES, named
from starsplus.oracle.matrix import MatrixOracle
from starsplus.oracle.select import make_oracle
from starsplus.oracle.walking import estimate_entries, meeting_points
from starsplus.oracle.walknet import WalkNetwork, link_walk_network
from starsplus.dispatch.protocol import Dispatcher
from starsplus.dispatch.registry import DISPATCHERS
from starsplus.sim.checkpoint import Checkpoint, run_key
from starsplus.dispatch.rebalance import REBALANCERS, Rebalancer
from starsplus.sim.inputcheck import demand_lines, dropped_warning, network_lines
from starsplus.sim.limits import check_run_fits
from starsplus.dispatch.state import Simulation
from starsplus.sim.simulate import check_fleet_fits, simulate
from starsplus.types import Network, Requests

if TYPE_CHECKING:  # for the hints only: the cover cache's modules load on use
    from starsplus.oracle.cover.store import CoverOracle


def _path(value: str | None, base: Path, cfg: ScenarioConfig, key: str) -> Path:
    if value is None:  # not reached: the config's validators require every path that is read
        raise StarsError(f"{key} is not set", source=key)
    p = resolve_path(value, base=base, data=cfg.data_dir)
    if not p.exists():
        raise StarsError(f"file or folder not found: {p}", source=key)
    return p


def input_files(cfg: ScenarioConfig, base: Path) -> dict[str, Path]:
    """The files a scenario reads, by config key (``network.path``, ``network.clip``, ``demand.path``,
    ``demand.nodes``, ``demand.compose.records`` and ``.zones``), each resolved and checked to exist;
    none for synthetic inputs."""
    nc, dc = cfg.network, cfg.demand
    base_format = dc.compose.base_format if dc.compose else dc.format
    keys = {"network.path": nc.path if nc.format != "synthetic" else None, "network.clip": nc.clip,
            "demand.path": dc.path if dc.format != "synthetic" else None,
            "demand.nodes": dc.nodes if base_format in ("nodes", "fleetpy") else None,
            "demand.compose.records": dc.compose.records if dc.compose else None,
            "demand.compose.zones": dc.compose.zones if dc.compose else None,
            "walk.path": cfg.walk.path if cfg.walk else None}
    return {k: _path(v, base, cfg, k) for k, v in keys.items() if v}


def load_network_of(cfg: ScenarioConfig, base: Path, files: list[Path] | None = None) -> Network:
    """The scenario's network: loaded (or generated), clipped when asked; appends the files read."""
    files = [] if files is None else files
    paths = input_files(cfg, base)
    nc = cfg.network
    if nc.format == "synthetic":
        net = manhattan_grid(n_avenues=nc.n_avenues, n_streets=nc.n_streets, seed=cfg.seed, speed_mph=nc.speed_mph)
    else:
        files.append(paths["network.path"])
        net = load_network(paths["network.path"], nc.format, speed_mph=nc.speed_mph, weights=nc.weights, day=nc.day,
                           hour=nc.hour, missing_times=nc.missing_times, min_edge_time_s=nc.min_edge_time_s,
                           columns=nc.columns, crs=nc.crs, stop_only=nc.stop_only)
    if nc.clip:
        from starsplus.inputs.clip import clip_network, polygon_file_parts, read_polygons

        files += polygon_file_parts(paths["network.clip"])  # a shapefile's .dbf and .prj too
        net = clip_network(net, read_polygons(paths["network.clip"], nc.clip_names, nc.clip_field),
                           name=f"{net.name}-clipped", buffer_m=nc.clip_buffer_m)
    return net


def walk_network_of(cfg: ScenarioConfig, base: Path, net: Network,
                    files: list[Path] | None = None) -> WalkNetwork | None:
    """The scenario's own walking network (``[walk]``), linked to ``net``'s nodes; None without one
    (RPMP then walks on the driving network made undirected). Appends the file read."""
    wc = cfg.walk
    if wc is None:
        return None
    path = input_files(cfg, base)["walk.path"]
    if files is not None:
        files.append(path)
    # walking: lengths only; times are not used (speed keeps the file's times from being required)
    walk = load_network(path, wc.format, weights="speed", columns=wc.columns, crs=wc.crs, osm_mode="walk")
    return link_walk_network(net, walk, wc.max_link_m)


def zones_of(cfg: ScenarioConfig, base: Path) -> Path | None:
    """The taxi-zone shapefile when the cover cache is partitioned by zones."""
    nc = cfg.network
    if nc.oracle == "matrix" or nc.cache_partition != "zones":
        return None
    return _path(nc.cache_zones, base, cfg, "network.cache_zones")


def oracle_of(cfg: ScenarioConfig, base: Path, net: Network,
              progress: Callable[[int, int], None] | None = None, cluster: Any = None) -> MatrixOracle | CoverOracle:
    """The scenario's distance oracle on ``net`` (its ``[network]`` oracle keys), from the disk cache when there.

    ``progress(done, total)`` is called as cover-cache partitions are built; ``cluster`` (a Dask
    scheduler address or client) builds them there instead of in local processes.
    """
    nc = cfg.network
    return make_oracle(net, nc.oracle, cache=nc.cache_dir, max_memory_gb=nc.max_memory_gb,
                       partition_size=nc.cache_partition_size, min_len=nc.cache_min_len, jobs=nc.cache_jobs,
                       direction=nc.cache_direction, zones=zones_of(cfg, base), progress=progress,
                       cluster=cluster)


def _load_file_demand(cfg: ScenarioConfig, fmt: str, p: Path, net: Network, paths: dict[str, Path],
                      files: list[Path], window: bool = True) -> Requests:
    """Requests of a demand file in ``fmt`` with the ``[demand]`` keys (window, snapping, cleaning)."""
    dc = cfg.demand
    bounds = {"start": dc.start, "end": dc.end} if window else {}
    snap = {"max_snap_m": dc.max_snap_m}
    opts: dict[str, Any]  # the loader's options (see load_demand)
    if dc.crs is not None and fmt not in ("tlc", "fleetpy"):
        raise StarsError(f"demand.crs applies to the tlc and fleetpy layouts (coordinates), not {fmt!r}",
                         source="demand.crs")
    if fmt == "tlc":
        opts = dict(bounds, **snap, passengers=dc.passengers, max_duration_s=dc.max_duration_s,
                    max_speed_mps=dc.max_speed_mps, seed=cfg.seed, columns=dc.columns, crs=dc.crs)
    elif fmt == "nodes":
        nodes = paths["demand.nodes"]
        files.append(nodes)
        opts = dict(bounds, **snap, nodes_path=nodes, time_unit=dc.time_unit, time_jitter_s=dc.time_jitter_s,
                    seed=cfg.seed, columns=dc.columns)
    elif fmt == "fleetpy":
        nodes_path = paths.get("demand.nodes")
        if nodes_path is None and "network.path" in paths and cfg.network.format in ("fleetpy", "auto"):
            from starsplus.inputs.fleetpy import fleetpy_base

            try:  # the FleetPy network's own node table: requests at its stop-only nodes are placed by it
                nodes_path = fleetpy_base(paths["network.path"]) / "nodes.csv"
            except StarsError:
                nodes_path = None
        if nodes_path is not None:
            files.append(nodes_path)
        opts = dict(bounds, **snap, nodes_path=nodes_path, passengers=dc.passengers, columns=dc.columns,
                    crs=dc.crs or cfg.network.crs)
    else:
        opts = dict(bounds, passengers=dc.passengers, columns=dc.columns)
    req = load_demand(p, fmt, net, **opts)
    if fmt == "nodes" and dc.passengers == "file":
        raise StarsError("node trip tables carry no passenger counts; use passengers = 'one'", source="demand.passengers")
    return req


def _composite_day(cfg: ScenarioConfig, net: Network, paths: dict[str, Path], files: list[Path]) -> Requests:
    """The composite day of ``[demand.compose]`` (:func:`starsplus.inputs.compose.compose_day`)."""
    from starsplus.inputs.compose import compose_day, node_zones, window

    cc = cfg.demand.compose
    assert cc is not None  # the config requires it for format = "composite"
    # the window (demand.start / end) is the composed day's, not the base day's
    base_day = _load_file_demand(cfg, cc.base_format, paths["demand.path"], net, paths, files, window=False)
    rec_path, zones_path = paths["demand.compose.records"], paths["demand.compose.zones"]
    files += [rec_path, zones_path]
    # the records give zones and group sizes only: all of them, whatever their hour
    records = _load_file_demand(cfg, "tlc", rec_path, net, paths, files, window=False)
    sources = {"base day": paths["demand.path"], "records": rec_path, "zones": zones_path}
    if cc.base_format == "nodes":
        sources["base day nodes"] = paths["demand.nodes"]
    req = compose_day(net, base_day, records, node_zones(net, zones_path), counts=cc.counts,
                      base_region=cc.base_region, outbound=cc.outbound, seed=cfg.seed, sources=sources)
    req.cleaning["composite"]["base_day_cleaning"] = base_day.cleaning
    req.cleaning["composite"]["records_cleaning"] = records.cleaning
    return window(req, cfg.demand.start, cfg.demand.end)


def load_inputs(cfg: ScenarioConfig, base: Path, net: Network | None = None) -> tuple[Network, Requests, list[Path]]:
    """The network and the requests of a scenario, with the input files used (``net``: the network
    already loaded; its files are then not listed)."""
    files: list[Path] = []
    net = load_network_of(cfg, base, files) if net is None else net
    dc = cfg.demand
    if dc.format == "synthetic":
        if dc.start is not None or dc.end is not None:  # ignoring them would be silently wrong
            raise StarsError("demand.start / demand.end select a window of a demand file; the synthetic demand is "
                             "generated over [0, demand.duration_s): set demand.duration_s instead",
                             source="demand.start" if dc.start is not None else "demand.end")
        req = gravity_demand(net, n_requests=dc.n_requests, duration_s=dc.duration_s, seed=cfg.seed,
                             passengers=dc.passengers, n_zones=min(24, net.n_nodes))
        return net, req, files
    paths = input_files(cfg, base)
    p = paths["demand.path"]
    files.append(p)
    if dc.format == "composite":
        req = _composite_day(cfg, net, paths, files)
    else:
        req = _load_file_demand(cfg, dc.format, p, net, paths, files)
    req = scale_demand(req, dc.scale, seed=cfg.seed, jitter_s=dc.scale_jitter_s, method=dc.scale_method,
                       radius_m=dc.scale_radius_m, net=net)
    req.cleaning["same_od_within_300s_pct"] = same_od_share(req, 300.0)
    return net, req, files


def check_strategies(cfg: ScenarioConfig, dispatcher: Dispatcher | None = None,
                     rebalancer: Rebalancer | None = None) -> None:
    """The config's dispatcher and rebalancer names resolve (unless instances are given); a
    :class:`StarsError` with the closest name otherwise."""
    if dispatcher is None:
        DISPATCHERS[cfg.dispatch.strategy]
    if rebalancer is None:
        REBALANCERS[cfg.rebalance.strategy]


def horizon_seconds(cfg: ScenarioConfig, req: Requests) -> float:
    """Length of the demand window (for BPH): the window when given, else whole hours covered."""
    if cfg.demand.format == "synthetic":
        return float(cfg.demand.duration_s)
    last = float(req.request_time_s[-1]) if len(req) else 0.0
    info = req.cleaning.get("window_s") if isinstance(req.cleaning, dict) else None
    if info:
        return float(info)
    return max(3600.0, math.ceil((last + 1e-9) / 3600.0) * 3600.0)


def source_revision() -> dict[str, Any] | None:
    """The git commit of the package's source, when it runs from a git checkout (an editable install):
    the last commit that changed ``src/`` (so a commit of docs alone leaves it as it is), and whether
    the source had local changes (``dirty``); None otherwise (an installed wheel)."""
    import subprocess

    here = Path(__file__).resolve().parent
    src = str(here.parents[1])  # the folder holding the package: src/ in a checkout

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True, timeout=10,
                              check=True).stdout

    try:
        commit = git("log", "-1", "--format=%H", "--", src).strip()
        status = git("status", "--porcelain", "--untracked-files=no", "--", src)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(status.strip())} if commit else None


def machine() -> dict[str, Any]:
    """The CPU's model name and the cores this process may use (timings are only comparable on one
    machine: machines of one kind differ 3-4x)."""
    import os

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu, "cores": cores}


def run_identity(cfg: ScenarioConfig, base: Path) -> str:
    """What decides a run's output files, as one key: its config (but ``output``), the sha256 of every
    input file and the package's source (:func:`starsplus.sim.checkpoint.run_key`). Two runs of
    one key write the same files (``run.json``'s timings and paths aside)."""
    return run_key(cfg.model_dump(mode="json"), _hashes(list(input_files(cfg, base).values())))


def _hashes(files: list[Path]) -> dict[str, str]:
    out = {}
    for p in files:
        targets = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
        for q in targets:
            out[str(q)] = file_sha256(q)
    return out


@dataclass
class ScenarioRun:
    """A simulated scenario, before anything is written.

    Attributes
    ----------
    config : ScenarioConfig
        The validated scenario.
    network : Network
        The network simulated on (after cleaning and clipping).
    requests : Requests
        The requests simulated (after cleaning, windowing and scaling).
    sim : Simulation
        The final state of the simulation (fleet, request states, stop log, counters).
    run_info : dict
        What ``run.json`` holds; ``timings_s`` has the load, oracle and simulation times (s).
    t0 : float
        ``time.perf_counter()`` when the run began (for the total time).
    walk : WalkNetwork or None
        The walking network of ``[walk]``, when the scenario has one.
    """

    config: ScenarioConfig
    network: Network
    requests: Requests
    sim: Simulation
    run_info: dict
    t0: float
    walk: WalkNetwork | None = None


def simulate_scenario(cfg: ScenarioConfig, base: Path, progress: Callable[[int, int, float], None] | None = None,
                      log: Callable[[str], None] | None = None, checkpoint_path: Path | None = None, *,
                      network: Network | None = None, requests: Requests | None = None,
                      oracle: MatrixOracle | CoverOracle | None = None, dispatcher: Dispatcher | None = None,
                      rebalancer: Rebalancer | None = None) -> ScenarioRun:
    """Load a scenario's inputs, build its oracle and simulate it, in memory.

    Parameters
    ----------
    cfg : ScenarioConfig
        The validated scenario.
    base : Path
        The folder relative paths of the scenario are taken from.
    progress : callable, optional
        Called as ``progress(requests_done, requests_total, sim_time_s)`` during the simulation.
    log : callable, optional
        Called with one line of text per step (network, demand, oracle, meeting points).
    checkpoint_path : Path, optional
        With ``output.checkpoint_s`` set: the file the simulation's state is saved to and resumed
        from (:mod:`starsplus.sim.checkpoint`).
    network, requests, oracle : optional
        Parts built already (e.g. by :class:`starsplus.api.Scenario`), used instead of building
        them from the config: an oracle built once serves a whole sweep. ``requests`` and
        ``oracle`` must belong to ``network`` (the config's network when it is not given).
    dispatcher, rebalancer : optional
        Instances of the Protocols to run instead of the ones the config names.

    Returns
    -------
    ScenarioRun
        The inputs, the final state and the run information (``run.json``).
    """
    say = log or (lambda _msg: None)
    t0 = time.perf_counter()
    check_strategies(cfg, dispatcher, rebalancer)  # a misspelt name: before anything is loaded
    if requests is not None:
        net = network if network is not None else load_network_of(cfg, base)
        req, files = requests, list[Path]()
    else:
        net, req, files = load_inputs(cfg, base, network)
    if oracle is not None and oracle.n_nodes != net.n_nodes:
        raise StarsError(f"the oracle given is for a network of {oracle.n_nodes:,} nodes, the scenario's has "
                         f"{net.n_nodes:,}", source="oracle")
    t_load = time.perf_counter()
    for line in network_lines(net):
        say(line)
    walk = walk_network_of(cfg, base, net, files)
    if walk is not None:
        for line in network_lines(walk.net, "walking network", times=False):
            say(line)
        say(f"  links: {walk.linked:,} of {net.n_nodes:,} driving nodes within {walk.max_link_m:g} m of a walking node")
    for line in demand_lines(req):
        say(line)
    if (warn := dropped_warning(req)) is not None:
        say(warn)
    if len(req) == 0:
        raise StarsError("no requests to simulate", source="demand")
    check_fleet_fits(cfg, net)  # before the oracle is built
    walking = cfg.constraints.max_walk_m > 0
    mp_entries = estimate_entries(net, cfg.constraints.max_walk_m, walk) if walking else 0
    check_run_fits(cfg, net.n_nodes, len(req), mp_entries)  # and before anything large is allocated
    nc = cfg.network
    oracle = oracle_of(cfg, base, net) if oracle is None else oracle
    t_oracle = time.perf_counter()
    kind = "full matrix" if isinstance(oracle, MatrixOracle) else f"cover cache (L = {nc.cache_min_len})"
    say(f"oracle: {kind}, {oracle.nbytes / 1e6:,.0f} MB, " + ("from cache" if oracle.cache_hit else
                                                              f"computed in {oracle.build_s:.1f} s"))
    mp = meeting_points(net, cfg.constraints.max_walk_m, cache=cfg.network.cache_dir, walk=walk)
    if walking:
        on = "its own walking network" if walk is not None else "the driving network, undirected"
        say(f"meeting points: within {cfg.constraints.max_walk_m:g} m on {on}, {mp.mean_size:.1f} per node on "
            "average " + ("(from cache)" if mp.cache_hit else f"(computed in {mp.build_s:.2f} s)"))
    hashes = _hashes(files)
    checkpoint = None
    if checkpoint_path is not None and cfg.output.checkpoint_s:
        checkpoint = Checkpoint(Path(checkpoint_path), cfg.output.checkpoint_s,
                                run_key(cfg.model_dump(mode="json"), hashes))
    sim = simulate(cfg, net, oracle, req, progress, mp, checkpoint, dispatcher, rebalancer)
    if checkpoint is not None and checkpoint.resumed_at is not None:
        say(f"resumed from {checkpoint_path} at interval {checkpoint.resumed_at:,}")
    run_info = {
        "starsplus_version": __version__,
        "source": source_revision(),
        "machine": machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "config": cfg.model_dump(mode="json"),
        "resolved": {"max_wait_s": cfg.constraints.max_wait_s, "max_total_delay_s": cfg.constraints.max_total_delay_s,
                     "max_walk_m": cfg.constraints.max_walk_m, "walk_speed_mps": cfg.constraints.walk_speed_mps,
                     "compute_delay_s": cfg.constraints.compute_delay_s, "seed": cfg.seed,
                     "fleet_seed": cfg.fleet_seed, "speed_mph": cfg.network.speed_mph,
                     "vmax_bound_mps": float(sim.params[P_VMAX]),
                     **({"limits_from": sim.limits_from} if sim.limits_from is not None else {})},
        "horizon_s": horizon_seconds(cfg, req),
        "start_datetime": req.start_datetime,
        "input_files": hashes,
        "network": {"name": net.name, "nodes": net.n_nodes, "edges": net.n_edges,
                    "dropped_nodes": net.dropped_nodes, "oracle_key": oracle.key, "info": net.info},
        "demand": {"requests": len(req), "period_s": req.period_s, "cleaning": req.cleaning},
        "dispatch_stats": named(STAT_NAMES, sim.stats),
        "rebalancing_trips": sim.rebalanced,
        "meeting_points": {"max_walk_m": cfg.constraints.max_walk_m, "mean_per_node": mp.mean_size,
                           "search": cfg.dispatch.meeting_points},
        "timings_s": {"load": t_load - t0, "oracle": t_oracle - t_load, **sim.timings},
    }
    for part, given in (("dispatcher", dispatcher), ("rebalancer", rebalancer)):
        if given is not None:  # an object passed in, not the config's name: say which
            run_info[part] = f"{type(given).__module__}.{type(given).__qualname__}"
    if walk is not None:
        run_info["walk_network"] = {"name": walk.net.name, "nodes": walk.net.n_nodes, "edges": walk.net.n_edges,
                                    "linked_nodes": walk.linked, "max_link_m": walk.max_link_m, "info": walk.net.info}
    return ScenarioRun(cfg, net, req, sim, run_info, t0, walk)
