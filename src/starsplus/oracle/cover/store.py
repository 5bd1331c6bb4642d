"""The cover cache as an oracle: built in parallel, resumable, saved to disk, memory-mapped on load.

``build_cover_oracle(net)`` partitions the nodes (k-means regions of ``partition_size`` nodes),
builds each partition in a worker process (both cores by default; a progress callback reports
partitions done), keeps each finished partition as a file so an interrupted build resumes where
it stopped, then assembles the flat arrays, saves them (``.npy``) and opens them memory-mapped.
The folder is keyed by the network's hash, the partition size and ``L``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from starsplus.oracle.cover.build import build_partition, reversed_graph
from starsplus.oracle.cover.cache import (
    CoverArrays,
    CoverHops,
    CoverKernel,
    SourceCover,
    assemble,
    kernel_view,
    mean_cover_size,
    nbytes,
)
from starsplus.oracle.cover.partition import groups, spatial_partition
from starsplus.types import Network

FORMAT = "cover-v1"
_REV = None  # the reversed graph, per worker process


@dataclass
class CoverOracle:
    """Distance oracle backed by the cover cache (same interface as :class:`starsplus.oracle.matrix.MatrixOracle`)."""

    time_to: CoverKernel | SourceCover
    next_hop_to: CoverHops
    key: str = ""
    cache_hit: bool = False
    build_s: float = 0.0
    info: dict | None = None

    @property
    def n_nodes(self) -> int:
        return int(self.time_to.n)

    storage: CoverArrays | None = None

    @property
    def nbytes(self) -> int:
        return nbytes(self.storage) if self.storage is not None else nbytes(self.time_to)

    def travel_time(self, s, t) -> np.ndarray:
        """Travel time in seconds from ``s`` to ``t`` (scalars or arrays), float64."""
        from starsplus.oracle.query import travel_times

        a, b = np.broadcast_arrays(np.asarray(s, np.int64), np.asarray(t, np.int64))
        return travel_times(self.time_to, a.ravel(), b.ravel()).reshape(a.shape)

    def path(self, s: int, t: int) -> np.ndarray:
        from starsplus.oracle.query import shortest_path

        return shortest_path(self.next_hop_to, int(s), int(t))


def _init(indptr, indices, weight, n, direction="destination") -> None:
    global _REV
    _REV = reversed_graph(indptr, indices, weight, n)
    if direction == "source":  # the symmetrical version: destination partitions of the reversed graph
        _REV = reversed_graph(_REV.indptr, _REV.indices, _REV.data, n)


def _build_one(dest: np.ndarray, min_len: int, path: str) -> str:
    part = build_partition(_REV, dest, min_len)
    tmp = f"{path}.{os.getpid()}.tmp.npz"
    np.savez(tmp, **part)
    os.replace(tmp, path)  # atomic: a partition file is complete or absent
    return path


_ARRAYS = ["part", "col", "cov_row", "cov_d", "m_off", "m_cols", "matrix", "ov_ptr", "ov_row", "ov_d"]


def _load(folder: Path, net: Network, key: str, t0: float, hit: bool) -> CoverOracle:
    meta = json.loads((folder / "cache.json").read_text())
    arrays = {name: np.load(folder / f"{name}.npy", mmap_mode="r") for name in _ARRAYS}
    cache = CoverArrays(**arrays, n=net.n_nodes)
    kernel = kernel_view(cache)
    if meta.get("direction", "destination") == "source":
        kernel = SourceCover(kernel, net.n_nodes)
    hops = CoverHops(kernel, net.indptr, net.indices, net.travel_time_s.astype(np.float64))
    return CoverOracle(kernel, hops, key, hit, time.perf_counter() - t0, meta, cache)


def build_cover_oracle(net: Network, folder: Path, *, partition_size: int = 500, min_len: int = 2, jobs: int = 2,
                       progress: Callable[[int, int], None] | None = None, key: str = "",
                       labels: np.ndarray | None = None, direction: str = "destination") -> CoverOracle:
    """Load the cover cache from ``folder``, or build (or finish building) it there.

    Parameters
    ----------
    net : Network
    folder : Path
        Where the cache lives (partition files while building, then the flat arrays).
    partition_size : int
        Destinations per partition (nodes per k-means region).
    min_len : int
        ``L``: sub-paths shorter than this many nodes are forked (1: no forking).
    jobs : int
        Worker processes building partitions.
    progress : callable(done, total), optional
    labels : array (n,), optional
        The partition of each node (e.g. :func:`starsplus.inputs.zones.zone_partition`); default
        k-means regions of ``partition_size`` nodes.
    direction : {"destination", "source"}
        Partition the destinations (the paper's main scheme) or the sources (its symmetrical
        version, :class:`~starsplus.oracle.cover.cache.SourceCover`).
    """
    if direction not in ("destination", "source"):
        raise ValueError(f"direction must be 'destination' or 'source', not {direction!r}")
    t0 = time.perf_counter()
    if (folder / "cache.json").exists():
        return _load(folder, net, key, t0, True)
    parts_dir = folder / "parts"
    parts_dir.mkdir(parents=True, exist_ok=True)
    if labels is None:
        labels = spatial_partition(net, partition_size)
    dests = groups(labels)
    paths = [str(parts_dir / f"{i:05d}.npz") for i in range(len(dests))]
    todo = [i for i, p in enumerate(paths) if not Path(p).exists()]
    done = len(dests) - len(todo)
    if progress:
        progress(done, len(dests))
    args = (net.indptr, net.indices, net.travel_time_s.astype(np.float64), net.n_nodes, direction)
    if todo:
        with ProcessPoolExecutor(max_workers=max(1, jobs), initializer=_init, initargs=args) as pool:
            futures = [pool.submit(_build_one, dests[i], min_len, paths[i]) for i in todo]
            for fut in as_completed(futures):
                fut.result()
                done += 1
                if progress:
                    progress(done, len(dests))
    parts = []
    for p in paths:
        with np.load(p) as z:
            parts.append({k: z[k] for k in z.files})
    cache = assemble(parts, net.n_nodes)
    for name in _ARRAYS:
        np.save(folder / f"{name}.npy", getattr(cache, name))
    meta = {"format": FORMAT, "direction": direction, "partitions": len(dests), "partition_size": partition_size, "min_len": min_len,
            "largest_partition": int(max(d.size for d in dests)),
            "bytes": nbytes(cache), "mean_cover_size": mean_cover_size(cache),
            "cover_nodes": int(sum(p["cover"].size for p in parts)), "build_s": time.perf_counter() - t0}
    (folder / "cache.json").write_text(json.dumps(meta, indent=2) + "\n")
    shutil.rmtree(parts_dir, ignore_errors=True)
    return _load(folder, net, key, t0, False)
