"""The Python API: scenarios, simulations in memory, run directories and experiments.

For a notebook or a script; the command line (:mod:`starsplus.cli`) is a thin layer over these
functions, so ``simulate(...).save(dir)`` writes the same run directory, byte for byte, as
``starsplus run`` (``run.json``'s wall-clock timings aside)::

    from starsplus.api import Scenario, load, simulate

    scenario = Scenario.default(overrides={"fleet.size": 40, "demand.n_requests": 2000})
    result = simulate(scenario)                 # in memory: nothing is written
    result.metrics["service_rate_pct"]          # the paper's metrics (dict)
    result.requests.head()                      # requests, stops, vehicles: pandas DataFrames
    result.save("runs/small")                   # the run directory of `starsplus run`
    load("runs/small") == result                # read back: the same tables, metrics and config

Scenarios come from a TOML file, a built-in name (:func:`builtin_scenarios`), a mapping, or the
embedded default (a synthetic city); ``overrides`` are ``{"section.key": value}`` or the CLI's
``--set`` strings (``"fleet.size=2000"``). ``data_dir`` is the folder ``{data}`` in paths stands for
(default: ``$STARSPLUS_DATA`` or ``../shared/data``). User errors raise :class:`StarsError`.

Progress (:mod:`starsplus.run.progress`): ``progress="auto"`` (the default) draws a bar on a terminal
(``sys.stderr.isatty()``); elsewhere (a notebook, a log file) it prints a plain line to stderr at most
every 30 s, so a short run prints nothing. ``True`` shows progress, ``False`` or ``None`` hides it, and
a callable is called as ``progress(done, total, sim_time_s)``.
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from starsplus.analysis.experiments import (
    builtin_grids,
    experiment_table,
    load_grid,
    run_experiment,
)
from starsplus.config import (
    ScenarioConfig,
    apply_override,
    builtin_scenarios,
    parse_config,
    read_scenario,
    set_key,
)
from starsplus.datadir import resolve_path
from starsplus.dispatch.protocol import Dispatcher
from starsplus.dispatch.registry import register_dispatcher
from starsplus.errors import StarsError
from starsplus.run.progress import ProgressArg
from starsplus.run.progress import reporter as _reporter
from starsplus.run.tables import run_tables
from starsplus.rundir.read import RunDir
from starsplus.rundir.schema import read_table
from starsplus.rundir.write import WALK_TABLES, RunTables, write_tables
from starsplus.sim.pipeline import load_network_of, oracle_of, simulate_scenario
from starsplus.dispatch.rebalance import Rebalancer, register_rebalancer
from starsplus.types import Network, Requests

if TYPE_CHECKING:  # for the hints only: the cover cache's modules load on use
    from starsplus.oracle.cover.store import CoverOracle
    from starsplus.oracle.matrix import MatrixOracle

__all__ = ["Dispatcher", "Rebalancer", "Result", "RunDir", "Scenario", "StarsError", "animate", "audit", "build_oracle",
           "builtin_grids", "builtin_scenarios", "compare", "experiment", "load", "load_demand", "load_network",
           "register_dispatcher", "register_rebalancer", "report", "simulate"]

#: ``{"section.key": value}`` (Python values) or ``["section.key=value", ...]`` (parsed as ``--set`` is)
Overrides = Mapping[str, Any] | Iterable[str] | None


def _plain(value: Any) -> Any:
    """A config value as TOML would hold it (paths as text)."""
    return os.fspath(value) if isinstance(value, os.PathLike) else copy.deepcopy(value)


def _apply(data: dict[str, Any], overrides: Overrides) -> None:
    if overrides is None:
        return
    if isinstance(overrides, Mapping):
        for key, value in overrides.items():
            set_key(data, key, _plain(value), source="overrides")
        return
    for assignment in [overrides] if isinstance(overrides, str) else overrides:
        apply_override(data, assignment)


def _assignments(overrides: Overrides) -> list[str]:
    """Overrides as ``--set`` strings (what experiment cells take, in other processes)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={json.dumps(_plain(v))}" for k, v in overrides.items()]
    return [overrides] if isinstance(overrides, str) else list(overrides)


