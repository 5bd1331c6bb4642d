"""The cover cache as an oracle: built in parallel, resumable, saved to disk, memory-mapped on load.

``build_cover_oracle(net)`` partitions the nodes (k-means regions of ``partition_size`` nodes),
builds each partition in a worker process (both cores by default; a progress callback reports
partitions done), keeps each finished partition as a file so an interrupted build resumes where
it stopped, then assembles the flat arrays, saves them (``.npy``) and opens them memory-mapped.
The folder is keyed by the network's hash, the partition size and ``L``. It is a
:mod:`starsplus.diskcache` entry: one process builds it while the others wait for it, the
partition files live in the entry's scratch folder (``<folder>.work``) until the flat arrays are
complete, and the folder appears complete or not at all. A read-only cache location builds in a
temporary folder of the process instead.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from starsplus._pool import process_pool
from starsplus.diskcache import DAMAGED, Entry, write_atomic
from starsplus.oracle.cover.build import build_partition, search_graph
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
    """Distance oracle backed by the cover cache: an :class:`~starsplus.oracle.protocol.Oracle`, like
    :class:`starsplus.oracle.matrix.MatrixOracle`."""

    time_to: CoverKernel | SourceCover
    next_hop_to: CoverHops
    key: str = ""
    cache_hit: bool = False
    build_s: float = 0.0
    info: dict | None = None

    @property
    def n_nodes(self) -> int:
        """Number of nodes the oracle answers for."""
        return int(self.time_to.n)

    storage: CoverArrays | None = None

    @property
    def nbytes(self) -> int:
        """Memory held by the cache's arrays, in bytes (the stored layout when kept, else the kernels')."""
        return nbytes(self.storage) if self.storage is not None else nbytes(self.time_to)

    def travel_time(self, s: ArrayLike, t: ArrayLike) -> np.ndarray:
        """Travel time in seconds from ``s`` to ``t`` (scalars or arrays), float64."""
        from starsplus.oracle.query import travel_times

        a, b = np.broadcast_arrays(np.asarray(s, np.int64), np.asarray(t, np.int64))
        return travel_times(self.time_to, a.ravel(), b.ravel()).reshape(a.shape)

    def path(self, s: int, t: int) -> np.ndarray:
        """Nodes of a shortest path from ``s`` to ``t`` (both included), by the cache's pruned search."""
        from starsplus.oracle.query import shortest_path

        return shortest_path(self.next_hop_to, int(s), int(t))


def _init(indptr, indices, weight, n, direction="destination") -> None:
    global _REV
    _REV = search_graph(indptr, indices, weight, n, direction)


def _build_one(dest: np.ndarray, min_len: int, path: str) -> str:
    part = build_partition(_REV, dest, min_len)
    # a partition file is complete or absent; ignored: numpy's stub reads a key of `part` as perhaps
    # `allow_pickle` (its keys are the partition's array names)
    write_atomic(path, lambda tmp: np.savez(tmp, **part))  # type: ignore[arg-type]
    return path


_ARRAYS = ["part", "col", "cov_row", "cov_d", "m_off", "m_cols", "matrix", "ov_ptr", "ov_row", "ov_d"]


def _load(folder: Path, net: Network, key: str, t0: float, hit: bool) -> CoverOracle:
    meta = json.loads((folder / "cache.json").read_text())
    arrays = {name: np.load(folder / f"{name}.npy", mmap_mode="r") for name in _ARRAYS}
    cache = CoverArrays(**arrays, n=net.n_nodes)
    view = kernel_view(cache)
    source = meta.get("direction", "destination") == "source"
    kernel: CoverKernel | SourceCover = SourceCover(view, net.n_nodes) if source else view
    hops = CoverHops(kernel, net.indptr, net.indices, net.travel_time_s.astype(np.float64))
    return CoverOracle(kernel, hops, key, hit, time.perf_counter() - t0, meta, cache)


