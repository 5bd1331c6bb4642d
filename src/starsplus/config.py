"""Scenario configuration: a TOML file validated with pydantic.

Every section and key is documented here; docs/configuration.md is generated from this schema
(:mod:`starsplus.analysis.configdoc`).
Unknown keys are errors (a typo must never be silently ignored), and every error names the
file and the dotted key, e.g. ``manhattan.toml: fleet.size: must be > 0 (got -3)``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import ErrorDetails

from starsplus.datadir import resolve_path
from starsplus.errors import StarsError, did_you_mean

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class NetworkConfig(_Section):
    """``[network]``: the driving network and the distance oracle."""

    path: str | None = Field(None, description="file or folder of the network; may start with {data}")
    format: Literal["auto", "graphml", "wallar", "dimacs", "csv", "fleetpy", "osm", "synthetic"] = Field(
        "auto", description="the file layout (docs/input-formats.md); auto: from the path")
    speed_mph: float = Field(17.5, gt=0, description="vehicle speed (mph) of weights = 'speed' and of replaced edge "
                                                     "times: edge time = length / speed")
    weights: Literal["auto", "speed", "network"] = Field(
        "auto", description="edge times: the file's own when it has them (auto), always length / speed_mph "
                            "(speed), or the file's, required (network)")
    missing_times: Literal["speed", "error"] = Field(
        "speed", description="a file's missing, zero or negative edge time: replaced by length / speed_mph, or an "
                             "error (real sub-second times are kept)")
    min_edge_time_s: float = Field(0.0, ge=0, description="raise a file's edge times below this many seconds to it "
                                                          "(0: never)")
    columns: dict[str, str] = Field(
        default_factory=dict, description="csv / fleetpy layouts: the loader's field name -> your file's column "
                                          "name, e.g. {node_id = \"id\", lat = \"y\"}")
    crs: str | None = Field(None, description="coordinate system of the node coordinates (anything pyproj reads, "
                                              "e.g. \"EPSG:32632\"); default: a .prj or crs.info beside the file, "
                                              "else WGS84 lon/lat")
    stop_only: Literal["drop", "route"] = Field(
        "drop", description="fleetpy: stop-only nodes kept out of routing, requests there moved to the nearest "
                            "routable node (drop), or routed through like any node (route)")
    day: Literal["week", "sat", "sun"] = Field("sun", description="Wallar graph: which hourly time table")
    hour: int = Field(8, ge=0, le=23, description="Wallar graph: hour of the time table")
    clip: str | None = Field(None, description="polygon file to clip the network to (GeoJSON in any coordinate system "
                                               "it names, .shp or zipped shapefile); may use {data}")
    clip_names: list[str] | None = Field(None, description="features to keep by their name (default: all)")
    clip_field: str | None = Field(None, description="the property naming the features (default: the first of name, "
                                                     "borough, zone, region, ... every feature has)")
    clip_buffer_m: float = Field(0.0, ge=0, description="also keep nodes this close to a node inside (bridges)")
    oracle: Literal["matrix", "cache", "auto"] = Field(
        "matrix", description="full all-pairs matrix, the paper's cover cache, or auto (the matrix when it fits)")
    cache_partition_size: int = Field(500, ge=2, description="cover cache: destinations per partition (region)")
    cache_min_len: int = Field(2, ge=1, le=16, description="cover cache: L, sub-paths shorter than this are forked")
    cache_jobs: int = Field(2, ge=1, description="cover cache: processes building partitions")
    cache_direction: Literal["destination", "source"] = Field(
        "destination", description="cover cache: partition the destinations (the paper) or the sources (its "
                                   "symmetrical version)")
    cache_partition: Literal["kmeans", "zones"] = Field(
        "kmeans", description="cover cache partitions: k-means regions, or the NYC taxi zones (the paper)")
    cache_zones: str = Field("{data}/zones/taxi_zones.zip", description="taxi zones shapefile (zip)")
    cache_dir: str | None = Field(None, description="oracle cache folder (default $STARSPLUS_CACHE or ~/.cache/starsplus)")
    max_memory_gb: float | None = Field(None, gt=0, description="memory budget of the oracle and the run (default: 80% available)")
    # synthetic grid
    n_avenues: int = Field(12, ge=2, description="synthetic grid: number of avenues (north-south, 250 m apart)")
    n_streets: int = Field(40, ge=2, description="synthetic grid: number of streets (east-west, 80 m apart)")

    @model_validator(mode="after")
    def _need_path(self) -> NetworkConfig:
        if self.format != "synthetic" and not self.path:
            raise ValueError("network.path is required unless network.format = 'synthetic'")
        return self


#: The paper's Table "Distribution of requests in boroughs of NYC" (TLC yellow and green taxis of
#: 2015-09-07), requests by borough of origin: the default counts of a composite day.
PAPER_BOROUGH_COUNTS = {"Manhattan": 246029, "Queens": 27457, "Brooklyn": 22112, "Bronx": 2054, "Staten Island": 3}


class ComposeConfig(_Section):
    """``[demand.compose]``: a composite day (``demand.format = "composite"``; see
    :mod:`starsplus.inputs.compose`): the base day (``demand.path``) resampled to its region's
    count, the other regions drawn from real records by taxi zone."""

    base_format: Literal["tlc", "nodes", "table"] = Field("nodes", description="the base day's format (demand.path)")
    base_region: str = Field("Manhattan", description="the base day's region (a zone's borough)")
    records: str = Field(description="real trip records (TLC schema) whose zones the other regions' requests take")
    zones: str = Field("{data}/zones/taxi_zones.zip", description="zipped zone shapefile with a borough field")
    counts: dict[str, int] = Field(
        default_factory=lambda: dict(PAPER_BOROUGH_COUNTS),
        description="requests by region of origin (default: the paper's borough table, 2015-09-07)")
    outbound: bool = Field(True, description="also trips out of the base region, with the records' share")


class DemandConfig(_Section):
    """``[demand]``: where requests come from and how they are cleaned and selected."""

    path: str | None = Field(None, description="the demand file (composite: the base day); may start with {data}; "
                                               "unused by the synthetic demand")
    format: Literal["tlc", "nodes", "table", "fleetpy", "synthetic", "composite"] = Field(
        "tlc", description="the file layout (docs/input-formats.md)")
    compose: ComposeConfig | None = Field(None, description="format='composite': the composition")
    nodes: str | None = Field(None, description="format='nodes': the node table (name, lon, lat); format='fleetpy': "
                                                "its nodes.csv (default: the fleetpy network's)")
    columns: dict[str, str] = Field(
        default_factory=dict, description="the loader's field name -> your file's column name, e.g. "
                                          "{pickup_datetime = \"ptime\", pickup_lon = \"olng\"}")
    crs: str | None = Field(None, description="tlc layout: coordinate system of the pickup / dropoff coordinates "
                                              "(anything pyproj reads); default WGS84 lon/lat")
    time_unit: Literal["s", "min"] = Field("min", description="format='nodes': unit of start_time")
    start: str | float | None = Field(None, description="window start: ISO datetime, 'HH:MM[:SS]' or seconds")
    end: str | float | None = Field(None, description="window end (exclusive)")
    passengers: Literal["one", "file"] = Field(
        "one", description="group size: one rider per request (the paper) or the file's passenger count")
    time_jitter_s: float = Field(0.0, ge=0, description="spread whole-minute times uniformly (seeded)")
    max_snap_m: float = Field(250.0, gt=0, description="farther than this from any node: outside_network")
    max_duration_s: float = Field(4 * 3600.0, gt=0, description="cleaning: trips of 0 s or longer than this many "
                                                                 "seconds are dropped (absurd_duration)")
    max_speed_mps: float = Field(50.0, gt=0, description="cleaning: trips faster than this (m/s, great circle / "
                                                         "duration) are dropped (absurd_speed)")
    scale: float = Field(1.0, gt=0, le=16, description="resample the trips to this many times as many (seeded)")
    scale_jitter_s: float = Field(300.0, ge=0, description="time jitter of the resampled copies, +/- seconds")
    scale_method: Literal["displace", "clone"] = Field(
        "displace", description="copies get their own ends near the original's (displace) or keep them (clone)")
    scale_radius_m: float = Field(400.0, gt=0, description="displace: how far a copy's ends may move, metres")
    # synthetic demand
    n_requests: int = Field(20000, gt=0, description="synthetic demand: number of requests")
    duration_s: float = Field(4 * 3600.0, ge=1.0, description="synthetic demand: the window its requests fall in, seconds")

    @model_validator(mode="after")
    def _need_path(self) -> DemandConfig:
        if self.format != "synthetic" and not self.path:
            raise ValueError("demand.path is required unless demand.format = 'synthetic'")
        base = self.compose.base_format if self.format == "composite" and self.compose else self.format
        if base == "nodes" and not self.nodes:
            raise ValueError("demand.nodes (the node table) is required when demand.format = 'nodes'")
        if self.format == "composite":
            if self.compose is None:
                raise ValueError("demand.format = 'composite' needs a [demand.compose] table")
            if self.scale != 1:
                raise ValueError("a composite day is sized by demand.compose.counts: leave demand.scale unset")
        elif self.compose is not None:
            raise ValueError("[demand.compose] applies only to demand.format = 'composite'")
        return self


class WalkConfig(_Section):
    """``[walk]``: RPMP's own walking network (default, without this section: the driving network
    made undirected). Read in any network format, including the same OpenStreetMap file read for
    walking (footways, pedestrian streets, steps, both directions); meeting points stay
    driving-network nodes, each reached from the walking node nearest to it."""

    path: str = Field(description="file or folder of the walking network; may start with {data}")
    format: Literal["auto", "graphml", "wallar", "dimacs", "csv", "fleetpy", "osm"] = Field(
        "auto", description="its layout, as network.format")
    columns: dict[str, str] = Field(default_factory=dict, description="as network.columns")
    crs: str | None = Field(None, description="as network.crs")
    max_link_m: float = Field(
        100.0, ge=0, description="a driving node farther than this (m) from every walking node has no walk (its "
                                 "meeting points are itself)")


class ShiftConfig(_Section):
    """``[[fleet.shifts]]``: take ``vehicles`` vehicles offline during [start_s, end_s)."""

    vehicles: int = Field(gt=0, description="how many vehicles (seeded random) go offline")
    start_s: float = Field(ge=0, description="start of the offline window, seconds since the scenario start")
    end_s: float = Field(gt=0, description="end of the offline window (exclusive), seconds")

    @model_validator(mode="after")
    def _order(self) -> ShiftConfig:
        if self.end_s <= self.start_s:
            raise ValueError("end_s must be after start_s")
        return self


class FleetConfig(_Section):
    """``[fleet]``: vehicles, their capacity and where they start."""

    size: int = Field(1000, gt=0, description="number of vehicles")
    capacity: int = Field(4, gt=0, le=64, description="seats per vehicle")
    seed: int | None = Field(None, description="initial positions (default: the scenario seed)")
    start: Literal["random", "demand"] = Field(
        "random", description="initial positions: random nodes (the paper's random intersections), or "
        "the origins of requests drawn at random from the scenario's demand (a fleet already spread like "
        "the demand: a warm start for a short window)")
    shifts: list[ShiftConfig] = Field(default_factory=list, description="vehicles offline for a time window")


class ConstraintsConfig(_Section):
    """``[constraints]``: the paper's constraint set Z (seconds, metres)."""

    max_wait_s: float = Field(300.0, gt=0, description="T_wait: pickup time - request time")
    max_total_delay_s: float = Field(600.0, gt=0, description="T_total: wait + in-vehicle delay")
    max_extra_s: float | None = Field(None, gt=0, description="T_extra: in-vehicle delay (off by default)")
    compute_delay_s: float = Field(5.0, ge=0, description="C_run: decision delay, counted in the wait")
    max_walk_m: float = Field(0.0, ge=0, description="D_w: 0 means RP (no meeting points)")
    walk_speed_mps: float = Field(1.4, gt=0, description="S_p")

    @model_validator(mode="after")
    def _wait_in_total(self) -> ConstraintsConfig:
        if self.compute_delay_s >= self.max_wait_s:
            raise ValueError("compute_delay_s must be smaller than max_wait_s")
        return self


