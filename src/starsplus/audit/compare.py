"""Tolerances of the audit, tolerant comparison of arrays, and numbers formatted for messages."""

from __future__ import annotations

import math

import numpy as np

TIME_ABS, TIME_REL = 1e-3, 1e-6  #: tolerance of a recomputed travel time
DIST_REL, DIST_ABS = 0.005, 1.0  #: tolerance of a recomputed distance
METRES_PER_MILE = 1609.344


def _close(a: np.ndarray, b: np.ndarray, abs_tol: float, rel_tol: float) -> np.ndarray:
    """Elementwise |a - b| <= abs + rel * max(|a|, |b|); NaN compares unequal (inf == inf)."""
    with np.errstate(invalid="ignore"):
        same = a == b
        near = np.abs(a - b) <= abs_tol + rel_tol * np.maximum(np.abs(a), np.abs(b))
        return same | (np.isfinite(a) & np.isfinite(b) & near)


def _g(x: float) -> str:
    """A value for a message."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "NaN"
    return f"{x:.6g}" if abs(x) < 1e6 else f"{x:,.1f}"