class Scenario:
    """A scenario: its configuration mapping, validated, and the folder its relative paths start from.

    Make one with :meth:`default`, :meth:`builtin`, :meth:`from_toml`, :meth:`from_dict` or
    :meth:`load`; :meth:`with_overrides` gives a changed copy (a scenario is never changed in place).

    Parameters
    ----------
    data : mapping
        The TOML mapping (sections and keys as in docs/configuration.md).
    base : Path, optional
        The folder relative paths in ``data`` are taken from (default: the current folder).
    source : str
        How error messages name the scenario (a file name, ``"default scenario"``).

    Raises
    ------
    StarsError
        When ``data`` is not a valid scenario; the message names the source and the dotted key.
    """

    def __init__(self, data: Mapping[str, Any], base: str | os.PathLike | None = None, source: str = "scenario"):
        self._data = copy.deepcopy(dict(data))
        self.base = Path(base) if base is not None else Path.cwd()
        self.source = source
        self._config = parse_config(copy.deepcopy(self._data), source)

    @classmethod
    def _make(cls, data: dict[str, Any], base: Path, source: str, overrides: Overrides,
              data_dir: str | os.PathLike | None) -> Scenario:
        data = copy.deepcopy(data)
        _apply(data, overrides)
        if data_dir is not None:  # what the CLI's --data-dir does
            set_key(data, "data_dir", os.fspath(data_dir))
        return cls(data, base, source)

    @classmethod
    def load(cls, ref: str | os.PathLike | None = None, overrides: Overrides = None, *,
             data_dir: str | os.PathLike | None = None) -> Scenario:
        """What ``starsplus run REF`` runs: a TOML path, a built-in scenario's name, or None (the default).

        Parameters
        ----------
        ref : str, Path or None
            A TOML file (an existing file wins over a built-in name), a built-in name, or None.
        overrides : mapping or list of str, optional
            ``{"fleet.size": 2000}`` or ``["fleet.size=2000"]`` (as ``--set``).
        data_dir : str or Path, optional
            The real-data folder ``{data}`` stands for (as ``--data-dir``).
        """
        return cls._make(*read_scenario(None if ref is None else Path(ref)), overrides, data_dir)

    @classmethod
    def default(cls, overrides: Overrides = None, *, data_dir: str | os.PathLike | None = None) -> Scenario:
        """The embedded default scenario: a synthetic city, runs anywhere with no data files."""
        return cls.load(None, overrides, data_dir=data_dir)

    @classmethod
    def builtin(cls, name: str, overrides: Overrides = None, *, data_dir: str | os.PathLike | None = None) -> Scenario:
        """A scenario shipped with the package by name, e.g. ``"manhattan_sunday"`` (see :func:`builtin_scenarios`)."""
        scenarios = builtin_scenarios()
        if name not in scenarios:
            raise StarsError(f"no such built-in scenario; built-in ones: {', '.join(scenarios)}", source=name)
        return cls.load(scenarios[name], overrides, data_dir=data_dir)

    @classmethod
    def from_toml(cls, path: str | os.PathLike, overrides: Overrides = None, *,
                  data_dir: str | os.PathLike | None = None) -> Scenario:
        """A scenario TOML file; relative paths in it are taken from its folder."""
        return cls.load(Path(path), overrides, data_dir=data_dir)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], overrides: Overrides = None, *, base: str | os.PathLike | None = None,
                  data_dir: str | os.PathLike | None = None) -> Scenario:
        """A scenario from a mapping shaped like the TOML file.

        ``[network]`` and ``[demand]`` are required (e.g. ``{"network": {"format": "synthetic"},
        "demand": {"format": "synthetic"}, "fleet": {"size": 50}}``); other keys left out take
        their defaults. ``base`` is the folder relative paths are taken from.
        """
        return cls._make(dict(data), Path(base) if base is not None else Path.cwd(), "scenario", overrides, data_dir)

    def with_overrides(self, overrides: Overrides = None, *, data_dir: str | os.PathLike | None = None) -> Scenario:
        """A copy with ``overrides`` (and ``data_dir``) applied on top of this scenario."""
        return self._make(self._data, self.base, self.source, overrides, data_dir)

    @property
    def config(self) -> ScenarioConfig:
        """The validated configuration (:class:`starsplus.config.ScenarioConfig`)."""
        return self._config

    @property
    def data(self) -> dict[str, Any]:
        """A copy of the configuration mapping, overrides applied, before validation."""
        return copy.deepcopy(self._data)

    @property
    def name(self) -> str:
        """The scenario's ``name``."""
        return self._config.name

    def __repr__(self) -> str:
        return f"Scenario({self.name!r}, source={self.source!r})"


