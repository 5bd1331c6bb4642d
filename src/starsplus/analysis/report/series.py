"""Time series of a run, from its stop log: fleet states, riders on board, requests per period.

A vehicle's timeline is cut at its stops (``stops.parquet``, in driving order). At stop ``i``
it dwells from ``arrival_time`` to ``departure_time`` (NaN: until the end of the run), then
drives to stop ``i + 1``. Its state (the paper's state machine):

* **Transition-hold** while it holds at a pickup for a walking rider (``hold_s > 0``);
* **offline** while it dwells at a ``deactivate`` stop;
* **For-share** while at least one rider is on board;
* **For-hire** otherwise (idle, roaming, rebalancing, or driving empty to a pickup).

Counts over time come from a sweep over interval ends (``O(k log k)`` for ``k`` intervals),
sampled at regular times.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

STATES = ("For-hire", "For-share", "Transition-hold", "offline")
FOR_HIRE, FOR_SHARE, HOLD, OFFLINE = range(len(STATES))


def stop_states(stops: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per stop (rows grouped by vehicle in driving order): the state and riders on board while
    standing there, and while driving the leg after it: ``(dwell_state, drive_state, dwell_onboard,
    drive_onboard)``; states index :data:`STATES`."""
    veh = stops["vehicle_id"].to_numpy(np.int64)
    kind = stops["kind"].to_numpy(object)
    pas = stops["passengers"].to_numpy(np.int64)
    hold = stops["hold_s"].to_numpy(np.float64) if "hold_s" in stops else np.zeros(len(stops))
    n = veh.size
    first = np.r_[True, veh[1:] != veh[:-1]] if n else np.zeros(0, bool)
    # riders on board after stop i (so while driving to stop i + 1), from a running sum per vehicle
    csum = np.cumsum(pas)
    base = np.maximum.accumulate(np.where(first, np.arange(n), 0)) if n else np.zeros(0, np.int64)
    after = csum - (csum[base] - pas[base])
    # riders board when the vehicle leaves a pickup (after the hold) and alight when it reaches a dropoff
    dwell_onboard = np.where(kind == "dropoff", after, after - pas)
    dwell = np.where(dwell_onboard > 0, FOR_SHARE, FOR_HIRE)
    dwell = np.where((kind == "pickup") & (np.nan_to_num(hold) > 0), HOLD, dwell)  # the paper's Wait Stop
    dwell = np.where(kind == "deactivate", OFFLINE, dwell)
    drive = np.where(after > 0, FOR_SHARE, FOR_HIRE)
    return dwell.astype(np.int8), drive.astype(np.int8), dwell_onboard, after


def state_intervals(stops: pd.DataFrame, horizon_s: float) -> pd.DataFrame:
    """Every vehicle's timeline as intervals ``vehicle_id, t0, t1, state, onboard`` (seconds, riders).

    ``state`` indexes :data:`STATES`; ``onboard`` is the riders on board during the interval. A
    vehicle's last stop lasts until ``horizon_s`` (use :func:`end_of_run`).
    """
    veh = stops["vehicle_id"].to_numpy(np.int64)
    arr = stops["arrival_time"].to_numpy(np.float64)
    dep = stops["departure_time"].to_numpy(np.float64)
    if veh.size == 0:
        return pd.DataFrame({"vehicle_id": [], "t0": [], "t1": [], "state": [], "onboard": []})
    dwell_state, drive_state, dwell_onboard, after = stop_states(stops)
    last = np.r_[veh[1:] != veh[:-1], True]
    dep_end = np.where(np.isnan(dep), horizon_s, dep)
    # dwell at stop i: [arr_i, dep_i]; drive from stop i to stop i + 1: [dep_i, arr_{i+1}]
    nxt_arr = np.r_[arr[1:], np.nan]
    drive = ~last & ~np.isnan(dep)
    out = pd.DataFrame({
        "vehicle_id": np.r_[veh, veh[drive]], "t0": np.r_[arr, dep[drive]],
        "t1": np.minimum(np.r_[dep_end, nxt_arr[drive]], horizon_s),
        "state": np.r_[dwell_state, drive_state[drive]].astype(np.int8),
        "onboard": np.r_[dwell_onboard, after[drive]].astype(np.int32),
    })
    return out[out["t1"] > out["t0"]].sort_values(["vehicle_id", "t0"], kind="stable").reset_index(drop=True)


def sample_times(horizon_s: float, step_s: float = 300.0) -> np.ndarray:
    """Regular sample times ``0, step, ...`` before the horizon (seconds)."""
    return np.arange(0.0, max(horizon_s, 0.0), step_s)


def _active(t0: np.ndarray, t1: np.ndarray, weight: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Sum of ``weight`` over the intervals ``[t0, t1)`` that contain each time."""
    starts = np.argsort(t0, kind="stable")
    ends = np.argsort(t1, kind="stable")
    cs = np.r_[0.0, np.cumsum(weight[starts])]
    ce = np.r_[0.0, np.cumsum(weight[ends])]
    return cs[np.searchsorted(t0[starts], times, side="right")] - ce[np.searchsorted(t1[ends], times, side="right")]


def fleet_states(intervals: pd.DataFrame, times: np.ndarray) -> pd.DataFrame:
    """Vehicles in each state at each sample time: columns ``time_s`` and one per :data:`STATES`."""
    t0, t1 = intervals["t0"].to_numpy(np.float64), intervals["t1"].to_numpy(np.float64)
    state = intervals["state"].to_numpy()
    out = {"time_s": times}
    for k, name in enumerate(STATES):
        sel = state == k
        out[name] = _active(t0[sel], t1[sel], np.ones(int(sel.sum())), times)
    return pd.DataFrame(out)


def vehicles_carrying(intervals: pd.DataFrame, times: np.ndarray) -> np.ndarray:
    """Vehicles with at least one rider on board at each sample time (For-share, and Transition-hold
    with riders on board)."""
    sel = intervals["onboard"].to_numpy() > 0
    return _active(intervals["t0"].to_numpy(np.float64)[sel], intervals["t1"].to_numpy(np.float64)[sel],
                   np.ones(int(sel.sum())), times)


def riders_on_board(intervals: pd.DataFrame, times: np.ndarray) -> np.ndarray:
    """Riders on board over the whole fleet at each sample time."""
    return _active(intervals["t0"].to_numpy(np.float64), intervals["t1"].to_numpy(np.float64),
                   intervals["onboard"].to_numpy(np.float64), times)


def requests_per_period(requests: pd.DataFrame, horizon_s: float, step_s: float = 900.0) -> pd.DataFrame:
    """Requests, served and rejected per period of request time: ``time_s`` (period start) and counts."""
    edges = sample_times(horizon_s, step_s)
    edges = np.r_[edges, edges[-1] + step_s] if edges.size else np.array([0.0, step_s])
    t = requests["request_time"].to_numpy(np.float64)
    served = (requests["status"] == "served").to_numpy()
    total, _ = np.histogram(t, edges)
    ok, _ = np.histogram(t[served], edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(total > 0, 100.0 * ok / np.maximum(total, 1), np.nan)
    return pd.DataFrame({"time_s": edges[:-1], "requests": total, "served": ok, "rejected": total - ok,
                         "service_rate_pct": rate})
