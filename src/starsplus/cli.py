"""Command line: ``starsplus run``, ``check``, ``list``, ``audit``, ``report``, ``compare``, ``animate``,
``experiment``, ``oracle``, ``demand compose``; ``starsplus --version``.

Thin: parse, call one function of the Python API (:mod:`starsplus.api`), print. Each command
imports the API itself: the simulator's imports take seconds that ``--help`` need not wait for.

Every user error is printed on one line (``error: <file or key>: <what was expected>``) and
exits with status 2; a failed audit exits with status 1.
"""

from __future__ import annotations

import atexit
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from starsplus.config import ScenarioConfig
from starsplus.errors import StarsError
from starsplus.rundir.metrics import COLUMNS


def _config_reference() -> str:
    lines = ["Configuration keys (TOML sections; override any with --set section.key=value):"]
    for name, field in ScenarioConfig.model_fields.items():
        model = getattr(field.annotation, "model_fields", None)
        if model:
            lines.append(f"  [{name}] " + ", ".join(model))
    return "\n\n".join(lines)


app = typer.Typer(add_completion=False, no_args_is_help=True, help="STaRS+ ride-pooling fleet simulator.",
                  pretty_exceptions_enable=False, rich_markup_mode=None)
console = Console(stderr=True)
out_console = Console()

DataDir = Annotated[Path | None, typer.Option(help="real data folder, used for {data} in paths "
                                                   "(default: $STARSPLUS_DATA or ../shared/data)")]


RegionField = Annotated[str | None, typer.Option(help="the property (.dbf field) naming the regions, e.g. zone "
                                                   "(default: the first of name, borough, zone, region, ... every "
                                                   "feature has)")]


def _version(value: bool) -> None:
    if value:
        from starsplus import __version__

        out_console.print(f"starsplus {__version__}")
        raise typer.Exit()


@app.callback()
def _options(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                   help="print the version and exit")] = False) -> None:
    """STaRS+ ride-pooling fleet simulator."""


def _use_data_dir(data_dir: Path | None) -> None:
    """``--data-dir`` for what reads its scenarios itself (grids, worker processes): the variable wins."""
    if data_dir is not None:
        if not data_dir.is_dir():
            raise StarsError("data directory does not exist", source=str(data_dir))
        os.environ["STARSPLUS_DATA"] = str(data_dir.resolve())


def _metrics_table(metrics: dict, t_exe: float | None, title: str) -> Table:
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, label, digits in COLUMNS:
        value = t_exe if key == "t_exe_s" else metrics.get(key)
        table.add_row(label, "-" if value is None else f"{value:,.{digits}f}")
    table.add_row("served / requests", f"{metrics['n_served']:,} / {metrics['n_requests']:,}")
    for reason, n in metrics.get("rejected_by_reason", {}).items():
        table.add_row(f"rejected: {reason}", f"{n:,}")
    return table


@app.command(epilog=_config_reference())
def run(
    config: Annotated[str | None, typer.Argument(help="scenario TOML file or built-in scenario name (e.g. "
                                                         "manhattan_sunday); omitted: the embedded default "
                                                         "scenario (a synthetic city)")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="run directory to write "
                                                "(default: [output] dir of the config)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="override a config key, e.g. "
                                                      "--set fleet.size=2000 (repeatable)")] = None,
    data_dir: DataDir = None,
    seed: Annotated[int | None, typer.Option(help="scenario seed (initial positions, jitter, rebalancing)")] = None,
    progress: Annotated[bool, typer.Option(help="show the progress bar")] = True,
    json_out: Annotated[bool, typer.Option("--json", help="print the metrics as JSON instead of a table")] = False,
) -> None:
    """Simulate a scenario and write its run directory (requests, stops, vehicles, metrics, run.json)."""
    from starsplus import api

    overrides = list(set_ or [])
    if seed is not None:
        overrides.append(f"seed={seed}")
    scenario = api.Scenario.load(config, overrides, data_dir=data_dir)
    from starsplus._compile.cache import compile_notice
    from starsplus.datadir import resolve_path
    from starsplus.rundir.atomic import refuse_foreign

    target = out if out is not None else resolve_path(scenario.config.output.dir, base=Path.cwd())
    refuse_foreign(target)  # before the simulation, not after it
    with compile_notice(_say):
        result = api.simulate(scenario, progress=progress, log=_say)
    out_dir = result.save(target)
    cfg, metrics = result.config, result.metrics
    timings = result.run_info["timings_s"]
    t_exe = timings["simulate_s"]
    extra = {"t_exe_s": t_exe}
    if "t_iteration_mean_s" in timings:
        extra["t_iteration_s"] = timings["t_iteration_mean_s"]
    if json_out:
        out_console.print_json(json.dumps({**metrics, **extra}))
    else:
        table = _metrics_table(metrics, t_exe, f"{cfg.name} ({cfg.fleet.size} vehicles, {cfg.dispatch.strategy})")
        if "t_iteration_s" in extra:
            table.add_row("t_iteration (s, mean per batch)", f"{extra['t_iteration_s']:.3f}")
        out_console.print(table)
        out_console.print(f"run directory: {out_dir}")
        out_console.print(f"next: starsplus report {out_dir} · starsplus audit {out_dir} · starsplus animate "
                          f"{out_dir}", markup=False, highlight=False)


