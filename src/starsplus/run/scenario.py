"""One run, config to run directory: simulate a scenario, then write its run directory.

The path the command line, the Python API and the experiments share (:func:`run_scenario`), above
the run directory's contract (:mod:`starsplus.rundir`, which imports nothing of the simulator).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from starsplus.config import ScenarioConfig
from starsplus.datadir import resolve_path
from starsplus.run.tables import run_tables
from starsplus.rundir.atomic import refuse_foreign
from starsplus.rundir.write import write_tables
from starsplus.sim.pipeline import simulate_scenario

__all__ = ["checkpoint_of", "run_scenario"]


def run_scenario(cfg: ScenarioConfig, base: Path, out_dir: str | Path | None = None,
                 progress: Callable[[int, int, float], None] | None = None,
                 log: Callable[[str], None] | None = None) -> tuple[dict, Path]:
    """Simulate a scenario and write its run directory.

    Parameters
    ----------
    cfg : ScenarioConfig
        The validated scenario.
    base : Path
        The folder relative paths of the scenario are taken from.
    out_dir : str or Path, optional
        The run directory (default: the config's ``output.dir``, relative to the current folder).
    progress, log : callable, optional
        As for :func:`starsplus.sim.pipeline.simulate_scenario`.

    Returns
    -------
    tuple of (dict, Path)
        The metrics and the run directory.
    """
    out = Path(out_dir) if out_dir is not None else resolve_path(cfg.output.dir, base=Path.cwd())
    refuse_foreign(out)  # before simulating, not after
    checkpoint = checkpoint_of(out)
    tables = run_tables(simulate_scenario(cfg, base, progress, log, checkpoint))
    written = write_tables(out, tables)
    checkpoint.unlink(missing_ok=True)  # written: nothing left to resume
    return tables.metrics, written


def checkpoint_of(run_dir: str | Path) -> Path:
    """The checkpoint file of the run directory ``run_dir`` (``output.checkpoint_s``): beside it."""
    out = Path(run_dir)
    return out.with_name(out.name + ".checkpoint")
