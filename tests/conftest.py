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


@pytest.fixture(scope="module")
def module_cache(tmp_path_factory):
    """A private ``STARSPLUS_CACHE`` for one test module (subprocesses inherit it): the oracle's
    and numba's caches stay out of the home folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STARSPLUS_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield
