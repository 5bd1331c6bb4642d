"""sha256 of every output file of a tree of run directories, wall-clock timings aside.

For a change that must not change behaviour (a refactor): run the same scenarios before and after
(`benchmarks/before_after.sh`) and compare the two listings. Timings are left out: ``run.json``'s
``timings_s`` and ``t_exe*`` / ``t_iteration*`` keys, the output folder, and the time columns of
``batches.parquet`` (``t_*`` or ``*_s``); everything else is hashed as written.

Usage: python benchmarks/output_hashes.py RUNS_ROOT > hashes.txt
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pandas as pd


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items()
                if k != "timings_s" and not k.startswith(("t_exe", "t_iteration"))}
    if isinstance(d, list):
        return [_strip(x) for x in d]
    return d


def digest(path: Path) -> str:
    """The file's sha256 (16 hex digits), timings aside."""
    if path.name == "run.json":
        d = _strip(json.loads(path.read_text()))
        d.get("config", {}).get("output", {}).pop("dir", None)
        data = json.dumps(d, sort_keys=True).encode()
    elif path.name == "batches.parquet":
        df = pd.read_parquet(path)
        data = df[[c for c in df.columns if not (c.startswith("t_") or c.endswith("_s"))]].to_csv().encode()
    else:
        data = path.read_bytes()
    return hashlib.sha256(data).hexdigest()[:16]


def main() -> None:
    root = Path(sys.argv[1])
    for p in sorted(root.rglob("*")):
        if p.is_file():
            print(digest(p), p.relative_to(root))


if __name__ == "__main__":
    main()
