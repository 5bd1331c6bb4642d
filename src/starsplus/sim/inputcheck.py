"""What a scenario's inputs hold, in a few lines: the first lines of ``starsplus run`` and of
``starsplus check`` (:mod:`starsplus.run.check`).

:func:`network_lines` and :func:`demand_lines` describe a loaded network and demand (sizes, the
strongly connected share, coordinate ranges and system, which edge times are used and how many
were replaced; every input row accounted for by reason); :func:`dropped_warning` warns when much
of the demand was dropped, naming the biggest reason.
"""

from __future__ import annotations

from starsplus.inputs.cleaning import REASONS
from starsplus.types import Network, Requests

__all__ = ["DROP_WARN_SHARE", "demand_lines", "dropped_warning", "network_lines"]

#: ``starsplus run`` warns when more than this share of the demand's input rows is dropped
DROP_WARN_SHARE = 0.20


def network_lines(net: Network, what: str = "network", times: bool = True) -> list[str]:
    """Size, strongly connected share, coordinate ranges and system, and (``times``) the edge-time source."""
    info = net.info
    before = int(info.get("nodes_before_scc", net.n_nodes + net.dropped_nodes)) or 1
    lines = [(f"{what} {net.name}: {net.n_nodes:,} nodes, {net.n_edges:,} edges; the largest strongly connected "
              f"component holds {net.n_nodes / before:.1%} of the {before:,} nodes ({net.dropped_nodes:,} dropped)")]
    if net.n_nodes:
        lines.append(f"  coordinates: lon {net.lon.min():.5f} to {net.lon.max():.5f}, lat {net.lat.min():.5f} to "
                     f"{net.lat.max():.5f} (WGS84; read as {info.get('crs', 'EPSG:4326 (lon/lat)')})")
    if not times:
        return lines
    used, asked = info.get("weights"), info.get("weights_asked", info.get("weights"))
    if used == "network":
        line = f"  edge times: the file's own ({info.get('edge_times_replaced', 0):,} missing, zero or negative " \
               f"replaced by length / {info.get('speed_mph', 0):g} mph"
        raised = int(info.get("edge_times_raised", 0))
        lines.append(line + (f"; {raised:,} raised to {info.get('min_edge_time_s')} s)" if raised else ")"))
    elif used == "speed":
        why = "network.weights = 'speed'" if asked == "speed" else "the file has none"
        lines.append(f"  edge times: length / {info.get('speed_mph', 0):g} mph ({why})")
    return lines


def _counts(cleaning: dict) -> tuple[int, int, dict[str, int]]:
    """Input rows, kept, and the dropped rows by reason (every reason the loaders count)."""
    rows = int(cleaning.get("input_rows", 0))
    kept = int(cleaning.get("kept", 0))
    names = REASONS + ("outside_time_window",)
    return rows, kept, {k: int(cleaning.get(k, 0)) for k in names if int(cleaning.get(k, 0) or 0)}


def demand_lines(req: Requests) -> list[str]:
    """Every input row accounted for: kept, or dropped under one reason (with its share)."""
    cleaning = req.cleaning if isinstance(req.cleaning, dict) else {}
    if "input_rows" not in cleaning:
        return [f"demand: {len(req):,} requests"]
    rows, _kept, dropped = _counts(cleaning)
    lines = [f"demand: {len(req):,} requests kept of {rows:,} rows"]
    for reason, k in sorted(dropped.items(), key=lambda kv: -kv[1]):
        lines.append(f"  dropped {reason}: {k:,} ({k / max(rows, 1):.1%})")
    if "composite" in cleaning:
        lines.append("  a composite day: composed from real pieces, not a real day (run.json: demand.cleaning)")
    return lines


def dropped_warning(req: Requests, share: float = DROP_WARN_SHARE) -> str | None:
    """A warning when more than ``share`` of the input rows were dropped, naming the biggest reason."""
    cleaning = req.cleaning if isinstance(req.cleaning, dict) else {}
    if "input_rows" not in cleaning:
        return None
    rows, kept, dropped = _counts(cleaning)
    lost = rows - kept
    if rows == 0 or lost <= share * rows or not dropped:
        return None
    reason, k = max(dropped.items(), key=lambda kv: kv[1])
    hint = {"outside_network": " (the network does not cover them: a larger network, network.clip, or "
                               "demand.max_snap_m)",
            "outside_time_window": " (demand.start / demand.end)",
            "missing_coordinates": " (coordinates not lon/lat? set demand.crs)"}.get(reason, "")
    return (f"warning: {lost:,} of {rows:,} demand rows ({lost / rows:.0%}) were dropped; the biggest reason is "
            f"{reason}: {k:,}{hint}")
