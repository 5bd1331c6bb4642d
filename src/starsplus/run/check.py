"""``starsplus check``: a scenario's inputs loaded and described without simulating, in seconds.

:func:`check_inputs` loads the network (and the walking network of ``[walk]``) and the demand,
and says what they hold (:mod:`starsplus.sim.inputcheck`: sizes, strongly connected share,
coordinates, edge-time source, every input row by reason), with the memory estimate, the
meeting-point set sizes and whether the output folder may be written; one line per problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from starsplus.config import ScenarioConfig
from starsplus.errors import StarsError
from starsplus.oracle.walking import estimate_entries
from starsplus.rundir.atomic import refuse_foreign
from starsplus.sim.inputcheck import demand_lines, dropped_warning, network_lines
from starsplus.sim.limits import check_run_fits, run_bytes
from starsplus.sim.pipeline import load_inputs, walk_network_of
from starsplus.sim.simulate import check_fleet_fits

__all__ = ["InputCheck", "check_inputs"]


@dataclass
class InputCheck:
    """What :func:`check_inputs` found: lines to print and one line per problem."""

    lines: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No problem found."""
        return not self.problems


def check_inputs(cfg: ScenarioConfig, base: Path, out_dir: Path | None = None) -> InputCheck:
    """Load a scenario's inputs without simulating and say what they hold (see the module docstring).

    Parameters
    ----------
    cfg : ScenarioConfig
    base : Path
        The folder the scenario's relative paths are taken from.
    out_dir : Path, optional
        The run directory the run would write (checked: it must be absent, empty or a run directory).

    Returns
    -------
    InputCheck
        Lines and problems; a problem that stops loading (a bad file) is one problem line.
    """
    out = InputCheck()
    if out_dir is not None:
        try:
            refuse_foreign(out_dir)
            out.lines.append(f"output: {out_dir} ({'a run directory, replaced' if out_dir.exists() else 'new'})")
        except StarsError as exc:
            out.problems.append(str(exc))
    try:
        net, req, _files = load_inputs(cfg, base)
    except StarsError as exc:
        out.problems.append(str(exc))
        return out
    out.lines += network_lines(net)
    walk = None
    try:
        walk = walk_network_of(cfg, base, net)
    except StarsError as exc:
        out.problems.append(str(exc))
    if walk is not None:
        out.lines += network_lines(walk.net, "walking network", times=False)
        out.lines.append(f"  links: {walk.linked:,} of {net.n_nodes:,} driving nodes within "
                         f"{walk.max_link_m:g} m of a walking node")
        if walk.linked < 0.5 * net.n_nodes:
            out.problems.append(f"walk: only {walk.linked:,} of {net.n_nodes:,} driving nodes are within "
                                f"walk.max_link_m = {walk.max_link_m:g} m of the walking network (another area?)")
    out.lines += demand_lines(req)
    warn = dropped_warning(req)
    if warn:
        out.problems.append(warn.removeprefix("warning: "))
    entries = 0
    if cfg.constraints.max_walk_m > 0:
        entries = estimate_entries(net, cfg.constraints.max_walk_m, walk)
        out.lines.append(f"meeting points: within {cfg.constraints.max_walk_m:g} m, about "
                         f"{entries / max(net.n_nodes, 1):.1f} per node ({entries:,} entries, sampled)")
    parts = run_bytes(cfg, net.n_nodes, len(req), entries)
    out.lines.append(f"memory: about {sum(parts.values()) / 1e9:,.2f} GB ("
                     + ", ".join(f"{k} {b / 1e9:,.2f} GB" for k, b in parts.items() if b) + ")")
    for check in (lambda: check_fleet_fits(cfg, net), lambda: check_run_fits(cfg, net.n_nodes, len(req), entries)):
        try:
            check()
        except StarsError as exc:
            out.problems.append(str(exc))
    return out