def _as_scenario(scenario: Scenario | ScenarioConfig | str | os.PathLike | None) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, ScenarioConfig):
        return Scenario.from_dict(scenario.model_dump(mode="json"))
    return Scenario.load(scenario)


# -------------------------------------------------------------------------------------------- results


@dataclass(eq=False, repr=False)
class Result(RunTables):
    """One simulated scenario: the tables and metrics of its run directory, in memory.

    Attributes
    ----------
    requests, stops, vehicles, nodes, edges : pandas.DataFrame
        The run directory's tables (columns in docs/outputs.md; times in seconds since the
        scenario start, distances in metres, node ids the network's own).
    batches : pandas.DataFrame or None
        Per-batch records of the ILP dispatcher, else None.
    metrics : dict
        The paper's metrics (``metrics.json``), e.g. ``service_rate_pct``, ``t_wait_s``, ``vmt_mi``.
    run_info : dict
        What ``run.json`` holds: versions, the resolved parameters, input file hashes, timings (s).
    config : ScenarioConfig
        The resolved configuration.

    Two results are equal (``==``) when their tables, metrics and config are (timings aside).
    """

    config: ScenarioConfig = field(kw_only=True)

    def save(self, run_dir: str | os.PathLike | None = None) -> Path:
        """Write the run directory (what ``starsplus run`` writes); returns its path.

        Parameters
        ----------
        run_dir : str or Path, optional
            The folder (default: the config's ``output.dir``, relative to the current folder).
        """
        out = Path(run_dir) if run_dir is not None else resolve_path(self.config.output.dir, base=Path.cwd())
        return write_tables(out, self)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Result):
            return NotImplemented
        tables = ("requests", "stops", "vehicles", "nodes", "edges")
        same_batches = (self.batches is None) == (other.batches is None) and (
            self.batches is None or self.batches.equals(other.batches))
        same_walk = sorted(self.walk) == sorted(other.walk) and all(self.walk[k].equals(other.walk[k])
                                                                    for k in self.walk)
        return (all(getattr(self, t).equals(getattr(other, t)) for t in tables) and same_batches and same_walk
                and json.dumps(self.metrics, sort_keys=True) == json.dumps(other.metrics, sort_keys=True)
                and self.config == other.config)

    __hash__ = None  # type: ignore[assignment]  # mutable, compared by value

    def __repr__(self) -> str:
        m = self.metrics
        return (f"Result({self.config.name!r}: {m.get('n_served', 0):,} of {m.get('n_requests', 0):,} requests "
                f"served ({m.get('service_rate_pct', 0.0):.2f}%), {len(self.vehicles):,} vehicles)")


def simulate(scenario: Scenario | ScenarioConfig | str | os.PathLike | None = None, *,
             progress: ProgressArg = "auto", log: Callable[[str], None] | None = None,
             network: Network | None = None, requests: Requests | None = None,
             oracle: MatrixOracle | CoverOracle | None = None, dispatcher: Dispatcher | None = None,
             rebalancer: Rebalancer | None = None) -> Result:
    """Simulate a scenario in memory.

    Parameters
    ----------
    scenario : Scenario, ScenarioConfig, str, Path or None
        The scenario; a str or Path is read as :meth:`Scenario.load` does, None is the default.
    progress : "auto", bool, callable or None
        See the module docstring.
    log : callable, optional
        Called with one line of text per step (network, demand, oracle, meeting points).
    network, requests, oracle : optional
        Parts already built (:func:`load_network`, :func:`load_demand`, :func:`build_oracle`),
        used instead of building them from the scenario: an oracle built once serves a sweep.
    dispatcher, rebalancer : optional
        Objects following :class:`~starsplus.dispatch.protocol.Dispatcher` /
        :class:`~starsplus.dispatch.rebalance.Rebalancer` (e.g. one written in Python in a notebook),
        run instead of the ones the scenario names; ``run.json`` names their classes.

    Returns
    -------
    Result
        The tables, metrics, run information and config; ``save(dir)`` writes the run directory.
    """
    sc = _as_scenario(scenario)
    with _reporter(progress, "simulating", sim_clock=True) as on_progress:
        run = simulate_scenario(sc.config, sc.base, on_progress, log, network=network, requests=requests,
                                oracle=oracle, dispatcher=dispatcher, rebalancer=rebalancer)
    tables = run_tables(run)
    del run  # the oracle and the simulation state can be large; the tables are what is kept
    return Result(**{f.name: getattr(tables, f.name) for f in fields(RunTables)}, config=sc.config)


