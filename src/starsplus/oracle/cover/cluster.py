"""Building the cover cache's partitions as tasks on a Dask cluster (``starsplus oracle --cluster``).

The partitions are independent (each is the shortest-path trees of its destinations), so each is
one task. The graph is sent to every worker once (``scatter(broadcast=True)``), each worker
reverses it once and keeps it for the tasks that follow, and each task returns its partition's
arrays to the client, which writes the partition file exactly as a local build does (one file per
partition, written atomically). Workers need no shared file system and no write access to the
cache: only the client touches the cache folder. The same partition files, assembled by the same
code in the same order, give a cache byte-identical to the local build's, and a build killed
half-way resumes (on the cluster or locally) from the partition files already written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from starsplus.diskcache import write_atomic
from starsplus.errors import StarsError

CONNECT_TIMEOUT_S = 20  # how long to try reaching the scheduler before saying it cannot be reached
_REVERSED: dict[str, Any] = {}  # per worker process: the reversed graph of each build (keyed by the build's key)


def _partition_task(key: str, graph: tuple, dest: np.ndarray, min_len: int) -> dict[str, np.ndarray]:
    """One partition on a worker (the reversed graph is built on the worker's first task of ``key``)."""
    from starsplus.oracle.cover.build import build_partition, search_graph

    rev = _REVERSED.get(key)
    if rev is None:
        _REVERSED.clear()  # one build at a time per worker: drop an earlier build's graph
        rev = _REVERSED[key] = search_graph(*graph)
    return build_partition(rev, dest, min_len)


def _saver(part: dict[str, np.ndarray]) -> Callable[[Any], None]:
    """Writes one partition's arrays to the path it is given (for :func:`write_atomic`)."""

    def save(tmp: Any) -> None:
        # ignored: numpy's stub reads a key of `part` as perhaps `allow_pickle`
        np.savez(tmp, **part)  # type: ignore[arg-type]

    return save


def build_partitions_on_cluster(address: Any, graph: tuple, dests: Sequence[np.ndarray], todo: Sequence[int],
                                paths: Sequence[str], min_len: int, key: str,
                                on_done: Callable[[], None] | None = None) -> None:
    """Build partitions ``todo`` on the Dask cluster at ``address`` and write each to ``paths[i]``.

    Parameters
    ----------
    address : str or distributed.Client
        A scheduler address (``tcp://host:8786``) or a connected client.
    graph : tuple
        ``(indptr, indices, travel_time_s float64, n_nodes, direction)``: the network, as
        :func:`starsplus.oracle.cover.store._init` takes it.
    dests, todo, paths
        The destinations of every partition, the ones to build, and each one's file.
    min_len : int
        ``L`` (see :func:`starsplus.oracle.cover.build.build_partition`).
    key : str
        The cache entry's key: names the tasks and the reversed graph kept on the workers.
    on_done : callable, optional
        Called once per partition written.
    """
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise StarsError("--cluster needs dask.distributed (pip install distributed)") from exc
    own = not isinstance(address, Client)
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S) if own else address
    except OSError as exc:
        raise StarsError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from exc
    try:
        shared = client.scatter(graph, broadcast=True)  # one copy of the network per worker, not one per task
        futures = {client.submit(_partition_task, key, shared, dests[i], min_len, pure=False,
                                 key=f"starsplus-cover-{key}-{i:05d}"): i for i in todo}
        for fut in as_completed(list(futures)):
            i = futures[fut]
            part = fut.result()
            fut.release()
            write_atomic(paths[i], _saver(part))
            if on_done:
                on_done()
    finally:
        if own:
            client.close()
