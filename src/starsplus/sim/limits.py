"""Limits said before they bite: a run that would not fit in memory is refused before allocating.

:func:`run_bytes` estimates, from the config and the sizes of the inputs alone, the memory a run
needs: the oracle (the full matrix; the cover cache is checked by its own builder), the
meeting-point sets (sampled: :func:`starsplus.oracle.walking.estimate_entries`), the fleet's stop
lists, the request state, the stop log and the output tables built from it. The estimates are
upper bounds of the arrays' sizes (the stop log counted at twice its rows, as it grows by
doubling; the meeting-point sets twice, as their blocks are joined), except the meeting-point
sets' sampled mean; Python's own overhead and the network are left out. :func:`check_run_fits` compares
them with the budget (``network.max_memory_gb``, else 80 % of the memory available now) and
refuses with the number needed and the settings that change it.
"""

from __future__ import annotations

from starsplus.config import ScenarioConfig
from starsplus.errors import StarsError
from starsplus.oracle.matrix import available_bytes, check_fits, fits, matrix_bytes

#: bytes per stop-list slot of a vehicle: node, request, passengers (int32), kind (int8), two float64 times
STOP_SLOT_BYTES = 4 + 4 + 4 + 1 + 8 + 8
#: bytes per vehicle outside its stop list (position, times, counters, grid buckets)
VEHICLE_BYTES = 96
#: bytes per request of the request state (times, nodes, walks, reasons) and its table row
REQUEST_BYTES = 18 * 8 + 200
#: bytes per stop-log row (7 columns) and its row in ``stops.parquet``'s table
LOG_ROW_BYTES = 33 + 96
#: stop-log rows per request (pickup, dropoff, and the waypoints and rebalancing trips around them)
LOG_ROWS_PER_REQUEST = 6
#: bytes per meeting-point entry (int32 node, float64 metres), twice: the blocks and the joined arrays
MP_ENTRY_BYTES = 2 * (4 + 8)


def run_bytes(cfg: ScenarioConfig, n_nodes: int, n_requests: int, mp_entries: int = 0) -> dict[str, int]:
    """Estimated bytes of a run's large arrays, by part (see the module docstring).

    ``mp_entries``: the (estimated) entries of the meeting-point sets, 0 for ride-pooling without them.
    """
    v = cfg.fleet.size
    log_rows = LOG_ROWS_PER_REQUEST * n_requests + (cfg.dispatch.max_stops + 4) * v
    parts = {
        "fleet stop lists": v * (cfg.dispatch.max_stops * STOP_SLOT_BYTES + VEHICLE_BYTES),
        "requests": n_requests * REQUEST_BYTES,
        "stop log": 2 * log_rows * LOG_ROW_BYTES,
        "meeting-point sets": mp_entries * MP_ENTRY_BYTES,
    }
    kind = cfg.network.oracle
    if kind == "matrix" or (kind == "auto" and fits(n_nodes, cfg.network.max_memory_gb)):
        parts["oracle matrix"] = matrix_bytes(n_nodes)
    return parts


def check_run_fits(cfg: ScenarioConfig, n_nodes: int, n_requests: int, mp_entries: int = 0) -> None:
    """Raise :class:`StarsError` when the run's estimate (:func:`run_bytes`) exceeds the memory budget."""
    if cfg.network.oracle == "matrix":
        check_fits(n_nodes, cfg.network.max_memory_gb)  # the matrix alone: its own message
    parts = run_bytes(cfg, n_nodes, n_requests, mp_entries)
    need = sum(parts.values())
    gb = cfg.network.max_memory_gb
    budget = int(gb * 1e9) if gb is not None else int(available_bytes() * 0.8)
    if need > budget:
        detail = ", ".join(f"{k} {b / 1e9:,.2f} GB" for k, b in sorted(parts.items(), key=lambda kv: -kv[1]) if b)
        raise StarsError(f"the run needs about {need / 1e9:,.2f} GB ({detail}) but only {budget / 1e9:,.2f} GB "
                         f"may be used ({'network.max_memory_gb' if gb is not None else '80% of the memory available'}"
                         "); lower fleet.size, demand.scale, constraints.max_walk_m or the time window, "
                         "or raise network.max_memory_gb",
                         source="memory")