class DispatchConfig(_Section):
    """``[dispatch]``: which dispatcher and its cost weights."""

    strategy: str = Field(
        "stars+", description="a registered dispatcher (`starsplus list dispatchers`): stars+ (greedy STaRS+), "
                              "ustars+ / wstars+ (batch: most matches / least cost per interval), ilp (the ILP "
                              "baseline: RV/RTV graphs + assignment ILP, see [ilp]), or one a package registers")
    cost_drive: float = Field(1.0, ge=0, description="c1: weight of the added driving time")
    cost_hold: float = Field(1.0, ge=0, description="c2: weight of the added hold time")
    max_stops: int = Field(16, ge=2, le=64, description="longest stop list a vehicle may hold")
    pruning: bool = Field(True, description="great-circle pruning of candidate vehicles")
    batch_cost: Literal["vmt", "insertion", "route"] = Field(
        "vmt", description="WSTaRS+ cost of a pair: the driving time it adds (the paper's VMT), the driving "
                           "time of the vehicle's whole route with it (route: the other reading of 'the vehicle "
                           "miles driven'), or c1*delta + c2*t_hold (insertion)")
    matching: Literal["hopcroft-karp", "nearest-first", "min-cost"] = Field(
        "hopcroft-karp", description="USTaRS+: which maximum matching of a batch it takes: Hopcroft-Karp's (blind to "
                                     "cost), augmenting paths over each request's candidates cheapest insertion "
                                     "first, or the least total insertion cost")
    batch_decision: Literal["interval-end", "next-interval"] = Field(
        "interval-end", description="USTaRS+ / WSTaRS+: a batch of the requests of one interval is decided at the end of "
                                    "that interval, or at the end of the next one (collected for Δ, decided while the "
                                    "next batch is collected)")
    batch_candidates: Literal["all", "cheapest"] = Field(
        "all", description="USTaRS+ / WSTaRS+: every feasible (request, vehicle) pair of a batch goes to the matching "
                           "(the paper's), or each request's cheapest ones up to the batch-size-th (and ties), the "
                           "parked vehicles visited best first: the same least total cost for WSTaRS+ and the "
                           "min-cost matching, the same number of matches for the others, at a cost that does not "
                           "grow with the parked fleet")
    batch_carry_over: bool = Field(
        True, description="batch: carry unmatched requests to the next batch while their pickup window allows")
    batch_limits_from: Literal["request", "decision"] = Field(
        "request", description="USTaRS+ / WSTaRS+: the pickup limit (T_wait) and the total-delay limit (T_total) "
                               "count from the request time (the paper's definition of t_wait) or from the "
                               "batch's decision time, so a wait can exceed T_wait by up to Δ + C_run (a reading "
                               "that gives the paper's batch waits; docs/benchmarks.md)")
    meeting_points: Literal["two-stage", "exhaustive"] = Field(
        "two-stage", description="RPMP search: the paper's two-stage heuristic, or every (pickup, dropoff) pair")
    insertion: Literal["two-stage", "joint", "exhaustive"] = Field(
        "joint", description="insertion search in a stop list, each a reading of the paper's STaRS heuristic: "
                                 "two-stage (dropoff at the end, the best pickup index from the first one capacity "
                                 "allows, then the best dropoff index for it; O(n)), joint (every (pickup, dropoff) "
                                 "index pair from that first pickup index on), or exhaustive (every pair, the "
                                 "optimum; O(n^2)); joint reproduces the paper's tables best (docs/benchmarks.md); "
                                 "'paper' is read as two-stage (its name before there were two)")

    @field_validator("insertion", mode="before")
    @classmethod
    def _insertion_alias(cls, value: Any) -> Any:
        return "two-stage" if value == "paper" else value