def load(run_dir: str | os.PathLike) -> Result:
    """Read a run directory back (``starsplus run`` or :meth:`Result.save` wrote it).

    Raises
    ------
    StarsError
        When a file is missing or damaged, or the folder is not one complete run; the message names the file.
    """
    run = RunDir(Path(run_dir))
    batches = read_table(run.path, "batches.parquet", ()) if (run.path / "batches.parquet").is_file() else None
    # "files" describes the folder (the manifest checked on reading), not the run: save() writes it anew
    info = {k: v for k, v in run.run.items() if k != "files"}
    walk = {name: read_table(run.path, f"{name}.parquet", ()) for name in WALK_TABLES
            if (run.path / f"{name}.parquet").is_file()}
    return Result(run.requests, run.stops, run.vehicles, run.nodes, run.edges, batches, run.metrics, info, walk,
                  config=parse_config(run.config, str(run.path / "run.json")))


# ------------------------------------------------------------------------------ oracle, experiments


def load_network(scenario: Scenario | str | os.PathLike | None = None) -> Network:
    """The scenario's network, loaded (or generated) and clipped as its ``[network]`` section says."""
    sc = _as_scenario(scenario)
    return load_network_of(sc.config, sc.base)


def load_demand(scenario: Scenario | str | os.PathLike | None = None) -> tuple[Network, Requests]:
    """The scenario's network and requests, cleaned, windowed, scaled or composed as its ``[demand]`` says."""
    from starsplus.sim.pipeline import load_inputs

    sc = _as_scenario(scenario)
    net, req, _files = load_inputs(sc.config, sc.base)
    return net, req


def build_oracle(scenario: Scenario | str | os.PathLike | None = None, network: Network | None = None, *,
                 progress: ProgressArg = "auto", cluster: Any = None) -> MatrixOracle | CoverOracle:
    """Build (or load from the disk cache, or finish building) the scenario's distance oracle.

    Parameters
    ----------
    scenario : Scenario, str, Path or None
        The scenario (its ``[network]`` section).
    network : Network, optional
        Its network when already loaded (:func:`load_network`).
    progress : "auto", bool, callable or None
        As for :func:`simulate`; a callable is called as ``progress(partitions_done, partitions)``.
    cluster : str or distributed.Client, optional
        Build the cover cache's partitions as tasks on this Dask cluster (a scheduler address such
        as ``tcp://host:8786``, or a client); the cache is the same as a local build's, byte for
        byte, and resumes the same way. The matrix oracle is always built locally.
    """
    sc = _as_scenario(scenario)
    net = network if network is not None else load_network_of(sc.config, sc.base)
    with _reporter(progress, "cover cache partitions", sim_clock=False) as on_progress:
        return oracle_of(sc.config, sc.base, net, on_progress, cluster=cluster)


