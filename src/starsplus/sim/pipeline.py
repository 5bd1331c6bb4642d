"""One run, end to end: config -> network -> oracle -> demand -> simulate -> run directory."""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from starsplus import __version__
from starsplus.config import ScenarioConfig
from starsplus.datadir import resolve_path
from starsplus.errors import StarsError
from starsplus.inputs.demand import load_demand
from starsplus.inputs.network import load_network
from starsplus.inputs.scaling import scale_demand
from starsplus.inputs.synthetic import gravity_demand, manhattan_grid
from starsplus.model.layouts import P_VMAX, STAT_NAMES
from starsplus.oracle.matrix import MatrixOracle
from starsplus.oracle.select import make_oracle
from starsplus.oracle.walking import meeting_points
from starsplus.rundir.write import file_sha256, write_run
from starsplus.sim.simulate import check_fleet_fits, simulate
from starsplus.types import Network, Requests


def _path(value: str | None, base: Path, cfg: ScenarioConfig, key: str) -> Path:
    p = resolve_path(value, base=base, data=cfg.data_dir)
    if not p.exists():
        raise StarsError(f"file or folder not found: {p}", source=key)
    return p


def load_network_of(cfg: ScenarioConfig, base: Path, files: list[Path] | None = None) -> Network:
    """The scenario's network: loaded (or generated), clipped when asked; appends the files read."""
    files = [] if files is None else files
    nc = cfg.network
    if nc.format == "synthetic":
        net = manhattan_grid(n_avenues=nc.n_avenues, n_streets=nc.n_streets, seed=cfg.seed, speed_mph=nc.speed_mph)
    else:
        p = _path(nc.path, base, cfg, "network.path")
        files.append(p)
        net = load_network(p, nc.format, speed_mph=nc.speed_mph, weights=nc.weights, day=nc.day, hour=nc.hour)
    if nc.clip:
        from starsplus.inputs.clip import clip_network, read_polygons

        poly = _path(nc.clip, base, cfg, "network.clip")
        files.append(poly)
        net = clip_network(net, read_polygons(poly, nc.clip_names), name=f"{net.name}-clipped",
                           buffer_m=nc.clip_buffer_m)
    return net


def zones_of(cfg: ScenarioConfig, base: Path) -> Path | None:
    """The taxi-zone shapefile when the cover cache is partitioned by zones."""
    nc = cfg.network
    if nc.oracle == "matrix" or nc.cache_partition != "zones":
        return None
    return _path(nc.cache_zones, base, cfg, "network.cache_zones")


def load_inputs(cfg: ScenarioConfig, base: Path) -> tuple[Network, Requests, list[Path]]:
    """The network and the requests of a scenario, with the input files used."""
    files: list[Path] = []
    net = load_network_of(cfg, base, files)
    dc = cfg.demand
    if dc.format == "synthetic":
        req = gravity_demand(net, n_requests=dc.n_requests, duration_s=dc.duration_s, seed=cfg.seed,
                             passengers=dc.passengers, n_zones=min(24, net.n_nodes))
        return net, req, files
    p = _path(dc.path, base, cfg, "demand.path")
    files.append(p)
    window = {"start": dc.start, "end": dc.end}
    snap = {"max_snap_m": dc.max_snap_m}
    if dc.format == "tlc":
        opts = dict(window, **snap, passengers=dc.passengers, max_duration_s=dc.max_duration_s,
                    max_speed_mps=dc.max_speed_mps, seed=cfg.seed)
    elif dc.format == "nodes":
        nodes = _path(dc.nodes, base, cfg, "demand.nodes")
        files.append(nodes)
        opts = dict(window, **snap, nodes_path=nodes, time_unit=dc.time_unit, time_jitter_s=dc.time_jitter_s,
                    seed=cfg.seed)
    else:
        opts = dict(window, passengers=dc.passengers)
    req = load_demand(p, dc.format, net, **opts)
    if dc.format == "nodes" and dc.passengers == "file":
        raise StarsError("node trip tables carry no passenger counts; use passengers = 'one'", source="demand.passengers")
    req = scale_demand(req, dc.scale, seed=cfg.seed, jitter_s=dc.scale_jitter_s)
    return net, req, files


def horizon_seconds(cfg: ScenarioConfig, req: Requests) -> float:
    """Length of the demand window (for BPH): the window when given, else whole hours covered."""
    if cfg.demand.format == "synthetic":
        return float(cfg.demand.duration_s)
    last = float(req.request_time_s[-1]) if len(req) else 0.0
    info = req.cleaning.get("window_s") if isinstance(req.cleaning, dict) else None
    if info:
        return float(info)
    return max(3600.0, math.ceil((last + 1e-9) / 3600.0) * 3600.0)