class IlpConfig(_Section):
    """``[ilp]``: the ILP baseline (``dispatch.strategy = "ilp"``), paper section 'ILP-based optimization'."""

    rv_vehicles: int = Field(30, gt=0, description="RV graph: best vehicles kept per request (paper: 30)")
    rv_prefilter: bool = Field(
        True, description="RPMP: rank RV candidates without meeting points under constraints relaxed by "
                          "`flexibility`, then evaluate only the best `rv_vehicles` with meeting points (paper)")
    flexibility: float = Field(0.15, ge=0, description="constraint flexibility factor of the RV pre-filter (paper: 15%)")
    max_trip_size: int = Field(4, ge=1, le=4, description="largest trip in the RTV graph (also <= capacity)")
    travel: Literal["exhaustive", "insertion"] = Field(
        "exhaustive", description="travel(v, T): reorder every stop, or keep the existing stops' order")
    trip_search: Literal["auto", "full", "chain"] = Field(
        "auto", description="RTV trips of 2+ requests: the full search over orders x meeting points, or insertion "
                            "of each request into the route of the trip without it (chain); auto: chain for RPMP")
    exhaustive_max_stops: int = Field(
        10, ge=2, description="exhaustive: above this many stops a route keeps its existing order (insertion)")
    search_budget: int = Field(20000, gt=0, description="travel(): most layer expansions per call")
    max_calls_per_vehicle: int = Field(
        2000, gt=0, description="RTV exploration budget per vehicle, in travel() calls (paper: 3 s of time)")
    max_trips_per_vehicle: int = Field(1000, gt=0, description="RTV: most trips kept per vehicle")
    node_limit: int = Field(
        100, gt=0, description="assignment ILP: most branch-and-bound nodes HiGHS explores, a budget that makes "
                               "the result the same on any machine")
    lp_iteration_limit: int = Field(
        100000, gt=0, description="assignment ILP of a large batch: most iterations of its LP relaxation "
                                  "(simplex, interior point; all its column-generation rounds), a budget; over it "
                                  "the batch takes the greedy assignment (ilp_status lp_limit)")
    time_limit_s: float | None = Field(
        None, gt=0, description="assignment ILP wall-clock limit, s (the paper's: 20 s); a result the clock decides "
                                "depends on the machine and its load, so none by default")
    reduced_cost_window_s: float | None = Field(
        20.0, gt=0, description="with `reassign`, batches of more than `reduced_cost_window_edges` RTV edges: solve "
                                 "the LP relaxation first, then the ILP only on the edges whose LP reduced cost is "
                                 "within this many seconds (optimal when the result is within it of the LP bound, "
                                 "else ilp_status restricted); none: the whole ILP")
    reduced_cost_window_edges: int = Field(
        20000, ge=0, description="RTV edges above which a batch of a run with `reassign` uses "
                                 "`reduced_cost_window_s`")
    mip_rel_gap: float = Field(1e-4, ge=0, description="HiGHS relative MIP gap")
    ignore_penalty_s: float = Field(1e5, gt=0, description="c_ko: cost of leaving a request unassigned")
    reassign: bool = Field(
        True, description="Alonso-Mora et al.'s framework (the paper's): requests assigned in earlier batches but "
                          "not yet picked up are decided again in each batch (same time windows; the ILP must "
                          "assign each again, its vehicle's current plan is always an option); a rider told where "
                          "to walk keeps her pickup and dropoff points. false: earlier assignments stay fixed")
    cost: Literal["route", "added", "delay"] = Field(
        "route", description="ILP cost of a trip-vehicle edge: the route's whole duration, a vehicle without a "
                             "trip costing its plan's (the paper's), or the time the trip adds to the plan, "
                             "clamped at 0 (earlier versions); the same optimum unless a reordered route beats "
                             "the plan; or delay: the sum of its riders' delays (arrival at the dropoff minus "
                             "request time + direct time) along the same route, Alonso-Mora et al.'s cost, "
                             "not the paper's")


