"""Partitions of the destinations: regions of nearby nodes (the paper uses NYC taxi zones).

The common sub-path property holds best when a partition's destinations are close together,
so any network is split by k-means on the projected node coordinates (seeded, deterministic).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.cluster.vq import kmeans2

from starsplus.types import Network


def spatial_partition(net: Network, size: int, seed: int = 0) -> np.ndarray:
    """A partition label per node: ``ceil(n / size)`` k-means regions (empty ones dropped)."""
    n = net.n_nodes
    k = max(1, math.ceil(n / size))
    x, y = net.projected()
    pts = np.column_stack([x, y]).astype(np.float64)
    if k == 1:
        return np.zeros(n, np.int32)
    _, labels = kmeans2(pts, k, minit="++", seed=np.random.default_rng(seed), iter=20)
    _, labels = np.unique(labels, return_inverse=True)  # renumber without empty clusters
    return labels.astype(np.int32)


def groups(labels: np.ndarray) -> list[np.ndarray]:
    """The node ids of each partition, sorted."""
    order = np.argsort(labels, kind="stable")
    cuts = np.flatnonzero(np.diff(labels[order])) + 1
    return [g.astype(np.int32) for g in np.split(order, cuts)]
