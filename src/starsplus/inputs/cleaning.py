"""Cleaning counts of the demand loaders: the drop reasons and their per-row bookkeeping.

Each dropped row is counted under exactly one reason, the first that applies, in the order of
:data:`REASONS`; :class:`_Cleaning` keeps the mask of rows still kept and the counts.
"""

from __future__ import annotations

import numpy as np

#: Cleaning reasons, in the order they are tested.
REASONS = (
    "bad_datetime",
    "missing_coordinates",
    "zero_coordinates",
    "dropoff_before_pickup",
    "absurd_duration",
    "absurd_speed",
    "zero_passengers",
    "outside_network",
)


class _Cleaning:
    """Running per-reason drop counts over ``n`` input rows."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.keep = np.ones(n, dtype=bool)
        self.counts = dict.fromkeys(REASONS, 0)

    def drop(self, reason: str, bad: np.ndarray) -> None:
        """Drop the rows still kept where ``bad`` holds, counting them under ``reason``."""
        hit = self.keep & np.asarray(bad, dtype=bool)
        self.counts[reason] += int(hit.sum())
        self.keep &= ~hit

    def report(self, outside_window: int, kept: int) -> dict:
        return {"input_rows": self.n, **self.counts, "outside_time_window": outside_window, "kept": kept}
