"""File helpers shared by the road-network loaders.

Opening plain or gzipped files, reading CSVs, checking columns and node ids, and mapping edge
end points to node positions; each raises :class:`~starsplus.errors.StarsError` naming the
file (and the line at fault).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.errors import StarsError

PathLike = str | os.PathLike
#: what reading a damaged input file raises (a gzip cut short: EOFError or zlib.error), turned into a StarsError
READ_ERRORS = (OSError, EOFError, OverflowError, zlib.error, UnicodeDecodeError, ValueError, pd.errors.ParserError,
                pd.errors.EmptyDataError, ET.ParseError)


def _existing(path: PathLike, what: str = "file") -> Path:
    p = Path(path)
    if not p.exists():
        raise StarsError(f"{what} does not exist", source=str(p))
    return p


def _is_gz(path: Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(2) == b"\x1f\x8b"


def _read_csv(path: Path, **kw) -> pd.DataFrame:
    try:
        return pd.read_csv(path, compression="gzip" if _is_gz(path) else None, **kw)
    except READ_ERRORS as exc:
        raise StarsError(f"cannot read CSV: {exc}", source=str(path)) from None


def _positions(node_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Positional index of every id of ``ids`` in ``node_ids`` (-1 where unknown)."""
    if node_ids.shape[0] == 0:
        return np.full(ids.shape[0], -1, dtype=np.int64)
    order = np.argsort(node_ids, kind="stable")
    sorted_ids = node_ids[order]
    pos = np.minimum(np.searchsorted(sorted_ids, ids), sorted_ids.shape[0] - 1)
    return np.where(sorted_ids[pos] == ids, order[pos], -1)


def _map_edges(node_ids: np.ndarray, ids: np.ndarray, path: Path, line_of: Callable[[int], int],
               column: str) -> np.ndarray:
    pos = _positions(node_ids, ids)
    if (pos < 0).any():
        i = int(np.flatnonzero(pos < 0)[0])
        raise StarsError(f"line {line_of(i)}: {column} node id {int(ids[i])} is not a known node "
                         f"({int((pos < 0).sum())} unknown end points in all)", source=str(path))
    return pos


def _check_unique(node_ids: np.ndarray, path: Path, line_of: Callable[[int], int]) -> None:
    _, first, counts = np.unique(node_ids, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = np.flatnonzero(np.isin(node_ids, node_ids[first[counts > 1]]))[1]
        raise StarsError(f"line {line_of(int(dup))}: node id {int(node_ids[dup])} occurs more than once",
                         source=str(path))


def _column(df: pd.DataFrame, col, path: Path, header_lines: int, integer: bool = False) -> np.ndarray:
    """Column ``col`` as float64 (or int64 ids); names the first bad line of ``path``."""
    if integer and pd.api.types.is_integer_dtype(df[col]):
        return df[col].to_numpy(dtype=np.int64)
    vals = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(vals) | (((vals % 1 != 0) | (np.abs(vals) >= 2.0**62)) if integer else False)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StarsError(f"line {i + 1 + header_lines}: column {col!r} must hold "
                         f"{'integer ids' if integer else 'numbers'}, got {df[col].iloc[i]!r}", source=str(path))
    return vals.astype(np.int64) if integer else vals


def _need(df: pd.DataFrame, cols: Sequence, path: Path) -> None:
    """Check that ``df`` has ``cols`` (names, or for header-less files the count of columns)."""
    missing = [c for c in cols if c not in df.columns]
    if missing:
        what = f"column(s) {', '.join(map(str, missing))}" if isinstance(missing[0], str) else \
            f"{len(cols)} columns, found {df.shape[1]}"
        raise StarsError(f"missing {what}; columns found: {', '.join(map(str, df.columns))}", source=str(path))


def _find(directory: Path, stem: str) -> Path | None:
    return next((directory / f"{stem}{s}" for s in (".csv.gz", ".csv") if (directory / f"{stem}{s}").is_file()),
                None)
