"""Shared fixtures: the real data directory (tests that need it skip with a reason when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from starsplus.datadir import data_dir


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = data_dir()
    if d is None:
        pytest.skip("real data not found: set STARSPLUS_DATA or place it at ../shared/data")
    return d


def require(shared: Path, rel: str) -> Path:
    p = shared / rel
    if not p.exists():
        pytest.skip(f"real data file missing: {p}")
    return p
