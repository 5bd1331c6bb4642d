"""The time window of the demand loaders: parsing its bounds and applying it.

A bound (:data:`TimeBound`) is an ISO date-time (``"2013-09-01T08:00:00"``), a clock time
(``"08:00"``, ``"08:00:00"``, hours may exceed 23) relative to the reference midnight, or a
number of seconds after that midnight; :func:`_bound_seconds` turns it into seconds and
:func:`_fmt_time` back into text for messages. :func:`_finish`, the common last step of every
loader, selects ``[start, end)``, moves time 0 to ``start`` (when given), sorts by (time, id)
and builds the :class:`~starsplus.types.Requests`.
"""

from __future__ import annotations

import datetime as _dt
import re
from typing import TypeAlias

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.inputs.cleaning import _Cleaning
from starsplus.types import Requests, day_span_s

#: A time-window bound: ISO date-time, clock time, seconds after the reference midnight, or None.
TimeBound: TypeAlias = str | float | int | _dt.datetime | _dt.time | _dt.timedelta | pd.Timestamp | None

_CLOCK = re.compile(r"^\s*(\d+):([0-5]\d)(?::([0-5]\d(?:\.\d*)?))?\s*$")


def _bound_seconds(value: TimeBound, midnight: pd.Timestamp | None, name: str, source: str) -> float | None:
    """A window bound as seconds after the reference midnight (``None`` stays ``None``)."""
    if value is None:
        return None
    ts = None
    if isinstance(value, bool):
        pass
    elif isinstance(value, (int, float, np.integer, np.floating)):
        if not np.isnan(value):
            return float(value)
    elif isinstance(value, _dt.timedelta):
        return value.total_seconds()
    elif isinstance(value, _dt.time):
        return value.hour * 3600.0 + value.minute * 60.0 + value.second + value.microsecond / 1e6
    elif isinstance(value, (_dt.datetime, np.datetime64)):
        ts = pd.Timestamp(value)
    elif isinstance(value, str):
        m = _CLOCK.match(value)
        if m:
            return int(m.group(1)) * 3600.0 + int(m.group(2)) * 60.0 + float(m.group(3) or 0.0)
        try:
            return float(value)
        except ValueError:
            pass
        try:
            ts = pd.Timestamp(value.strip())
        except (ValueError, TypeError):
            ts = None
    if ts is None or pd.isna(ts):
        raise StarsError(
            f"{name}={value!r} is not a time: give an ISO date-time ('2013-09-01T08:00:00'), "
            "a clock time ('08:00') or seconds after midnight",
            source=source,
        )
    if midnight is None:
        raise StarsError(
            f"{name}={value!r} is a date-time, but this input has no dates; give a clock time ('08:00') "
            "or seconds (or, for node trip tables, pass date=)",
            source=source,
        )
    if ts.tzinfo is not None:
        ts = ts.tz_localize(None)
    return (ts - midnight).total_seconds()


def _fmt_time(sec: float | None, midnight: pd.Timestamp | None) -> str:
    if sec is None:
        return "open"
    if midnight is not None:
        return (midnight + pd.Timedelta(seconds=float(sec))).isoformat()
    s = int(np.floor(sec))
    return f"{sec:g} s ({s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d})"


def _finish(
    *,
    source: str,
    source_files: tuple[str, ...],
    cleaning: _Cleaning,
    ids: np.ndarray,
    t_rel: np.ndarray,
    origin: np.ndarray,
    destination: np.ndarray,
    passengers: np.ndarray,
    origin_snap_m: np.ndarray,
    destination_snap_m: np.ndarray,
    midnight: pd.Timestamp | None,
    start: TimeBound,
    end: TimeBound,
    t_input: np.ndarray | None = None,
) -> Requests:
    """Apply the time window, shift time 0 to the window start, sort and build :class:`Requests`.

    ``t_input``: the rows' times as the input gives them (before a jitter added to ``t_rel``), for
    the demand's period (:attr:`~starsplus.types.Requests.period_s`): the window ``[start, end)``
    when both are given, else from ``start`` (or the reference midnight) to the end of the hour of
    the last kept input time, at least one hour.
    """
    keep = cleaning.keep
    n_clean = int(keep.sum())
    if n_clean == 0:
        reasons = ", ".join(f"{k} {v}" for k, v in cleaning.counts.items() if v) or "none"
        raise StarsError(
            f"no usable requests: {cleaning.n} rows read, all dropped while cleaning ({reasons})", source=source
        )
    s = _bound_seconds(start, midnight, "start", source)
    e = _bound_seconds(end, midnight, "end", source)
    if s is not None and e is not None and e <= s:
        raise StarsError(
            f"empty time window: end ({_fmt_time(e, midnight)}) is not after start ({_fmt_time(s, midnight)})",
            source=source,
        )
    inside = keep.copy()
    if s is not None:
        inside &= t_rel >= s
    if e is not None:
        inside &= t_rel < e
    sel = np.flatnonzero(inside)
    if sel.size == 0:
        tk = t_rel[keep]
        raise StarsError(
            f"no requests in the time window [{_fmt_time(s, midnight)}, {_fmt_time(e, midnight)}): "
            f"{cleaning.n} rows read, {n_clean} left after cleaning, data spans "
            f"{_fmt_time(float(tk.min()), midnight)} to {_fmt_time(float(tk.max()), midnight)}",
            source=source,
        )
    t0 = s if s is not None else 0.0
    t = t_rel[sel] - t0
    if e is None:
        last = float(np.max((t_rel if t_input is None else t_input)[sel]))
        e = max(day_span_s(np.array([last])), t0 + 3600.0)
    order = np.lexsort((ids[sel], t))
    sel = sel[order]
    return Requests(
        request_id=np.asarray(ids[sel], dtype=np.int64),
        request_time_s=np.asarray(t[order], dtype=np.float64),
        origin=np.asarray(origin[sel], dtype=np.int32),
        destination=np.asarray(destination[sel], dtype=np.int32),
        passengers=np.asarray(passengers[sel], dtype=np.int32),
        origin_snap_m=np.asarray(origin_snap_m[sel], dtype=np.float64),
        destination_snap_m=np.asarray(destination_snap_m[sel], dtype=np.float64),
        cleaning=cleaning.report(n_clean - int(sel.size), int(sel.size)),
        source_files=source_files,
        start_datetime=None if midnight is None else (midnight + pd.Timedelta(seconds=t0)).isoformat(),
        period_s=float(e - t0),
    )