@app.command()
def check(
    config: Annotated[str | None, typer.Argument(help="scenario TOML file or built-in scenario name; omitted: "
                                                         "the default scenario")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="the run directory a run would write "
                                                "(default: [output] dir of the config)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="override a config key (repeatable)")] = None,
    data_dir: DataDir = None,
) -> None:
    """Load the network and the demand and say what they hold, without simulating; exit 2 on a problem."""
    from starsplus import api
    from starsplus.datadir import resolve_path
    from starsplus.run.check import check_inputs

    scenario = api.Scenario.load(config, list(set_ or []), data_dir=data_dir)
    target = out if out is not None else resolve_path(scenario.config.output.dir, base=Path.cwd())
    t0 = time.perf_counter()
    found = check_inputs(scenario.config, scenario.base, target)
    for line in found.lines:
        out_console.print(line, markup=False, highlight=False, soft_wrap=True)
    for problem in found.problems:
        console.print(f"problem: {problem}", markup=False, highlight=False, soft_wrap=True)
    verdict = "ok" if found.ok else f"{len(found.problems)} problem(s)"
    out_console.print(f"check: {verdict} ({time.perf_counter() - t0:.1f} s)", markup=False, highlight=False)
    if not found.ok:
        raise typer.Exit(2)


@app.command("list")
def list_(
    what: Annotated[str | None, typer.Argument(help="scenarios, grids, dispatchers, rebalancers or formats "
                                                     "(default: all)")] = None,
) -> None:
    """List the built-in scenarios and grids, the dispatchers, the rebalancers and the input formats."""
    from typing import Any, get_args

    from starsplus.analysis.grid import builtin_grids
    from starsplus.config import DemandConfig, NetworkConfig, builtin_scenarios
    from starsplus.dispatch.registry import DISPATCHERS
    from starsplus.errors import did_you_mean
    from starsplus.dispatch.rebalance import REBALANCERS

    def choices(model: Any, key: str) -> list[str]:
        return [str(a) for a in get_args(model.model_fields[key].annotation)]

    groups = {"scenarios": sorted(builtin_scenarios()), "grids": sorted(builtin_grids()),
              "dispatchers": list(DISPATCHERS), "rebalancers": list(REBALANCERS),
              "formats": [f"network: {', '.join(choices(NetworkConfig, 'format'))}",
                          f"demand: {', '.join(choices(DemandConfig, 'format'))}"]}
    if what is not None and what not in groups:
        raise StarsError(f"nothing to list by that name{did_you_mean(what, groups)}; one of {', '.join(groups)}",
                         source=what)
    for name, items in groups.items():
        if what in (None, name):
            out_console.print(f"{name}: " + (", ".join(items) if name != "formats" else "; ".join(items)),
                              markup=False, highlight=False, soft_wrap=True)


@app.command()
def oracle(
    config: Annotated[str | None, typer.Argument(help="scenario TOML file or built-in scenario name "
                                                         "(its [network] section)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="override a config key (repeatable)")] = None,
    progress: Annotated[bool, typer.Option(help="show the progress bar")] = True,
    cluster: Annotated[str | None, typer.Option(help="Dask scheduler address (e.g. tcp://host:8786): build the "
                                                      "cover cache's partitions as tasks there")] = None,
    data_dir: DataDir = None,
) -> None:
    """Build (or finish building, after an interruption) the scenario's distance oracle, and describe it."""
    from starsplus import api
    from starsplus.oracle.matrix import MatrixOracle

    scenario = api.Scenario.load(config, list(set_ or []), data_dir=data_dir)
    net = api.load_network(scenario)
    t0 = time.perf_counter()
    orc = api.build_oracle(scenario, net, progress=progress, cluster=cluster)
    kind = "full matrix" if isinstance(orc, MatrixOracle) else "cover cache"
    if cluster and isinstance(orc, MatrixOracle):
        out_console.print("note: --cluster builds the cover cache (network.oracle = \"cache\"); the matrix was "
                          "built here")
    out_console.print(f"{net.name}: {net.n_nodes:,} nodes, {net.n_edges:,} edges; {kind}, "
                      f"{orc.nbytes / 1e9:.3f} GB, {'loaded' if orc.cache_hit else 'built'} in "
                      f"{time.perf_counter() - t0:.1f} s")
    info = None if isinstance(orc, MatrixOracle) else orc.info
    if info:
        out_console.print_json(json.dumps(info))


demand_app = typer.Typer(no_args_is_help=True, help="Demand: compose a day (and more to come).")
app.add_typer(demand_app, name="demand")


@demand_app.command("compose")
def demand_compose(
    config: Annotated[str, typer.Argument(help="scenario TOML file or built-in scenario name with "
                                               "demand.format = \"composite\" (e.g. nyc_day)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="the table to write (.csv, .csv.gz or .parquet)")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="override a config key (repeatable)")] = None,
    data_dir: DataDir = None,
) -> None:
    """Write a scenario's composite day as our request table, with OUT.provenance.json beside it."""
    from starsplus import api
    from starsplus.inputs.compose import node_zones, write_composed
    from starsplus.sim.pipeline import input_files

    scenario = api.Scenario.load(config, list(set_ or []), data_dir=data_dir)
    if scenario.config.demand.format != "composite":
        raise StarsError(f"demand.format is {scenario.config.demand.format!r}, not 'composite': nothing to compose",
                         source=config)
    net, req = api.load_demand(scenario)
    zones = node_zones(net, input_files(scenario.config, scenario.base)["demand.compose.zones"])
    meta = write_composed(req, net, zones, out)
    by = req.cleaning["composite"]["composed_by_origin"]
    out_console.print(f"{out}: {len(req):,} requests (a composite day), by region of origin: "
                      + ", ".join(f"{k} {v:,}" for k, v in sorted(by.items(), key=lambda kv: -kv[1])))
    out_console.print(f"provenance: {meta}")


@app.command()
def audit(
    run_dir: Annotated[Path, typer.Argument(help="a run directory written by `starsplus run`")],
    max_show: Annotated[int, typer.Option(help="violations to print per check")] = 5,
) -> None:
    """Re-check a run directory independently of the simulator; exit 1 on any violation."""
    from starsplus import api

    report = api.audit(run_dir)
    for check in report.checks:
        mark = "[green]ok[/green]" if not check.violations else f"[red]{len(check.violations)} violation(s)[/red]"
        out_console.print(f"{check.name:<40} {mark}")
        for v in check.violations[:max_show]:
            out_console.print(f"    {v}")
    if not report.ok:
        out_console.print(f"[red]audit failed: {report.n_violations} violation(s)[/red]")
        raise typer.Exit(1)
    out_console.print(f"[green]audit passed[/green]: {report.summary}")


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="a run directory written by `starsplus run`")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="HTML file (default: RUN_DIR/report.html)")] = None,
    regions: Annotated[Path | None, typer.Option(help="polygon file of named regions (GeoJSON in any coordinate "
                                                      "system it names, .shp or zipped shapefile): metrics by region "
                                                      "of origin (default: the network's clip polygons)")] = None,
    region_field: RegionField = None,
) -> None:
    """Write a self-contained HTML report of one run (metrics, distributions, fleet over the day, maps)."""
    from starsplus import api

    path = api.report(run_dir, out, regions, region_field)
    out_console.print(f"report: {path} (figures in {path.with_name(path.stem + '_files')})")


@app.command()
def compare(
    run_dirs: Annotated[list[Path], typer.Argument(help="two or more run directories; the first is the baseline")],
    out: Annotated[Path, typer.Option("--out", "-o", help="HTML file")] = Path("compare.html"),
    label: Annotated[list[str] | None, typer.Option("--label", help="a name per run, in order (repeatable)")] = None,
    regions: Annotated[Path | None, typer.Option(help="polygon file of named regions (GeoJSON, .shp or zipped "
                                                      "shapefile): metrics by region of origin")] = None,
    region_field: RegionField = None,
) -> None:
    """Write one HTML page with several runs side by side, differences from the first highlighted."""
    from starsplus import api

    path = api.compare(run_dirs, out, label or None, regions, region_field)
    out_console.print(f"comparison: {path} (figures in {path.with_name(path.stem + '_files')})")


@app.command()
def animate(
    run_dir: Annotated[Path, typer.Argument(help="a run directory written by `starsplus run`")],
    start: Annotated[str | None, typer.Option(help="window start: time of day HH:MM, or seconds since the "
                                                   "scenario start (default: the busiest hour)")] = None,
    minutes: Annotated[float, typer.Option(help="window length (minutes)")] = 30.0,
    vehicles: Annotated[int | None, typer.Option(help="show at most this many vehicles")] = None,
    basemap: Annotated[bool, typer.Option(help="OpenStreetMap tiles under the streets when online")] = True,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="HTML file (default: RUN_DIR/animation.html)")] = None,
) -> None:
    """Write an interactive map animation of a time window of a run: one HTML file that opens offline."""
    from starsplus import api

    path = api.animate(run_dir, out, start=start, minutes=minutes, vehicles=vehicles, basemap=basemap)
    out_console.print(f"animation: {path}")


