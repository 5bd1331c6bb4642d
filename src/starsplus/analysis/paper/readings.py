"""How close a set of cells is to the paper's values, and which reading of the paper is closest.

The distance of one value from the paper's is ``|ours - paper| / tolerance``: the tolerance is the
issue's bar for service (3 points) and for the delays (15 s), and 10 % of the paper's value for
every other column (walks, miles, BPH, occupancy); a distance of 1 is a value at that bar. The
distance of a reading is the mean over every column of every cell it was run on where the paper
has a value (the seeds' mean against the paper's), the machine's timings (``t_exe_s``,
``t_iteration_s``) left out. Beside it: the mean absolute difference in service (points) and in the
three delays (seconds), the figures the issue names.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: absolute tolerances of the columns the issue gives a bar for (points, seconds)
TOLERANCE = {"service_rate_pct": 3.0, "t_wait_s": 15.0, "t_total_s": 15.0, "t_extra_s": 15.0}
#: relative tolerance of every other column (of the paper's value)
RELATIVE = 0.10
#: columns that are the machine's, not the method's
TIMINGS = ("t_exe_s", "t_iteration_s")
DELAYS = ("t_wait_s", "t_total_s", "t_extra_s")


def column_distance(column: str, ours: float, paper: float) -> float:
    """``|ours - paper| / tolerance`` of one value (see the module docstring)."""
    tol = TOLERANCE.get(column, RELATIVE * abs(paper))
    return abs(ours - paper) / tol if tol > 0 else (0.0 if ours == paper else np.inf)


def distance(rows: list[dict[str, Any]], columns: list[str]) -> dict[str, Any]:
    """The distance of aggregated rows (:func:`starsplus.analysis.tables.aggregate`) from the paper.

    Returns
    -------
    dict
        ``distance`` (the mean scaled distance), ``values`` (how many values it averages),
        ``service_mae_pts`` and ``delay_mae_s`` (None without such values) and ``worst`` (the
        column and axis values of the farthest value).
    """
    scaled, service, delays = [], [], []
    worst: tuple[float, str, dict] | None = None
    for r in rows:
        for c in columns:
            ours, paper = r.get(c), r.get(f"{c} (paper)")
            if c in TIMINGS or ours is None or paper is None:
                continue
            d = column_distance(c, float(ours), float(paper))
            scaled.append(d)
            if c == "service_rate_pct":
                service.append(abs(float(ours) - float(paper)))
            elif c in DELAYS:
                delays.append(abs(float(ours) - float(paper)))
            if worst is None or d > worst[0]:
                worst = (d, c, {k: v for k, v in r.items() if k.startswith(("constraints.", "dispatch.", "rebalance.",
                                                                               "variant"))})
    return {"distance": float(np.mean(scaled)) if scaled else None, "values": len(scaled),
            "service_mae_pts": float(np.mean(service)) if service else None,
            "delay_mae_s": float(np.mean(delays)) if delays else None,
            "worst": None if worst is None else {"column": worst[1], "distance": worst[0], "cell": worst[2]}}


def reading_label(row: dict[str, Any], reading: str | list[str]) -> str:
    """The reading a row was run with: the value of the axis ``reading``, or of several joined by ``/``."""
    keys = [reading] if isinstance(reading, str) else list(reading)
    return "/".join(str(row[k]).lower() if isinstance(row[k], bool) else str(row[k]) for k in keys)


def by_reading(rows: list[dict[str, Any]], reading: str | list[str], columns: list[str],
               cells: list[dict[str, Any]] | None = None, others: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """:func:`distance` of each reading (a value of the axis ``reading``, or a combination of the values
    of several) over the rows run with it, in the order they first appear, ``best`` on the closest one;
    ``rows`` counts them.

    ``cells``: the unfolded rows, one per cell with its ``seed`` (:func:`starsplus.analysis.tables.table_rows`);
    each reading then also has ``per_seed``, its distance on each seed's cells alone, and ``spread``,
    their largest minus least: two readings whose distances differ by less than their spreads are
    not told apart by the data. ``others``: values of the axis that are options of ours, not
    readings of the paper's text (measured beside them, never ``best``)."""
    values = list(dict.fromkeys(reading_label(r, reading) for r in rows))
    out = []
    for v in values:
        part = [r for r in rows if reading_label(r, reading) == v]
        entry = {"reading": v, "rows": len(part), **distance(part, columns)}
        if cells:
            mine = [c for c in cells if reading_label(c, reading) == v]
            seeds = sorted({c.get("seed") for c in mine}, key=str)
            per = {str(s): distance([c for c in mine if c.get("seed") == s], columns)["distance"] for s in seeds}
            known = [d for d in per.values() if d is not None]
            entry["per_seed"] = per
            entry["spread"] = (max(known) - min(known)) if len(known) > 1 else None
        out.append(entry)
    known = [o for o in out if o["distance"] is not None and o["reading"] not in others]
    for o in out:
        o["best"] = False
        o["reading_of_the_paper"] = o["reading"] not in others
    if known:
        best = min(known, key=lambda o: o["distance"])
        for o in out:
            o["best"] = o is best
    return out
