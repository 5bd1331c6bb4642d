"""The layouts the kernels share, defined once and by name.

numba kernels take flat vectors rather than Python objects: the scenario's scalar parameters in one
float64 vector, the dispatch counters in one int64 vector, the fleet's bookkeeping counters in
another. Each vector's layout is a tuple of names below; the integer index constants (``P_*``,
``ST_*``, ``C_*``) are derived from it, and numba reads them as compile-time constants. Python code
that reports a vector uses the names (:func:`named`), never a bare index.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

#: The integer type of the kernels' helper arguments. Kernels pass ids, positions and codes to the
#: small helpers (``insert_stop``, ``log_row``, ``reject``, ...) as ``I64(x)``: numba compiles a
#: helper once per argument type, and a literal (``K_DROPOFF``, ``-1``) is a type of its own, so
#: without it the first run compiled ``_set_state`` 11 times and ``insert_pairs`` 3 times (about
#: half of the compilation time of the default scenario).
I64 = np.int64

#: The scenario's scalar parameters (float64 vector ``sim.params``), with their units.
PARAM_NAMES = (
    "compute_delay_s",  # C_run: the decision is taken this long after the request
    "cost_drive",  # c1: weight of added driving time in the insertion cost
    "cost_hold",  # c2: weight of added holding time
    "max_extra_s",  # T_extra bound on the detour an insertion adds to riders on board (inf: none)
    "vmax_bound_mps",  # largest great-circle speed of any edge (pruning radius)
    "max_walk_m",  # D_w: walking limit (0: RP, no meeting points)
    "walk_speed_mps",
    "max_total_delay_s",  # T_total
    "insertion_paper",  # dispatch.insertion: 1 = the paper's STaRS heuristic, 0 = every (i, j)
)
P_CRUN, P_C1, P_C2, P_MAX_EXTRA, P_VMAX, P_WALK, P_WALK_SPEED, P_MAX_TOTAL, P_INSERTION = range(len(PARAM_NAMES))
N_PARAMS = len(PARAM_NAMES)

#: Dispatch counters (int64 vector ``sim.stats``), reported in ``run.json`` as ``dispatch_stats``.
#: ``skipped_by_cost_bound``: candidates of the greedy dispatcher with meeting points left out because
#: a lower bound on their cost is above the best found (:func:`starsplus.dispatch.greedy._bound_order`).
STAT_NAMES = ("requests", "grid_candidates", "within_radius", "within_bound", "insertions_evaluated",
              "served", "rejected_no_vehicle", "rejected_infeasible", "state_updates", "skipped_by_cost_bound")
(ST_REQUESTS, ST_GRID, ST_RADIUS, ST_BOUND, ST_EVALUATED, ST_SERVED, ST_NO_RANGE, ST_INFEASIBLE, ST_UPDATED,
 ST_COST_BOUND) = range(len(STAT_NAMES))
N_STATS = len(STAT_NAMES)

#: The fleet's bookkeeping counters (int64 vector ``Fleet.counters``).
COUNTER_NAMES = (
    "log_rows",  # rows of the stop log in use
    "invalid_transitions",  # state-machine inputs the paper's table forbids (asserted zero)
    "log_overflow",  # rows that did not fit the stop log (the simulation raises on any)
)
C_LOG_ROWS, C_INVALID_TRANSITIONS, C_LOG_OVERFLOW = range(len(COUNTER_NAMES))
N_COUNTERS = len(COUNTER_NAMES)


class RequestStatus(IntEnum):
    """What happened to a request (``RequestState.status``; ``requests.parquet`` has the names)."""

    PENDING = 0  #: not yet decided
    ASSIGNED = 1  #: promised to a vehicle, not yet picked up
    ONBOARD = 2  #: picked up
    DELIVERED = 3  #: dropped off
    REJECTED = 4  #: refused (``RequestState.reason`` says why)


# the kernels' integer codes (numba reads module-level ints as constants)
PENDING, ASSIGNED, ONBOARD, DELIVERED, REJECTED = (int(s) for s in RequestStatus)


def named(names: tuple[str, ...], vector: np.ndarray) -> dict[str, float | int]:
    """A layout vector as ``{name: value}`` (for ``run.json`` and messages)."""
    if len(vector) != len(names):
        raise ValueError(f"vector of {len(vector)} values for a layout of {len(names)} names")
    return {k: (int(v) if np.issubdtype(np.asarray(vector).dtype, np.integer) else float(v))
            for k, v in zip(names, vector)}