def _hashes(files: list[Path]) -> dict[str, str]:
    out = {}
    for p in files:
        targets = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
        for q in targets:
            out[str(q)] = file_sha256(q)
    return out


def run_scenario(cfg: ScenarioConfig, base: Path, out_dir: str | Path | None = None,
                 progress: Callable[[int, int, float], None] | None = None,
                 log: Callable[[str], None] | None = None) -> tuple[dict, Path]:
    """Run a scenario and write its run directory; returns (metrics, run directory)."""
    say = log or (lambda _msg: None)
    t0 = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else resolve_path(cfg.output.dir, base=Path.cwd())
    net, req, files = load_inputs(cfg, base)
    t_load = time.perf_counter()
    say(f"network {net.name}: {net.n_nodes:,} nodes, {net.n_edges:,} edges "
        f"({net.dropped_nodes:,} nodes outside the largest strongly connected component dropped)")
    say(f"demand: {len(req):,} requests kept of {req.cleaning.get('input_rows', len(req)):,} rows")
    if len(req) == 0:
        raise StarsError("no requests to simulate", source="demand")
    check_fleet_fits(cfg, net)  # before the oracle is built
    nc = cfg.network
    oracle = make_oracle(net, nc.oracle, cache=nc.cache_dir, max_memory_gb=nc.max_memory_gb,
                         partition_size=nc.cache_partition_size, min_len=nc.cache_min_len, jobs=nc.cache_jobs,
                         direction=nc.cache_direction,
                         zones=zones_of(cfg, base))
    t_oracle = time.perf_counter()
    kind = "full matrix" if isinstance(oracle, MatrixOracle) else f"cover cache (L = {nc.cache_min_len})"
    say(f"oracle: {kind}, {oracle.nbytes / 1e6:,.0f} MB, " + ("from cache" if oracle.cache_hit else
                                                              f"computed in {oracle.build_s:.1f} s"))
    mp = meeting_points(net, cfg.constraints.max_walk_m, cache=cfg.network.cache_dir)
    if cfg.constraints.max_walk_m > 0:
        say(f"meeting points: within {cfg.constraints.max_walk_m:g} m, {mp.mean_size:.1f} per node on average "
            + ("(from cache)" if mp.cache_hit else f"(computed in {mp.build_s:.2f} s)"))
    sim = simulate(cfg, net, oracle, req, progress, mp)
    t_sim = time.perf_counter()
    run_info = {
        "starsplus_version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "config": cfg.model_dump(mode="json"),
        "resolved": {"max_wait_s": cfg.constraints.max_wait_s, "max_total_delay_s": cfg.constraints.max_total_delay_s,
                     "max_walk_m": cfg.constraints.max_walk_m, "walk_speed_mps": cfg.constraints.walk_speed_mps,
                     "compute_delay_s": cfg.constraints.compute_delay_s, "seed": cfg.seed,
                     "fleet_seed": cfg.fleet_seed, "speed_mph": cfg.network.speed_mph,
                     "vmax_bound_mps": float(sim.params[P_VMAX])},
        "horizon_s": horizon_seconds(cfg, req),
        "start_datetime": req.start_datetime,
        "input_files": _hashes(files),
        "network": {"name": net.name, "nodes": net.n_nodes, "edges": net.n_edges,
                    "dropped_nodes": net.dropped_nodes, "oracle_key": oracle.key, "info": net.info},
        "demand": {"requests": len(req), "cleaning": req.cleaning},
        "dispatch_stats": {k: int(v) for k, v in zip(STAT_NAMES, sim.stats)},
        "rebalancing_trips": sim.rebalanced,
        "meeting_points": {"max_walk_m": cfg.constraints.max_walk_m, "mean_per_node": mp.mean_size,
                           "search": cfg.dispatch.meeting_points},
        "timings_s": {"load": t_load - t0, "oracle": t_oracle - t_load, **sim.timings},
    }
    metrics = write_run(out, sim, net, req, run_info)
    t_end = time.perf_counter()
    run_info["timings_s"].update({"output": t_end - t_sim, "total": t_end - t0})
    # run.json is written again with the output time; it is the only file that carries timings
    import json

    (out / "run.json").write_text(json.dumps(run_info, indent=2, sort_keys=True, default=str) + "\n")
    return metrics, out
