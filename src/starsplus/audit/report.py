"""The audit's report: one :class:`Check` per check name, gathered in an :class:`AuditReport`.

Also the check names (:data:`CHECK_NAMES`, in the order the checks run) and :data:`MAX_LISTED`,
the cap on violations of one kind listed per check.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MAX_LISTED = 1000  #: violations of one kind listed per check (the rest are only counted)

FILES = "files as written"
ACCOUNTING = "accounting"
TIME_WINDOWS = "time windows"
WALKING = "walking"
STOPS = "stops vs requests"
CONTINUITY = "route continuity"
CAPACITY = "capacity"
DISTANCES = "distances"
METRICS = "metrics"
CHECK_NAMES = (FILES, ACCOUNTING, TIME_WINDOWS, WALKING, STOPS, CONTINUITY, CAPACITY, DISTANCES, METRICS)


@dataclass
class Check:
    """One check: its name and one line per violation found."""

    name: str
    violations: list[str] = field(default_factory=list)
    not_listed: int = 0  #: further violations beyond :data:`MAX_LISTED` per kind, counted only

    @property
    def ok(self) -> bool:
        """True when the check found no violation."""
        return not self.violations and not self.not_listed

    @property
    def n_violations(self) -> int:
        """Violations found, listed or only counted."""
        return len(self.violations) + self.not_listed

    def add(self, message: str) -> None:
        """Record one violation (always listed, unlike :meth:`flag`)."""
        self.violations.append(message)

    def flag(self, mask: np.ndarray, message: Callable[[int], str]) -> None:
        """Add ``message(i)`` for every ``i`` where ``mask`` is true (at most MAX_LISTED of them)."""
        idx = np.flatnonzero(np.asarray(mask, dtype=bool))
        self.violations.extend(message(int(i)) for i in idx[:MAX_LISTED])
        self.not_listed += max(0, idx.size - MAX_LISTED)


@dataclass
class AuditReport:
    """All checks of one run directory."""

    run_dir: Path
    checks: list[Check]
    summary: str
    elapsed_s: float = 0.0

    @property
    def ok(self) -> bool:
        """True when every check passed."""
        return all(c.ok for c in self.checks)

    @property
    def n_violations(self) -> int:
        """Violations over all checks."""
        return sum(c.n_violations for c in self.checks)

    def check(self, name: str) -> Check:
        """The check called ``name`` (one of :data:`CHECK_NAMES`)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)
