"""Fingerprints of run directories: which outputs are the same, timings and settings aside.

Two runs are *the same run* when every output file hashes the same here. Wall-clock timings are
left out (``run.json``'s ``timings_s``, its ``files`` manifest, and ``t_exe*`` / ``t_iteration*`` keys, the time columns of
``batches.parquet``: ``t_*`` and ``*_s``), and so is the output folder. Settings that must not
change the outcome can be left out too: :data:`ORACLE_SETTINGS` are the oracle's kind, its cache
settings and its key, so a run on the matrix and the same run on the cover cache compare equal
(``tests/test_cover.py`` checks they do); :data:`SEARCH_COUNTERS` and :data:`VERSION` leave out
how hard the dispatcher searched and which commit ran, to compare a faster version's runs with the
older one's (``benchmarks/before_after.sh``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

#: ``run.json`` paths (dotted) of the oracle's choice: the same run on either oracle differs only there
ORACLE_SETTINGS = ("config.network.oracle", "config.network.cache_*", "network.oracle_key")
#: the dispatcher's search effort (how many vehicles it listed, tested and priced): a faster search
#: that makes the same assignments differs only there (``served`` and the rejections stay)
SEARCH_COUNTERS = tuple(f"dispatch_stats.{k}" for k in ("grid_candidates", "within_radius", "within_bound",
                                                        "insertions_evaluated", "skipped_by_cost_bound"))
#: the version that wrote the run (``source``: commit, uncommitted edits)
VERSION = ("source.commit", "source.dirty")


def _strip(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if k != "timings_s" and not k.startswith(("t_exe", "t_iteration"))}
    if isinstance(d, list):
        return [_strip(x) for x in d]
    return d


def _drop(d: dict, dotted: str) -> None:
    *head, last = dotted.split(".")
    for k in head:
        d = d.get(k, {})
        if not isinstance(d, dict):
            return
    for k in [k for k in d if k == last or (last.endswith("*") and k.startswith(last[:-1]))]:
        del d[k]


def file_digest(path: Path, ignore: Iterable[str] = ()) -> str:
    """sha256 (16 hex digits) of one output file, timings aside; ``ignore``: dotted ``run.json`` keys
    to leave out as well (a trailing ``*`` matches a prefix)."""
    if path.name == "run.json":
        d = _strip(json.loads(path.read_text()))
        for key in ("config.output.dir", "files", *ignore):  # files: the others' hashes, batches' timings in them
            _drop(d, key)
        data = json.dumps(d, sort_keys=True).encode()
    elif path.name == "batches.parquet":
        df = pd.read_parquet(path)
        data = df[[c for c in df.columns if not (c.startswith("t_") or c.endswith("_s"))]].to_csv().encode()
    else:
        data = path.read_bytes()
    return hashlib.sha256(data).hexdigest()[:16]


def run_digests(root: str | Path, ignore: Iterable[str] = ()) -> dict[str, str]:
    """``{relative path: digest}`` of every file under ``root`` (one run directory, or a tree of them)."""
    root = Path(root)
    keys = tuple(ignore)
    return {str(p.relative_to(root)): file_digest(p, keys) for p in sorted(root.rglob("*")) if p.is_file()}
