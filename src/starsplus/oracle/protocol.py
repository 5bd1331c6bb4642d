"""What every distance oracle offers: the :class:`Oracle` protocol and the types of its kernel views.

Two oracles implement it, structurally (neither inherits from it):
:class:`starsplus.oracle.matrix.MatrixOracle` (the full all-pairs matrix) and
:class:`starsplus.oracle.cover.store.CoverOracle` (the paper's cover cache). The simulator and the
dispatchers take the oracle's two kernel views, :data:`TravelTimes` and :data:`NextHops`, and query
them with :func:`starsplus.oracle.query.tt` and :func:`starsplus.oracle.query.next_hop`, which pick
the lookup from the view's type (at compile time in numba kernels).
"""

from __future__ import annotations

from typing import Protocol, TypeAlias, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from starsplus.oracle.cover.cache import (
    CoverArrays,
    CoverHops,
    CoverKernel,
    SourceCover,
)

#: The travel-time view the kernels take: the full matrix ``time_to[t, s]`` (float32 seconds), the
#: cover cache's kernel layout, its symmetrical (source-partition) version, or its storage layout.
TravelTimes: TypeAlias = np.ndarray | CoverKernel | SourceCover | CoverArrays

#: The next-hop view the kernels take: the full table ``next_hop_to[t, s]`` (int16/int32 node ids)
#: or the cover cache with the graph (:class:`~starsplus.oracle.cover.cache.CoverHops`).
NextHops: TypeAlias = np.ndarray | CoverHops


@runtime_checkable
class Oracle(Protocol):
    """Travel times and shortest paths between the nodes of one network.

    Attributes (read-only)
    ----------------------
    time_to : TravelTimes
        Kernel view of the travel times (query with :func:`starsplus.oracle.query.tt`).
    next_hop_to : NextHops
        Kernel view of the next hops (query with :func:`starsplus.oracle.query.next_hop`).
    key : str
        Cache key of the oracle (a hash of the network, and of the cache's settings).
    cache_hit : bool
        Whether it was loaded from the disk cache rather than computed.
    build_s : float
        Seconds it took to load or compute.
    n_nodes : int
        Nodes of the network.
    nbytes : int
        Memory the oracle's arrays take, in bytes.
    """

    @property
    def time_to(self) -> TravelTimes:
        """Kernel view of the travel times (query with :func:`starsplus.oracle.query.tt`)."""
        ...

    @property
    def next_hop_to(self) -> NextHops:
        """Kernel view of the next hops (query with :func:`starsplus.oracle.query.next_hop`)."""
        ...

    @property
    def key(self) -> str:
        """Cache key of the oracle (a hash of the network, and of the cache's settings)."""
        ...

    @property
    def cache_hit(self) -> bool:
        """Whether it was loaded from the disk cache rather than computed."""
        ...

    @property
    def build_s(self) -> float:
        """Seconds it took to load or compute."""
        ...

    @property
    def n_nodes(self) -> int:
        """Nodes of the network."""
        ...

    @property
    def nbytes(self) -> int:
        """Memory the oracle's arrays take, in bytes."""
        ...

    def travel_time(self, s: ArrayLike, t: ArrayLike) -> np.ndarray:
        """Travel time in seconds from ``s`` to ``t`` (node ids, scalars or arrays), float64."""
        ...

    def path(self, s: int, t: int) -> np.ndarray:
        """Node ids of the shortest path from ``s`` to ``t``, both included."""
        ...