@app.command()
def experiment(
    name: Annotated[str, typer.Argument(help="a built-in experiment (paper: every table of the paper; synthetic: "
                                             "no data needed; rebalancing, strategies, fleet, walk, ...: "
                                             "`starsplus list grids`) or a grid TOML file")],
    out: Annotated[Path, typer.Option("--out", "-o", help="experiment folder (cells and the table)")] = Path(
        "runs/experiments"),
    jobs: Annotated[int, typer.Option(help="cells run in parallel on this machine")] = 2,
    set_: Annotated[list[str] | None, typer.Option("--set", help="override a config key in every cell")] = None,
    cluster: Annotated[str | None, typer.Option(help="Dask scheduler address (e.g. tcp://host:8786): run the "
                                                     "cells there instead of on local processes")] = None,
    only: Annotated[list[str] | None, typer.Option("--only", help="run only the cells with this axis value, "
                                                                  "e.g. --only max_walk_m=0, or without it: "
                                                                  "--only 'strategy!=ilp' (repeatable)")] = None,
    run: Annotated[bool, typer.Option("--run/--tables-only",
                                      help="--tables-only: run nothing; write the tables of the cells already "
                                           "finished")] = True,
    data_dir: DataDir = None,
) -> None:
    """Run (or resume) a grid of runs; write its Markdown table beside the paper's values, and figures."""
    from starsplus import api

    _use_data_dir(data_dir)
    table = api.experiment(name, out / name if not name.endswith(".toml") else out, jobs=jobs,
                           overrides=set_ or [], cluster=cluster, log=_say, only=only or None, run=run)
    path = Path(table.attrs["markdown"])
    out_console.print(path.read_text())
    out_console.print(f"table: {path}")


