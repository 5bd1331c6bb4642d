"""Pick the oracle a scenario asks for: the full matrix, the cover cache, or ``auto``."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from starsplus.diskcache import entry
from starsplus.oracle.matrix import (
    MatrixOracle,
    build_oracle,
    fits,
    network_key,
)
from starsplus.types import Network

if TYPE_CHECKING:
    from starsplus.oracle.cover.store import CoverOracle


def make_oracle(net: Network, kind: str = "matrix", *, cache: str | os.PathLike | None = None,
                max_memory_gb: float | None = None, partition_size: int = 500, min_len: int = 2, jobs: int = 2,
                progress: Callable[[int, int], None] | None = None, zones: str | os.PathLike | None = None,
                direction: str = "destination", cluster: Any = None) -> MatrixOracle | CoverOracle:
    """The oracle ``kind`` (``matrix``, ``cache``, or ``auto``: the matrix when it fits).

    Parameters
    ----------
    net
        The road network.
    kind
        ``matrix`` (all pairs), ``cache`` (the paper's cover cache) or ``auto``.
    cache
        Cache root (default: ``$STARSPLUS_CACHE`` or ``~/.cache/starsplus``).
    max_memory_gb
        Memory budget of the matrix, in GB (default: 80% of the memory available now); ``auto``
        takes the cover cache when the matrix does not fit it.
    partition_size, min_len, jobs, progress
        Cover cache only (see :func:`starsplus.oracle.cover.store.build_cover_oracle`): nodes per
        k-means region, ``L`` (sub-paths shorter than this many nodes are forked), worker
        processes, and a ``progress(done, total)`` callback.
    zones
        Partition the cover cache by the taxi zones of this shapefile (zip) instead of k-means
        regions of ``partition_size`` nodes.
    direction
        ``"destination"``: partition the cache's destinations (the paper's scheme); ``"source"``:
        its sources (the symmetrical version).
    cluster
        Cover cache only: build its partitions on this Dask cluster (scheduler address or client).

    Returns
    -------
    MatrixOracle or CoverOracle
        The oracle, loaded from the disk cache when it holds one for this network and settings.
    """

    if kind == "auto":
        kind = "matrix" if fits(net.n_nodes, max_memory_gb) else "cache"
    if kind == "matrix":
        return build_oracle(net, cache=cache, max_memory_gb=max_memory_gb)
    # the cover cache's modules (and scipy's k-means) load only for a cover run: 0.5 s less to start
    from starsplus.oracle.cover.store import build_cover_oracle
    labels, part = None, f"s{partition_size}"
    if zones is not None:
        from starsplus.inputs.zones import read_taxi_zones, zone_partition

        x, y = net.projected()
        labels = zone_partition(net.lon, net.lat, read_taxi_zones(Path(zones)), x, y)
        part = "zones"
    name = f"{network_key(net)}-{part}-L{min_len}" + ("-src" if direction == "source" else "")
    return build_cover_oracle(net, entry("cover", name, cache).folder, partition_size=partition_size,
                              min_len=min_len, jobs=jobs, progress=progress, key=name, labels=labels,
                              direction=direction, cluster=cluster)
