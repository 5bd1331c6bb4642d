"""NYC TLC trip-record schemas: recognise a file's columns and read only the ones we need.

The TLC has published its trip records under several header conventions over the years.
Headers are normalised (stripped, lower-cased, BOM removed) and mapped onto seven canonical
fields through :data:`ALIASES`:

========================  ================================================================
schema                    pickup time / coordinates columns (normalised)
========================  ================================================================
``yellow_2009``           ``trip_pickup_datetime``, ``start_lon``, ``start_lat``, ...
``yellow_2010``           ``pickup_datetime``, ``pickup_longitude``, ... (2010-2014;
                          the 2014 files have leading spaces in the header)
``foil_2013``             as ``yellow_2010`` plus ``medallion``, ``hack_license``, ... (the
                          2013 FOIL ``trip_data_*.csv``, header with leading spaces)
``yellow_2015``           ``tpep_pickup_datetime``, ``pickup_longitude``, ... (2015-2016/06)
``green``                 ``lpep_pickup_datetime``, ``pickup_longitude``, ...
========================  ================================================================

Files that give taxi zones (``PULocationID``/``DOLocationID``, 2016-07 on) carry no
coordinates and are refused with a :class:`~starsplus.errors.StarsError`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.geo import haversine_m
from starsplus.inputs.columns import field_columns, projected_hint, to_lonlat
from starsplus.inputs.netfiles import READ_ERRORS

#: Canonical field -> accepted normalised header names, in order of preference.
ALIASES: dict[str, tuple[str, ...]] = {
    "pickup_datetime": ("pickup_datetime", "tpep_pickup_datetime", "lpep_pickup_datetime", "trip_pickup_datetime"),
    "dropoff_datetime": (
        "dropoff_datetime",
        "tpep_dropoff_datetime",
        "lpep_dropoff_datetime",
        "trip_dropoff_datetime",
    ),
    "passenger_count": ("passenger_count",),
    "pickup_lon": ("pickup_longitude", "start_lon"),
    "pickup_lat": ("pickup_latitude", "start_lat"),
    "dropoff_lon": ("dropoff_longitude", "end_lon"),
    "dropoff_lat": ("dropoff_latitude", "end_lat"),
}

#: Canonical fields a TLC file must have; ``dropoff_datetime`` and ``passenger_count`` are optional.
REQUIRED = ("pickup_datetime", "pickup_lon", "pickup_lat", "dropoff_lon", "dropoff_lat")

#: Date-time formats tried, in order, on values the ISO 8601 parser rejects.
_FALLBACK_FORMATS = ("%m/%d/%Y %I:%M:%S %p", "%m/%d/%Y %H:%M:%S", "%m/%d/%Y %H:%M")

_CSV_OPTS = {"index_col": False}  # index_col=False: green rows end with extra commas
_PARQUET_SUFFIXES = {".parquet", ".pq", ".parq"}


def normalise_header(name: object) -> str:
    """Header as matched against :data:`ALIASES`: BOM and surrounding blanks removed, lower case."""
    return str(name).replace("\ufeff", "").strip().lower()


def is_parquet(path: Path) -> bool:
    """Whether ``path`` is read as Parquet (by suffix); everything else is read as CSV (maybe compressed)."""
    return path.suffix.lower() in _PARQUET_SUFFIXES


def read_header(path: Path) -> list[str]:
    """Column names of a CSV or Parquet file, as written in the file.

    Raises
    ------
    StarsError
        When the file does not exist, is empty or cannot be parsed.
    """
    if not path.exists():
        raise StarsError("file not found", source=str(path))
    try:
        if is_parquet(path):
            import pyarrow.parquet as pq

            return list(pq.read_schema(path).names)
        return [str(c) for c in pd.read_csv(path, nrows=0, **_CSV_OPTS).columns]
    except pd.errors.EmptyDataError:
        raise StarsError("file is empty (no header row)", source=str(path)) from None
    except READ_ERRORS as exc:
        raise StarsError(f"cannot read the file: {exc}", source=str(path)) from None


def read_columns(
    path: Path, columns: list[str], *, str_columns: tuple[str, ...] = (), float_columns: tuple[str, ...] = ()
) -> pd.DataFrame:
    """Read only ``columns`` (names as in the file) of a CSV or Parquet file.

    CSV files are read with pyarrow (multi-threaded) and, when it refuses the file (rows with
    extra fields, a value that does not fit ``float_columns``, ...), with the pandas C parser.

    Parameters
    ----------
    str_columns : tuple of str
        Read as text, no type inference (e.g. date-times).
    float_columns : tuple of str
        Read as float64 (unparseable values become NaN on the pandas path).
    """
    try:
        if is_parquet(path):
            return pd.read_parquet(path, columns=columns)
        try:
            import pyarrow as pa
            import pyarrow.csv as pacsv

            types = {c: pa.string() for c in str_columns if c in columns}
            types.update({c: pa.float64() for c in float_columns if c in columns})
            opts = pacsv.ConvertOptions(include_columns=columns, column_types=types)
            return pacsv.read_csv(path, convert_options=opts).to_pandas()
        except (pa.ArrowException, KeyError, ValueError, OSError):
            pass
        dtype = {c: str for c in str_columns if c in columns}
        return pd.read_csv(path, usecols=columns, dtype=dtype, low_memory=False, **_CSV_OPTS)
    except READ_ERRORS as exc:
        raise StarsError(f"cannot read columns {columns}: {exc}", source=str(path)) from None


def find_columns(
    path: Path,
    header: list[str],
    wanted: Mapping[str, tuple[str, ...]],
    optional: tuple[str, ...] = (),
    *,
    what: str = "file layout",
    hint: str = "",
) -> dict[str, str]:
    """Map each wanted field to the file's column: the first alias present (headers normalised).

    Raises
    ------
    StarsError
        Naming the file, the columns found and the ones expected, when a non-optional field is absent.
    """
    by_norm = {normalise_header(c): c for c in reversed(header)}
    found = {f: next((by_norm[a] for a in names if a in by_norm), None) for f, names in wanted.items()}
    missing = [f for f, c in found.items() if c is None and f not in optional]
    if missing:
        expected = "; ".join(f"{f}: one of {', '.join(wanted[f])}" for f in missing)
        raise StarsError(f"unrecognised {what}: columns found {header}; missing {expected}.{hint}", source=str(path))
    return {f: c for f, c in found.items() if c is not None}


def mapped(wanted: Mapping[str, tuple[str, ...]], columns: Mapping[str, str] | None, header: list[str],
           path: Path, key: str = "demand.columns", fields: tuple[str, ...] | None = None) -> dict[str, tuple[str, ...]]:
    """``wanted`` (field -> accepted names) with the fields that ``columns`` maps replaced by
    the mapped column alone; ``fields``: the field names ``columns`` may use (default: ``wanted``'s)."""
    given = field_columns({k: v for k, v in (columns or {}).items() if k in wanted},
                          fields or tuple(wanted), header, path, key)
    if fields is None:
        field_columns(columns, tuple(wanted), header, path, key)  # unknown fields: an error naming them
    return {f: (normalise_header(given[f]),) if f in given else names for f, names in wanted.items()}


def resolve_columns(path: Path, header: list[str], columns: Mapping[str, str] | None = None) -> tuple[dict[str, str], str]:
    """Map canonical fields to the file's own column names and name the schema.

    ``columns`` (``[demand.columns]``) maps canonical fields to the file's columns; a mapped
    field is read from that column only, the others by :data:`ALIASES`.

    Returns
    -------
    mapping : dict
        Canonical field -> column name as written in the file (only fields present).
    schema : str
        One of ``yellow_2009``, ``yellow_2010``, ``foil_2013``, ``yellow_2015``, ``green``.

    Raises
    ------
    StarsError
        Naming the file, the columns found and the ones expected, when a required field is missing.
    """
    by_norm = {normalise_header(c): c for c in reversed(header)}
    hint = ""
    if "pulocationid" in by_norm or "dolocationid" in by_norm:
        hint = (
            " This file gives taxi zones (PULocationID/DOLocationID) instead of coordinates;"
            " zone-based TLC files (2016-07 on) are not supported."
        )
    optional = tuple(f for f in ALIASES if f not in REQUIRED)
    wanted = mapped(ALIASES, columns, header, path)
    hint += " Map your own column names with [demand.columns] (e.g. pickup_datetime = \"ptime\")."
    mapping = find_columns(path, header, wanted, optional, what="TLC trip-record schema", hint=hint)
    pick = normalise_header(mapping["pickup_datetime"])
    if pick.startswith("tpep_"):
        schema = "yellow_2015"
    elif pick.startswith("lpep_"):
        schema = "green"
    elif pick.startswith("trip_"):
        schema = "yellow_2009"
    elif "medallion" in by_norm or "hack_license" in by_norm:
        schema = "foil_2013"
    else:
        schema = "yellow_2010"
    return mapping, schema


def read_tlc(path: Path, columns: Mapping[str, str] | None = None) -> tuple[pd.DataFrame, str]:
    """Read the needed columns of a TLC trip-record file, renamed to the canonical fields
    (``columns``: canonical field -> the file's column, as :func:`resolve_columns`).

    Returns
    -------
    frame : DataFrame
        Columns: the canonical fields present in the file (see :data:`ALIASES`), values raw.
    schema : str
        The schema recognised (see :func:`resolve_columns`).
    """
    mapping, schema = resolve_columns(path, read_header(path), columns)
    originals = list(dict.fromkeys(mapping.values()))
    str_cols = tuple(mapping[f] for f in ("pickup_datetime", "dropoff_datetime") if f in mapping)
    num_cols = tuple(mapping[f] for f in ALIASES if f in mapping and not f.endswith("_datetime"))
    frame = read_columns(path, originals, str_columns=str_cols, float_columns=num_cols)
    frame = pd.DataFrame({field: frame[col] for field, col in mapping.items()})
    return frame, schema


def parse_datetimes(values: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """Parse local wall-clock date-times.

    Accepts datetime columns (Parquet) and text in ISO 8601 (``2013-09-01 08:00:00``) or US
    (``09/01/2013 08:00:00 AM``) form. Time zones, if any, are dropped keeping the wall time.

    Returns
    -------
    ns : int64 array
        Nanoseconds since 1970-01-01 (naive), meaningless where ``ok`` is False.
    ok : bool array
        Whether the value parsed.
    """
    if isinstance(values.dtype, pd.DatetimeTZDtype):
        arr = _ns(values.dt.tz_localize(None))
    elif pd.api.types.is_datetime64_any_dtype(values.dtype):
        arr = _ns(values)
    else:
        text = values.astype("string").str.strip()
        arr = _ns(pd.to_datetime(text, format="ISO8601", errors="coerce"))
        retry = np.isnat(arr) & (text.fillna("") != "").to_numpy(dtype=bool)
        for fmt in _FALLBACK_FORMATS:
            if not retry.any():
                break
            idx = np.flatnonzero(retry)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                again = _ns(pd.to_datetime(text.iloc[idx], format=fmt, errors="coerce"))
            got = ~np.isnat(again)
            arr[idx[got]] = again[got]
            retry[idx[got]] = False
    return arr.view(np.int64), ~np.isnat(arr)


def _ns(parsed: pd.Series) -> np.ndarray:
    """A datetime Series as a writable ``datetime64[ns]`` array (NaT kept)."""
    return np.array(parsed.to_numpy(), dtype="datetime64[ns]")


def positive(value: float, name: str, source: str) -> float:
    """``value`` as a float, or a StarsError when it is not a positive number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not v > 0:
        raise StarsError(f"{name} must be a positive number, got {value!r}", source=source)
    return v


def row_error(path: Path, row: int, column: str, message: str) -> StarsError:
    """A StarsError about data row ``row`` (0-based; file line ``row + 2``) of ``column``."""
    return StarsError(f"row {row} (line {row + 2}), column {column!r}: {message}", source=str(path))


def integer_column(values: pd.Series, path: Path, column: str) -> np.ndarray:
    """Column as int64; a StarsError naming the first row that is not an integer."""
    num = numeric(values)
    bad = ~np.isfinite(num) | (num != np.round(num))
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise row_error(path, r, column, f"{values.iloc[r]!r} is not an integer id")
    return num.astype(np.int64)


def lookup(
    keys: pd.Series, values: pd.Series, path: Path, column: str, where: str, *, keys_path: Path | None = None
) -> np.ndarray:
    """Position of each of ``values`` in ``keys`` (compared as numbers when both are numeric, else as text).

    Raises
    ------
    StarsError
        Naming ``path``, the first row and the value not found in ``keys`` (described by ``where``),
        or naming ``keys_path`` when ``keys`` has duplicates.
    """
    kn, vn = pd.to_numeric(keys, errors="coerce"), pd.to_numeric(values, errors="coerce")
    if kn.notna().all() and vn.notna().all():
        k, v = kn.to_numpy(dtype=np.float64), vn.to_numpy(dtype=np.float64)
    else:
        k, v = keys.astype(str).str.strip().to_numpy(), values.astype(str).str.strip().to_numpy()
    index = pd.Index(k)
    if not index.is_unique:
        dup = keys.iloc[int(np.flatnonzero(index.duplicated())[0])]
        raise StarsError(f"node {dup!r} occurs more than once", source=str(keys_path or path))
    idx = index.get_indexer(v)
    bad = np.flatnonzero(idx < 0)
    if bad.size:
        r = int(bad[0])
        raise row_error(path, r, column, f"node {values.iloc[r]!r} is not in {where} ({bad.size} such rows)")
    return idx.astype(np.int32)


@dataclass
class TlcRows:
    """Parsed TLC rows and the cleaning checks on them.

    ``checks`` lists ``(reason, bad_mask)`` in the order of :data:`starsplus.inputs.demand.REASONS`
    (all but ``outside_network``); the masks may overlap, the caller counts each row once.
    """

    pickup_ns: np.ndarray  #: int64 ns since 1970 (naive local time)
    pickup_lat: np.ndarray
    pickup_lon: np.ndarray
    dropoff_lat: np.ndarray
    dropoff_lon: np.ndarray
    passenger_count: np.ndarray | None  #: float64, NaN where missing; None without the column
    checks: list[tuple[str, np.ndarray]]


def numeric(values: pd.Series) -> np.ndarray:
    """Column as float64, unparseable values as NaN."""
    return pd.to_numeric(values, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan, copy=True)


def tlc_rows(frame: pd.DataFrame, *, max_duration_s: float, max_speed_mps: float, crs: str | None = None,
             source: str = "demand") -> TlcRows:
    """Parse a :func:`read_tlc` frame and compute the paper's cleaning checks.

    Parameters
    ----------
    frame : DataFrame
        Canonical columns from :func:`read_tlc`.
    max_duration_s : float
        Seconds; longer trips, and 0 s trips, are ``absurd_duration`` (needs a dropoff time).
    max_speed_mps : float
        Metres per second; faster great-circle speeds are ``absurd_speed``.
    crs : str, optional
        Coordinate system of the coordinates (x = the lon columns, y = the lat columns), turned
        into WGS84 lon / lat; default: they are lon / lat already.
    source : str
        The file (named when the coordinates look projected and no ``crs`` is given).
    """
    pick_ns, pick_ok = parse_datetimes(frame["pickup_datetime"])
    has_drop = "dropoff_datetime" in frame
    bad_time = ~pick_ok
    if has_drop:
        drop_ns, drop_ok = parse_datetimes(frame["dropoff_datetime"])
        bad_time = bad_time | ~drop_ok
    plon, plat, dlon, dlat = (numeric(frame[f]) for f in ("pickup_lon", "pickup_lat", "dropoff_lon", "dropoff_lat"))
    zero = (plon == 0) | (plat == 0) | (dlon == 0) | (dlat == 0)  # a zero x or y is a missing one in any system
    if crs is not None:
        for lon, lat in ((plon, plat), (dlon, dlat)):
            ok = np.isfinite(lon) & np.isfinite(lat) & (lon != 0) & (lat != 0)
            lon[ok], lat[ok] = to_lonlat(lon[ok], lat[ok], crs, source)
    elif (hint := projected_hint(np.concatenate([plat[~zero], dlat[~zero]]), np.concatenate([plon[~zero], dlon[~zero]]),
                                 "demand.crs", beside=False)):
        raise StarsError(f"pickup / dropoff coordinates are not longitude / latitude{hint}", source=source)
    for lon, lat in ((plon, plat), (dlon, dlat)):  # off the globe (inf, 1e308, lat 91) counts as missing
        off = ~((np.abs(lon) <= 180.0) & (np.abs(lat) <= 90.0))
        lon[off] = lat[off] = np.nan
    checks = [
        ("bad_datetime", bad_time),
        ("missing_coordinates", np.isnan(plon) | np.isnan(plat) | np.isnan(dlon) | np.isnan(dlat)),
        ("zero_coordinates", zero),
    ]
    if has_drop:
        both = pick_ok & drop_ok
        dur = np.where(both, drop_ns - np.where(both, pick_ns, 0), 0) / 1e9
        with np.errstate(invalid="ignore", divide="ignore"):
            speed = haversine_m(plat, plon, dlat, dlon) / np.where(dur > 0, dur, np.inf)
        checks += [
            ("dropoff_before_pickup", dur < 0),
            ("absurd_duration", (dur == 0) | (dur > max_duration_s)),
            ("absurd_speed", speed > max_speed_mps),
        ]
    count = numeric(frame["passenger_count"]) if "passenger_count" in frame else None
    if count is not None:
        checks.append(("zero_passengers", ~(count >= 1)))  # NaN counts as missing
    return TlcRows(pick_ns, plat, plon, dlat, dlon, count, checks)