class RebalanceConfig(_Section):
    """``[rebalance]``: the rebalancer, run every ``interval_s`` (the paper's Δ)."""

    strategy: str = Field(
        "stars+", description="a registered rebalancer (`starsplus list rebalancers`): none; the paper's STaRS (a vehicle that got idle goes to a random node) or STaRS+ "
                              "(to the closest origin of the last interval's unserved requests); lp (the ILP "
                              "baseline's rebalancing LP: all idle vehicles to unserved origins, least time); "
                              "stars-all-idle / stars+-all-idle: every idle vehicle, every interval (earlier versions)")
    trigger: Literal["any-stop", "dropoff"] = Field(
        "any-stop", description="stars/stars+: a vehicle gets idle when its stop list empties at any stop, the end "
                                "of a rebalancing trip included (so STaRS roams on), or only after a dropoff")
    consume_points: bool = Field(
        True, description="stars+: a point of P taken by a vehicle is used up (one vehicle per unserved request)")
    interval_s: float = Field(30.0, gt=0, description="Delta, seconds: how often the rebalancer runs, also the "
                                                      "batch length of the batch and ILP dispatchers")


class OutputConfig(_Section):
    """``[output]``: where the run directory goes."""

    dir: str = Field("runs/latest", description="run directory, relative to the current folder (--out overrides it)")
    checkpoint_s: float | None = Field(
        None, gt=0, description="save the simulation's state every this many seconds of wall time, beside the run "
                                "directory (<dir>.checkpoint); a run killed and started again with the same config, "
                                "inputs and version resumes from it, with the same results")