def experiment(name_or_path: str | os.PathLike, out: str | os.PathLike | None = None, *, jobs: int = 2,
               overrides: Overrides = None, cluster: str | None = None,
               log: Callable[[str], None] | None = print, only: list[str] | None = None,
               run: bool = True) -> pd.DataFrame:
    """Run (or resume) a grid of runs and return its table.

    Parameters
    ----------
    name_or_path : str or Path
        A built-in grid (:func:`builtin_grids`: ``rebalancing``, ``strategies``, ...) or a grid TOML.
    out : str or Path, optional
        The experiment folder (cells and the Markdown table; default ``runs/experiments/<name>``).
        Cells already there are not run again.
    jobs : int
        Cells run at once in local processes.
    overrides : mapping or list of str, optional
        Settings for every cell (values as TOML would write them).
    cluster : str, optional
        A Dask scheduler address: run the cells there instead.
    log : callable or None
        Called with a line per finished cell (default: print; None is silent).
    only : list of str, optional
        ``axis=value`` filters: run and tabulate only that slice of the grid (e.g.
        ``["max_walk_m=0"]``; in a suite they apply to the members that have the axis).
    run : bool
        False: run nothing, only write the tables and figures of the cells already finished (and
        return those rows), e.g. to read a long suite while it is still running elsewhere.

    Returns
    -------
    pandas.DataFrame
        The values of the Markdown table, one row per cell, indexed by the cell's folder name: the
        axes (named by dotted config key), the metrics and the paper's values (``"<column> (paper)"``).
        ``attrs`` holds ``name``, ``out`` (the folder) and ``markdown`` (the table's path).
    """
    ref = os.fspath(name_or_path)
    grid, _ = load_grid(ref)
    folder = Path(out) if out is not None else Path("runs/experiments") / grid["name"]
    path = run_experiment(ref, folder, jobs=jobs, extra=_assignments(overrides), say=log or (lambda _m: None),
                          cluster=cluster, only=only, run=run)
    table = experiment_table(ref, folder, only, done_only=not run)
    table.attrs.update({"name": grid["name"], "out": str(folder), "markdown": str(path)})
    return table


# -------------------------------------------------------------------- reading run directories


def audit(run_dir: str | os.PathLike) -> Any:
    """Check a run directory independently of the simulator (:func:`starsplus.audit.runner.audit_run`).

    Returns an ``AuditReport``: ``ok``, ``checks`` (each with its ``violations``), ``summary``.
    """
    from starsplus.audit.runner import audit_run

    return audit_run(Path(run_dir))


def report(run_dir: str | os.PathLike, out: str | os.PathLike | None = None,
           regions: str | os.PathLike | None = None, region_field: str | None = None) -> Path:
    """Write the HTML report of one run (default ``RUN_DIR/report.html``); returns its path.

    ``regions``: a polygon file of named regions (GeoJSON in any coordinate system it names, a
    ``.shp`` or a zipped shapefile), for metrics by region of origin; ``region_field``: the
    property naming the regions (default: the first of name, borough, zone, region, ... that
    every feature has).
    """
    from starsplus.analysis.report.html import write_report

    return write_report(Path(run_dir), None if out is None else Path(out), None if regions is None else Path(regions),
                        region_field=region_field)


def compare(run_dirs: Iterable[str | os.PathLike], out: str | os.PathLike = "compare.html",
            labels: list[str] | None = None, regions: str | os.PathLike | None = None,
            region_field: str | None = None) -> Path:
    """Write one HTML page with two or more runs side by side (the first is the baseline)."""
    from starsplus.analysis.report.html import write_comparison

    runs: list[Path | str] = [Path(p) for p in run_dirs]
    if len(runs) < 2:
        raise StarsError("give at least two run directories to compare", source="compare")
    return write_comparison(runs, Path(out), labels or None, None if regions is None else Path(regions),
                            region_field=region_field)


def animate(run_dir: str | os.PathLike, out: str | os.PathLike | None = None, *, start: str | float | None = None,
            minutes: float = 30.0, vehicles: int | None = None, basemap: bool = True) -> Path:
    """Write the map animation of a time window of a run (one HTML file); returns its path.

    Parameters
    ----------
    start : str or float, optional
        The window's start: a time of day ``"HH:MM"`` or seconds since the scenario start
        (default: the busiest hour).
    minutes : float
        The window's length (minutes).
    vehicles : int, optional
        Show at most this many vehicles.
    basemap : bool
        OpenStreetMap tiles under the streets when online.
    """
    from starsplus.analysis.report.animate import parse_clock, write_animation

    start_s = None
    if start is not None:
        start_s = parse_clock(str(start), RunDir(Path(run_dir)).run.get("start_datetime"))
    return write_animation(Path(run_dir), None if out is None else Path(out), start_s=start_s, duration_s=minutes * 60.0, max_vehicles=vehicles,
                           basemap=basemap)