def content_digest(folder: str | os.PathLike) -> dict[str, str]:
    """sha256 of every file of a cover cache entry, its build time (``build_s``) aside.

    Two builds of the same network and settings, local or on a cluster, resumed or not, give the
    same digests (the manifest is read without cache.json's size and checksum, which vary with ``build_s``).
    """
    out = {}
    for p in sorted(Path(folder).iterdir()):
        if p.suffix == ".json":
            meta = json.loads(p.read_text())
            meta.pop("build_s", None)
            meta.get("files", {}).pop("cache.json", None)
            meta.get("checksums", {}).pop("cache.json", None)
            out[p.name] = hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()
        else:
            out[p.name] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def build_cover_oracle(net: Network, folder: Path, *, partition_size: int = 500, min_len: int = 2, jobs: int = 2,
                       progress: Callable[[int, int], None] | None = None, key: str = "",
                       labels: np.ndarray | None = None, direction: str = "destination",
                       cluster: Any = None) -> CoverOracle:
    """Load the cover cache from ``folder``, or build (or finish building) it there.

    Parameters
    ----------
    net : Network
    folder : Path
        The cache entry's folder (``<root>/cover/<name>``, see :func:`starsplus.oracle.select.make_oracle`);
        the partition files are kept beside it in ``<folder>.work`` while building.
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
    cluster : str or distributed.Client, optional
        Build the missing partitions as tasks on this Dask cluster (a scheduler address or a
        client) instead of ``jobs`` local processes
        (:func:`starsplus.oracle.cover.cluster.build_partitions_on_cluster`); the cache is the same,
        byte for byte.
    """
    if direction not in ("destination", "source"):
        raise ValueError(f"direction must be 'destination' or 'source', not {direction!r}")
    t0 = time.perf_counter()
    where = Entry(Path(folder))
    if where.is_complete():
        try:
            return _load(where.folder, net, key, t0, True)
        except DAMAGED:
            pass  # rebuilt below, under the lock
    with where.lock() as writable:
        if writable and where.is_complete():
            try:
                return _load(where.folder, net, key, t0, True)  # another process built it while we waited
            except DAMAGED:
                pass
        if not writable:  # read-only cache location: build in a folder of our own (mmaps outlive its removal)
            with tempfile.TemporaryDirectory(prefix="starsplus-cover-", ignore_cleanup_errors=True) as tmp:
                return _build(net, Entry(Path(tmp) / where.key), partition_size, min_len, jobs, progress, key,
                              labels, direction, t0, cluster)
        return _build(net, where, partition_size, min_len, jobs, progress, key, labels, direction, t0, cluster)


def _build(net: Network, where: Entry, partition_size: int, min_len: int, jobs: int,
           progress: Callable[[int, int], None] | None, key: str, labels: np.ndarray | None, direction: str,
           t0: float, cluster: Any = None) -> CoverOracle:
    """Build the partitions missing from ``where.work``, then the entry itself (call it holding the lock)."""
    parts_dir = where.work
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
    if todo and cluster is not None:
        from starsplus.oracle.cover.cluster import build_partitions_on_cluster

        def one_done() -> None:
            nonlocal done
            done += 1
            if progress:
                progress(done, len(dests))

        build_partitions_on_cluster(cluster, args, dests, todo, paths, min_len, key or where.key, one_done)
    elif todo:
        with process_pool(jobs, initializer=_init, initargs=args) as pool:  # Ctrl-C: stops at once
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
    meta = {"format": FORMAT, "direction": direction, "partitions": len(dests), "partition_size": partition_size, "min_len": min_len,
            "largest_partition": int(max(d.size for d in dests)),
            "bytes": nbytes(cache), "mean_cover_size": mean_cover_size(cache),
            "cover_nodes": int(sum(p["cover"].size for p in parts)), "build_s": time.perf_counter() - t0}
    with where.building({"format": FORMAT}) as tmp:
        for name in _ARRAYS:
            np.save(tmp / f"{name}.npy", getattr(cache, name))
        (tmp / "cache.json").write_text(json.dumps(meta, indent=2) + "\n")
    shutil.rmtree(parts_dir, ignore_errors=True)
    return _load(where.folder, net, key, t0, False)