class ScenarioConfig(_Section):
    """A whole scenario (the TOML file)."""

    name: str = Field("scenario", description="run name (in run.json, the report and the experiment tables)")
    seed: int = Field(0, description="seed of everything random: initial positions, time jitter, resampling, "
                                     "rebalancing")
    data_dir: str | None = Field(None, description="the folder {data} in paths stands for (default: $STARSPLUS_DATA, "
                                                   "--data-dir, or ../shared/data)")
    network: NetworkConfig
    demand: DemandConfig
    fleet: FleetConfig = Field(default_factory=FleetConfig)
    constraints: ConstraintsConfig = Field(default_factory=ConstraintsConfig)
    dispatch: DispatchConfig = Field(default_factory=DispatchConfig)
    rebalance: RebalanceConfig = Field(default_factory=RebalanceConfig)
    ilp: IlpConfig = Field(default_factory=IlpConfig)
    walk: WalkConfig | None = Field(None, description="RPMP's own walking network (default: the driving one, "
                                                      "undirected)")
    output: OutputConfig = Field(default_factory=OutputConfig)

    @model_validator(mode="after")
    def _ilp_supported(self) -> ScenarioConfig:
        if self.dispatch.strategy == "ilp" and self.constraints.max_extra_s is not None:
            raise ValueError("constraints.max_extra_s is not supported by the ilp dispatcher (leave it unset)")
        return self

    @property
    def fleet_seed(self) -> int:
        """Seed of the initial fleet: ``fleet.seed`` if set, else the scenario's ``seed``."""
        return self.seed if self.fleet.seed is None else self.fleet.seed


