"""The paper's metrics (Table 'Notations'), computed from a run directory's tables alone.

Definitions (all means are over *served* requests unless said otherwise):

* ``service_rate_pct``: served requests / requests, in percent.
* ``t_wait_s``: pickup (boarding) time - request time; includes the computation delay C_run.
* ``t_extra_s``: in-vehicle delay, (dropoff time - pickup time) - direct travel time.
* ``t_total_s``: total delay, t_wait + t_extra = dropoff time - request time - direct time.
* ``vmt_mi``: miles driven per vehicle over the whole simulation (all vehicles, empty miles too).
* ``occ``: the paper's occupancy, riders on board per vehicle averaged over the fleet and the
  demand's period: sum over served requests of passengers x (dropoff time - pickup time), divided
  by fleet size x ``day_h`` hours. (The paper's table values are consistent with this, not with a
  per-mile ratio.) ``occ_pmi`` is what starsplus reported as ``occ`` before: passengers per
  occupied mile (passenger-miles / occupied vehicle-miles); ``occ_all`` divides by all vehicle miles.
* ``bph``: the paper's boardings per vehicle-hour, served requests / fleet size / ``day_h``, where
  ``day_h`` is the demand's period in hours (``run.json`` ``demand.period_s``): a time window's
  own length, else the whole hours the input's own times cover, before any jitter or scaling
  (the real Sunday is 24 h whatever its 60 s jitter or its scaling). ``bph_horizon`` divides by
  the run's horizon instead (``horizon_h``, whole hours the jittered times cover: 25 h on the
  Sunday), as starsplus did before.
* ``w_pick_m``, ``w_drop_m``, ``w_total_m``: mean walks to the pickup and from the dropoff (0 in RP).
* ``d_hold_s``: mean time a vehicle spent holding at pickups for riders, per vehicle;
  ``d_hold_mi`` is that time as miles at the vehicle speed (the paper's "measured as distance"),
  and ``vmt_plus_d_hold_mi`` the paper's "VMT + d_hold".
* ``t_exe_s``: wall-clock time of the simulation loop; it is kept in ``run.json`` (``timings_s``),
  not in ``metrics.json``, so that ``metrics.json`` is byte-identical across reruns.
Each delay also has its distribution: ``<name>_p50``, ``_p90``, ``_p99``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from starsplus.geo import METRES_PER_MILE
from starsplus.types import day_span_s


def _dist(prefix: str, values: np.ndarray, out: dict) -> None:
    values = np.asarray(values, dtype=np.float64)
    out[prefix] = float(values.mean()) if values.size else None
    for q in (50, 90, 99):
        out[f"{prefix}_p{q}"] = float(np.percentile(values, q)) if values.size else None


def compute_metrics(requests: pd.DataFrame, vehicles: pd.DataFrame, stops: pd.DataFrame | None,
                    horizon_s: float, t_exe_s: float | None = None, speed_mps: float = 7.8232,
                    period_s: float | None = None) -> dict:
    """Metrics of one run from its ``requests``, ``vehicles`` (and ``stops``) tables.

    Parameters
    ----------
    requests, vehicles, stops
        The run directory's tables (:mod:`starsplus.rundir.write`); ``stops`` may be None.
    horizon_s
        Length of the run in seconds (the denominator of ``bph_horizon``).
    t_exe_s
        Wall time of the simulation loop in seconds, reported as ``t_exe_s`` when given.
    speed_mps
        Vehicle speed in m/s that turns the mean hold time into the paper's ``d_hold`` distance.
    period_s
        The demand's period in seconds (:attr:`starsplus.types.Requests.period_s`), the
        denominator of ``bph`` and ``occ`` (``day_h``); None: the whole hours the request times
        span (:func:`starsplus.types.day_span_s`), as for run directories written before it.

    Returns
    -------
    dict
        The paper's metrics by name: times in seconds (``*_s``), walks in metres (``*_m``),
        distances in miles (``*_mi``, per vehicle unless ``_total``), plus counts, occupancy and
        ``rejected_by_reason``.
    """
    served = requests[requests["status"] == "served"]
    n = len(requests)
    out: dict = {"n_requests": n, "n_served": len(served), "n_rejected": n - len(served)}
    out["service_rate_pct"] = 100.0 * len(served) / n if n else 0.0
    _dist("t_wait_s", served["wait_s"].to_numpy(), out)
    _dist("t_extra_s", served["extra_s"].to_numpy(), out)
    _dist("t_total_s", served["total_delay_s"].to_numpy(), out)
    _dist("w_pick_m", served["walk_pickup_m"].to_numpy(), out)
    _dist("w_drop_m", served["walk_dropoff_m"].to_numpy(), out)
    _dist("w_total_m", (served["walk_pickup_m"] + served["walk_dropoff_m"]).to_numpy(), out)
    fleet = len(vehicles)
    dist = float(vehicles["distance_m"].sum())
    occ_m = float(vehicles["distance_occupied_m"].sum())
    pax_m = float(vehicles["passenger_distance_m"].sum())
    out["vmt_mi"] = dist / METRES_PER_MILE / fleet if fleet else 0.0
    out["vmt_total_mi"] = dist / METRES_PER_MILE
    out["vmt_empty_mi"] = float(vehicles["distance_empty_m"].sum()) / METRES_PER_MILE / max(fleet, 1)
    out["vmt_rebalance_mi"] = float(vehicles["distance_rebalance_m"].sum()) / METRES_PER_MILE / max(fleet, 1)
    day_s = period_s if period_s else day_span_s(requests["request_time"].to_numpy(np.float64))
    out["day_h"] = float(day_s) / 3600.0
    ride_s = (served["dropoff_time"].to_numpy(np.float64) - served["pickup_time"].to_numpy(np.float64))
    rider_s = float(np.sum(ride_s * served["passengers"].to_numpy(np.float64)))
    out["occ"] = rider_s / (fleet * out["day_h"] * 3600.0) if fleet else 0.0
    out["occ_pmi"] = pax_m / occ_m if occ_m > 0 else 0.0
    out["occ_all"] = pax_m / dist if dist > 0 else 0.0
    out["d_hold_s"] = float(vehicles["hold_s"].mean()) if fleet else 0.0
    # the paper's d_hold is the hold "measured as distance": hold time at the vehicle speed
    out["d_hold_mi"] = out["d_hold_s"] * speed_mps / METRES_PER_MILE
    out["vmt_plus_d_hold_mi"] = out["vmt_mi"] + out["d_hold_mi"]
    out["horizon_h"] = horizon_s / 3600.0
    out["bph"] = len(served) / fleet / out["day_h"] if fleet else 0.0
    out["bph_horizon"] = len(served) / fleet / (horizon_s / 3600.0) if fleet and horizon_s > 0 else 0.0
    if t_exe_s is not None:
        out["t_exe_s"] = t_exe_s
    reasons = requests.loc[requests["status"] != "served", "reject_reason"].value_counts()
    out["rejected_by_reason"] = {str(k): int(v) for k, v in sorted(reasons.items())}
    return out


COLUMNS = [("service_rate_pct", "Service rate (%)", 2), ("t_wait_s", "t_wait (s)", 1),
           ("t_extra_s", "t_extra (s)", 1), ("t_total_s", "t_total (s)", 1), ("w_pick_m", "w_pick (m)", 1),
           ("w_drop_m", "w_drop (m)", 1), ("w_total_m", "w_total (m)", 1), ("vmt_mi", "VMT per vehicle (mi)", 2),
           ("vmt_plus_d_hold_mi", "VMT + d_hold (mi)", 2), ("occ", "occupancy", 2),
           ("bph", "BPH", 2), ("t_exe_s", "t_exe (s)", 2)]


OUTSIDE = "(outside)"  #: the region of a point in none of the polygons
ALL = "(all)"  #: the row of every request in :func:`metrics_by_region`


def region_of(lon: np.ndarray, lat: np.ndarray, regions: dict[str, list]) -> np.ndarray:
    """The name of the region (``{name: polygons}``, :func:`starsplus.inputs.clip.read_named_polygons`) each
    point lies in, the first in file order when they overlap; :data:`OUTSIDE` for none."""
    from starsplus.inputs.polygons import first_region

    names = np.array([*regions, OUTSIDE], dtype=object)  # index -1 (in none) picks OUTSIDE
    k = first_region(lon, lat, list(regions.values()))
    return names[k].reshape(np.asarray(lon).shape)


def metrics_by_region(requests: pd.DataFrame, region: np.ndarray) -> pd.DataFrame:
    """Per region of origin (one row each, and :data:`ALL`): requests, served, service rate (%), mean
    wait, in-vehicle delay and total delay (s) and mean walks (m) of the served requests.
    ``region`` gives each request's region (e.g. :func:`region_of` its origin)."""
    df = requests.assign(region=np.asarray(region, dtype=object))
    rows = []
    present = set(df["region"])
    names = sorted(present - {OUTSIDE}) + ([OUTSIDE] if OUTSIDE in present else []) + [ALL]
    for name in names:
        part = df if name == ALL else df[df["region"] == name]
        served = part[part["status"] == "served"]
        row = {"region": name, "n_requests": len(part), "n_served": len(served),
               "service_rate_pct": 100.0 * len(served) / len(part) if len(part) else None}
        for key, col in (("t_wait_s", "wait_s"), ("t_extra_s", "extra_s"), ("t_total_s", "total_delay_s"),
                         ("w_pick_m", "walk_pickup_m"), ("w_drop_m", "walk_dropoff_m")):
            row[key] = float(served[col].mean()) if len(served) else None
        rows.append(row)
    return pd.DataFrame(rows)