def _say(message: str) -> None:
    """Print a progress message as it is (no rich markup: names may hold brackets)."""
    console.print(message, markup=False, highlight=False, soft_wrap=True)  # one line each: logs stay greppable


def _one_line_notes() -> None:
    """Print the warnings meant for users (a damaged cache entry rebuilt) as one line each."""
    import warnings

    from starsplus.diskcache import CacheRebuilt

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001 (warnings' signature)
        if issubclass(category, CacheRebuilt):
            console.print(f"note: {message}", markup=False, highlight=False, soft_wrap=True)  # one line
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def main() -> None:
    """Entry point: run the app, turning user errors into one line and exit status 2."""
    try:
        _main()
    except SystemExit as exc:
        _leave(exc.code)
    _leave(0)


def _leave(code: int | str | None) -> None:
    """Exit with ``code`` without tearing the interpreter down (about 1 s after a run: numba's
    compiled modules, pandas, scipy), once the exit handlers have run and the output is flushed.
    Every file is closed by then (all writes use ``with``). This also leaves at once after Ctrl-C
    during a HiGHS solve (its daemon thread would run on, and finalising the interpreter beside it
    is unsafe); with a non-daemon thread still running, the normal exit waits for it instead."""
    if isinstance(code, str):
        print(code, file=sys.stderr)
        code = 1
    status = 0 if code is None else int(code)
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        sys.exit(status)
    atexit._run_exitfuncs()  # what a normal exit runs first: numba's temporary folders, logging
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _main() -> None:
    _one_line_notes()
    try:
        app()
    except StarsError as exc:
        console.print(f"[red]error:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except OSError as exc:  # e.g. an output folder that cannot be written: a user error, not a bug
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        console.print(f"[red]error:[/red] {escape(exc.strerror or str(exc))}{escape(where)}", highlight=False,
                      soft_wrap=True)
        sys.exit(2)
    except KeyboardInterrupt:
        console.print("interrupted")
        sys.exit(130)
    except SystemExit as exc:
        if exc.code == 130:  # typer turns Ctrl-C into a silent exit 130: say why
            console.print("interrupted")
        raise


if __name__ == "__main__":
    main()
