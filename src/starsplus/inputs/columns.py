"""Files read as the user has them: column mapping and coordinate systems.

Column mapping. Every loader names the fields it reads (``pickup_datetime``, ``pickup_lon``,
``node_id``, ``source``, ...); a scenario's ``[demand.columns]`` / ``[network.columns]`` table maps
those field names to the file's own column names (``pickup_datetime = "ptime"``). A mapped field
is read from that column only; the others keep the loader's own aliases.

Coordinate systems. Coordinates are WGS84 longitude / latitude unless a coordinate system is
given: the scenario's ``crs`` key (anything :class:`pyproj.CRS` accepts: ``"EPSG:32632"``, a PROJ
string, WKT), else a ``.prj`` file beside the data file (``nodes.prj`` for ``nodes.csv``) or a
FleetPy ``crs.info`` in its folder. Projected ``x`` / ``y`` (easting / northing) are turned into
lon / lat with :class:`pyproj.Transformer` (``always_xy``). Coordinates that are not degrees and
come with no coordinate system are named as "projected" in the error, with the key that fixes it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from starsplus.errors import StarsError, did_you_mean

__all__ = ["crs_beside", "field_columns", "projected_hint", "to_lonlat"]


def field_columns(mapping: Mapping[str, str] | None, fields: Iterable[str], header: Iterable[str],
                  path: Path | str, key: str = "columns") -> dict[str, str]:
    """Check a field -> column mapping against a loader's fields and a file's header.

    Parameters
    ----------
    mapping : mapping of str to str, optional
        The scenario's ``[<section>.columns]`` table: loader field name -> the file's column.
    fields : iterable of str
        The field names the loader reads (what its errors list).
    header : iterable of str
        The file's column names.
    path : path-like
        The file (named in errors).
    key : str
        The config key of the mapping (named in errors), e.g. ``demand.columns``.

    Returns
    -------
    dict of str to str
        The mapping, checked (empty when ``mapping`` is None).

    Raises
    ------
    StarsError
        For a field the loader does not read, or a column the file does not have (with the
        closest names).
    """
    fields, header = list(fields), [str(h) for h in header]
    out: dict[str, str] = {}
    for field, column in (mapping or {}).items():
        if field not in fields:
            raise StarsError(f"{key}.{field}: not a field of this layout{did_you_mean(field, fields)}; its fields: "
                             f"{', '.join(fields)}", source=str(path))
        if str(column) not in header:
            raise StarsError(f"{key}.{field} = {column!r}: the file has no such column"
                             f"{did_you_mean(column, header)}; its columns: {', '.join(header)}", source=str(path))
        out[field] = str(column)
    return out


def crs_beside(path: Path | str) -> str | None:
    """The coordinate system stored beside a data file: ``<stem>.prj`` (WKT) or ``crs.info``
    (FleetPy's one line, e.g. ``epsg:32632``) in its folder, as text pyproj reads; else None."""
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    stem = p.name.split(".")[0]
    for cand in ((folder / f"{stem}.prj") if not p.is_dir() else None, folder / "crs.info"):
        if cand is not None and cand.is_file():
            text = cand.read_text(errors="replace").strip()
            if text:
                return text
    return None


def to_lonlat(x: np.ndarray, y: np.ndarray, crs: str, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Longitude and latitude (WGS84 degrees) of ``x`` / ``y`` in ``crs``.

    Raises
    ------
    StarsError
        When pyproj does not know ``crs``.
    """
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        src = CRS.from_user_input(crs)
    except CRSError as exc:
        raise StarsError(f"unknown coordinate system {crs!r}: {exc}", source=source) from None
    if src.equals(CRS.from_epsg(4326), ignore_axis_order=True):
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    tr = Transformer.from_crs(src, CRS.from_epsg(4326), always_xy=True)
    lon, lat = tr.transform(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)


def projected_hint(lat: np.ndarray, lon: np.ndarray, key: str = "network.crs", beside: bool = True) -> str:
    """A sentence for an error on invalid coordinates when they look projected (metres, not
    degrees: most finite values beyond +-180), naming the setting that fixes it (and, ``beside``,
    the .prj / crs.info file the loader also reads); else ``""``."""
    both = np.concatenate([np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)])
    finite = both[np.isfinite(both)]
    if finite.size == 0 or np.mean(np.abs(finite) > 180.0) < 0.5:
        return ""
    return (f". These look like projected coordinates (x up to {np.nanmax(np.abs(lon)):,.0f}, y up to "
            f"{np.nanmax(np.abs(lat)):,.0f}: metres, not degrees): set {key} to their coordinate system "
            f"(e.g. \"EPSG:32632\" for UTM zone 32N)" + (", or put a .prj or crs.info file beside the file"
                                                         if beside else ""))