def _keys_at(loc: tuple) -> list[str]:
    """The keys the section at ``loc`` (a pydantic error location, the key last) accepts."""
    model: Any = ScenarioConfig
    for part in loc[:-1]:
        fields = getattr(model, "model_fields", None)
        if not fields or part not in fields:
            return []
        ann = fields[part].annotation
        # X | None and list[X]: the model inside
        inner = [a for a in getattr(ann, "__args__", (ann,)) if hasattr(a, "model_fields")]
        if not inner and isinstance(part, int):
            continue
        model = inner[0] if inner else ann
    return list(getattr(model, "model_fields", {}))


def _format_error(err: ErrorDetails) -> str:
    loc = ".".join(str(p) for p in err.get("loc", ()) if p != "__root__") or "(top level)"
    msg = err.get("msg", "invalid").removeprefix("Value error, ")
    if err.get("type") == "extra_forbidden":
        key = tuple(err.get("loc", ()))
        guess = did_you_mean(str(key[-1]), _keys_at(key)) if key else ""
        msg = (f"unknown key{guess} (see docs/configuration.md, or `starsplus run --help` for the keys of each "
               "section)")
    elif err.get("type") == "missing":
        msg = "required key is missing"
    elif "input" in err and not isinstance(err["input"], dict):
        msg += f" (got {err['input']!r})"
    return f"{loc}: {msg}"


def parse_config(data: dict[str, Any], source: str = "config") -> ScenarioConfig:
    """Validate a config mapping; errors become one-line :class:`StarsError` naming the key."""
    try:
        return ScenarioConfig.model_validate(data)
    except ValidationError as exc:
        # unknown keys first: a typo often also makes a required key look missing
        errs = sorted(exc.errors(), key=lambda e: e.get("type") != "extra_forbidden")
        msg = "; ".join(_format_error(e) for e in errs[:3])
        more = f" (and {len(errs) - 3} more)" if len(errs) > 3 else ""
        raise StarsError(msg + more, source=source) from None


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Apply ``a.b.c=value`` to a nested mapping; the value is parsed as TOML, else taken as text."""
    if "=" not in assignment:
        raise StarsError(f"override {assignment!r} must look like section.key=value", source="--set")
    key, raw = assignment.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    set_key(data, key, value)


def set_key(data: dict[str, Any], key: str, value: Any, source: str = "--set") -> None:
    """Set the dotted ``key`` (``section.key``) of a nested mapping to ``value``, making sections as needed."""
    parts = key.strip().split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise StarsError(f"{key}: {p} is not a section", source=source)
    node[parts[-1]] = value


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing or malformed file is a one-line error naming it."""
    p = Path(path)
    if not p.is_file():
        raise StarsError("config file not found", source=str(p))
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise StarsError(f"not valid TOML: {exc}", source=str(p)) from None
    except UnicodeDecodeError as exc:
        raise StarsError(f"not UTF-8 text (TOML must be): {exc.reason} at byte {exc.start}", source=str(p)) from None
    except OSError as exc:
        raise StarsError(f"cannot read: {exc.strerror or exc}", source=str(p)) from None


def builtin_scenarios() -> dict[str, Path]:
    """The scenarios shipped with the package (``starsplus/scenarios/*.toml``), by name.

    Returns
    -------
    dict of str to Path
        E.g. ``default`` (the synthetic city) and ``manhattan_sunday`` (the real Manhattan day).
    """
    from importlib.resources import files

    folder = files("starsplus").joinpath("scenarios")
    return {Path(str(p)).stem: Path(str(p)) for p in sorted(folder.iterdir(), key=str) if str(p).endswith(".toml")}


def scenario_file(ref: str | Path, base: Path | None = None) -> Path:
    """The TOML file a scenario reference names: a file, else a built-in scenario by name.

    Parameters
    ----------
    ref : str or Path
        A TOML path (may start with ``{data}``; relative ones are taken from ``base``) or the name of
        a built-in scenario (:func:`builtin_scenarios`). An existing file wins over a built-in name.
    base : Path, optional
        The folder relative paths are taken from (default: the current folder).

    Returns
    -------
    Path
        The file; it may not exist (reading it then names it in the error).
    """
    path = resolve_path(ref, base=base)
    if path.is_file():
        return path
    return builtin_scenarios().get(str(ref), path)


def read_scenario(path: str | Path | None) -> tuple[dict[str, Any], Path, str]:
    """Read a scenario's TOML mapping, unvalidated.

    Parameters
    ----------
    path : str, Path or None
        A TOML path, the name of a built-in scenario, or None for the embedded default scenario.

    Returns
    -------
    tuple of (dict, Path, str)
        The mapping, the folder its relative paths are taken from (the current folder for the
        default scenario), and how error messages name it.
    """
    if path is None:
        text = builtin_scenarios()["default"].read_text()
        return tomllib.loads(text), Path.cwd(), "default scenario"
    p = scenario_file(path)
    if not p.is_file() and p.suffix != ".toml" and len(p.parts) == 1:
        names = ", ".join(builtin_scenarios())
        raise StarsError(f"config file not found{did_you_mean(str(path), builtin_scenarios())} (nor a built-in "
                         f"scenario: {names})", source=str(p))
    return read_toml(p), p.resolve().parent, str(path)


def load_config(path: str | Path | None, overrides: list[str] | None = None) -> tuple[ScenarioConfig, Path]:
    """Read, override and validate a scenario. Returns the config and the folder paths are relative to.

    ``path`` is a TOML file or the name of a built-in scenario (:func:`builtin_scenarios`);
    ``path=None`` loads the embedded default scenario (the synthetic city).
    """
    data, base, source = read_scenario(path)
    for ov in overrides or []:
        apply_override(data, ov)
    return parse_config(data, source), base
