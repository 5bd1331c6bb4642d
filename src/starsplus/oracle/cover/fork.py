"""Extended cover sets (the paper's 'Improvements'): forking short sub-paths, then a greedy hitting set.

A source ``u`` whose common sub-path ``p_u`` has fewer than ``L`` nodes is extended where ``p_u``
ends (at its root ``r``): the destinations are grouped by the next node their paths take from
``r``, and each group continues on its own common sub-path; a branch still short of ``L - 1``
nodes past ``r`` forks again, and a branch stops at a destination. The leaves of this fork tree
depend only on ``r``. ``u`` must then be hit on ``p_u`` or on every leaf (``p_u`` followed by the
leaf). All these node sets go to the paper's greedy hitting set: the node in the most uncovered
sets first, frequencies kept in a bucket queue, ``O(sum of set sizes)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from starsplus._compile.cache import njit


class Leaves(NamedTuple):
    """The fork trees' leaves, as :func:`_fork_leaves` appends them: leaf ``k``'s nodes past its root are
    ``nodes[ptr[k]:ptr[k + 1]]``, and ``dest[k]`` is one destination (column) whose path takes it."""

    ptr: np.ndarray  # int64 (leaves + 1,)
    nodes: np.ndarray  # int32 (room,), grown by the caller when a root's leaves do not fit
    dest: np.ndarray  # int64 (leaves,)


class ForkBuffers(NamedTuple):
    """:func:`_fork_leaves`'s scratch space, made once for every root (:func:`_all_leaves`)."""

    groups: np.ndarray  # int64 (levels, |D|): the destination groups, a child's a sub-range of its parent's
    path: np.ndarray  # int64 (n,): the branch's nodes past the root
    stack: np.ndarray  # int64 (frames, 5): pending frames (node, level, group start, group end, prefix length)
    prefixes: np.ndarray  # int64 (frames, need + 1): each pending frame's prefix


@njit(cache=True)
def _emit(pbuf, pl, jrep, leaf_ptr, leaf_nodes, leaf_dest, n_leaf, n_item):
    if n_item + pl > leaf_nodes.shape[0]:
        return n_leaf, -1  # out of room: the caller grows leaf_nodes and redoes this root
    for i in range(pl):
        leaf_nodes[n_item] = pbuf[i]
        n_item += 1
    leaf_dest[n_leaf] = jrep
    n_leaf += 1
    leaf_ptr[n_leaf] = n_item
    return n_leaf, n_item


@njit(cache=True)
def _fork_leaves(r, hop, dest, need, leaves, n_leaf, n_item, bufs):
    """Append the leaves of root ``r``'s fork tree: their nodes past ``r`` and one destination each.

    ``hop`` and ``dest`` as in :func:`_all_leaves`; ``leaves`` (:class:`Leaves`) holds ``n_leaf``
    leaves of ``n_item`` nodes so far. In ``bufs`` (:class:`ForkBuffers`), ``groups`` (levels, |D|)
    holds the destination groups (a child's group is a sub-range of its parent's, on the next level,
    so pending frames never collide); a frame's prefix (shorter than ``need``) is kept in
    ``prefixes`` with it. Returns ``(n_leaf, n_item)``, ``n_item = -1`` when the nodes do not fit.
    """
    leaf_ptr, leaf_nodes, leaf_dest = leaves
    sbuf, pbuf, stack, spath = bufs
    d = hop.shape[1]
    for j in range(d):
        sbuf[0, j] = j
    stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3], stack[0, 4] = r, 0, 0, d, 0
    top = 1
    while top > 0:
        top -= 1
        x, lev, lo, hi, plen = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3], stack[top, 4]
        for i in range(plen):
            pbuf[i] = spath[top, i]
        # destinations reached at x end their branch here: one leaf, the prefix itself
        rest = lo
        for q in range(lo, hi):
            j = sbuf[lev, q]
            if dest[j] == x:
                sbuf[lev, q], sbuf[lev, rest] = sbuf[lev, rest], sbuf[lev, q]
                rest += 1
        if rest > lo:
            n_leaf, n_item = _emit(pbuf, plen, sbuf[lev, lo], leaf_ptr, leaf_nodes, leaf_dest, n_leaf, n_item)
            if n_item < 0:
                return n_leaf, -1
        m = hi - rest
        if m == 0:
            continue
        # the others, grouped by their next node from x: the groups by ascending next node, each in
        # its previous order (what a stable sort gives); x has a few next nodes, so a scan per group
        # (against a sort per frame: 1.6 s instead of 1.8 s on a 723-destination DIMACS partition)
        tmp = np.empty(m, np.int64)
        filled = 0
        last = -1
        while filled < m:
            y = np.iinfo(np.int64).max
            for q in range(m):
                h = hop[x, sbuf[lev, rest + q]]
                if last < h < y:
                    y = h
            for q in range(m):
                j = sbuf[lev, rest + q]
                if hop[x, j] == y:
                    tmp[filled] = j
                    filled += 1
            last = y
        a = 0
        while a < m:
            y = hop[x, tmp[a]]
            b = a
            while b < m and hop[x, tmp[b]] == y:
                b += 1
            # the group's common sub-path from y: on while every path takes the same next node
            pl = plen
            pbuf[pl] = y
            pl += 1
            z = y
            while True:
                w = -1
                for q in range(a, b):
                    j = tmp[q]
                    if dest[j] == z:
                        w = -2
                        break
                    h = hop[z, j]
                    if w == -1:
                        w = h
                    elif h != w:
                        w = -2
                        break
                if w < 0:
                    break
                if pl >= pbuf.shape[0]:
                    break
                pbuf[pl] = w
                pl += 1
                z = w
            if pl >= need or lev + 1 >= sbuf.shape[0]:
                n_leaf, n_item = _emit(pbuf, pl, tmp[a], leaf_ptr, leaf_nodes, leaf_dest, n_leaf, n_item)
                if n_item < 0:
                    return n_leaf, -1
            else:  # still short: fork again where it ends
                for q in range(a, b):
                    sbuf[lev + 1, rest + q] = tmp[q]
                stack[top, 0], stack[top, 1] = z, lev + 1
                stack[top, 2], stack[top, 3], stack[top, 4] = rest + a, rest + b, pl
                for i in range(pl):
                    spath[top, i] = pbuf[i]
                top += 1
            a = b
    return n_leaf, n_item


@njit(cache=True)
def _all_leaves(hop, dest, root, need):
    """Fork-tree leaves of every root: ``(ptr by node, leaf_ptr, leaf_nodes, leaf_dest)``; ``hop`` is ``(n, |D|)``."""
    n, d = hop.shape
    is_root = np.zeros(n, np.bool_)
    for u in range(n):
        is_root[root[u]] = True
    n_roots = int(is_root.sum())
    cap_leaf = n_roots * d + 1
    leaf_ptr = np.zeros(cap_leaf + 1, np.int64)
    cap_item = 1024
    leaf_nodes = np.empty(cap_item, np.int32)
    leaf_dest = np.empty(cap_leaf, np.int64)
    levels = max(need, 1) + 1
    bufs = ForkBuffers(np.empty((levels, d), np.int64), np.empty(n, np.int64), np.empty((d * levels + 1, 5), np.int64),
                       np.empty((d * levels + 1, max(need, 1) + 1), np.int64))
    n_leaf = 0
    n_item = 0
    first = np.full(n, -1, np.int64)
    count = np.zeros(n, np.int64)
    for r in range(n):
        if not is_root[r]:
            continue
        first[r] = n_leaf
        while True:  # a root whose leaves do not fit is redone with twice the room
            got_leaf, got_item = _fork_leaves(r, hop, dest, need, Leaves(leaf_ptr, leaf_nodes, leaf_dest), n_leaf,
                                              n_item, bufs)
            if got_item >= 0:
                break
            bigger = np.empty(leaf_nodes.shape[0] * 2, np.int32)
            bigger[:n_item] = leaf_nodes[:n_item]
            leaf_nodes = bigger
        count[r] = got_leaf - n_leaf
        n_leaf, n_item = got_leaf, got_item
    return first, count, leaf_ptr[:n_leaf + 1], leaf_nodes[:n_item], leaf_dest[:n_leaf]


@njit(cache=True)
def _sets(parent, root, depth, need, first, count, leaf_ptr, leaf_nodes):
    """Every set to hit, as CSR: a source's root path, or its root path followed by each leaf."""
    n = parent.shape[0]
    total = 0
    n_sets = 0
    for u in range(n):
        if depth[u] >= need:
            total += depth[u] + 1
            n_sets += 1
        else:
            r = root[u]
            for lf in range(first[r], first[r] + count[r]):
                total += depth[u] + 1 + leaf_ptr[lf + 1] - leaf_ptr[lf]
                n_sets += 1
    ptr = np.zeros(n_sets + 1, np.int64)
    items = np.empty(total, np.int32)
    owner = np.empty(n_sets, np.int32)
    leaf = np.empty(n_sets, np.int64)
    s = 0
    k = 0
    for u in range(n):
        nl = 1 if depth[u] >= need else count[root[u]]
        for t in range(nl):
            x = u
            while True:
                items[k] = x
                k += 1
                if parent[x] < 0:
                    break
                x = parent[x]
            lf = -1
            if depth[u] < need:
                lf = first[root[u]] + t
                for i in range(leaf_ptr[lf], leaf_ptr[lf + 1]):
                    items[k] = leaf_nodes[i]
                    k += 1
            owner[s] = u
            leaf[s] = lf
            s += 1
            ptr[s] = k
    return ptr, items, owner, leaf


@njit(cache=True)
def greedy_hitting_set(ptr, items, n):
    """The paper's greedy hitting set: repeatedly the node in the most unhit sets (bucket queue)."""
    n_sets = ptr.shape[0] - 1
    freq = np.zeros(n, np.int64)
    for k in range(items.shape[0]):
        freq[items[k]] += 1
    # node -> sets incidence
    inc_ptr = np.zeros(n + 1, np.int64)
    for x in range(n):
        inc_ptr[x + 1] = inc_ptr[x] + freq[x]
    fill = inc_ptr[:-1].copy()
    inc = np.empty(items.shape[0], np.int32)  # set ids; int32 halves the largest array of the build
    for s in range(n_sets):
        for k in range(ptr[s], ptr[s + 1]):
            x = items[k]
            inc[fill[x]] = s
            fill[x] += 1
    maxf = int(freq.max()) if n > 0 else 0
    head = np.full(maxf + 1, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    prv = np.full(n, -1, np.int64)
    for x in range(n - 1, -1, -1):
        f = freq[x]
        if f > 0:
            nxt[x] = head[f]
            if head[f] >= 0:
                prv[head[f]] = x
            head[f] = x
    chosen = np.zeros(n, np.bool_)
    hit = np.zeros(n_sets, np.bool_)
    while True:
        while maxf > 0 and head[maxf] < 0:
            maxf -= 1
        if maxf == 0:
            break
        x = head[maxf]
        head[maxf] = nxt[x]
        if nxt[x] >= 0:
            prv[nxt[x]] = -1
        chosen[x] = True
        for k in range(inc_ptr[x], inc_ptr[x + 1]):
            s = inc[k]
            if hit[s]:
                continue
            hit[s] = True
            for q in range(ptr[s], ptr[s + 1]):
                y = items[q]
                if chosen[y]:
                    continue
                f = freq[y]
                # unlink y from bucket f, relink into f - 1
                if prv[y] >= 0:
                    nxt[prv[y]] = nxt[y]
                else:
                    head[f] = nxt[y]
                if nxt[y] >= 0:
                    prv[nxt[y]] = prv[y]
                freq[y] = f - 1
                prv[y] = -1
                nxt[y] = -1
                if f - 1 > 0:
                    nxt[y] = head[f - 1]
                    if head[f - 1] >= 0:
                        prv[head[f - 1]] = y
                    head[f - 1] = y
    return chosen


@njit(cache=True)
def _covers(parent, depth, need, root, first, count, leaf_ptr, leaf_nodes, leaf_dest, chosen, row_of, dist):
    """Each source's cover: one node on its root path if hit there, else one per leaf."""
    n = parent.shape[0]
    cov_row = np.empty(n, np.int32)
    cov_d = np.empty(n, np.float32)
    ov_ptr = [0]
    ov_row: list[int] = []  # a local annotation is never evaluated: numba compiles the same code
    ov_d = []
    for u in range(n):
        x = u
        w = -1
        while True:
            if chosen[x]:
                w = x
                break
            if parent[x] < 0:
                break
            x = parent[x]
        if w >= 0:  # on the common sub-path: on the path to every destination (the first one too)
            cov_row[u] = row_of[w]
            cov_d[u] = dist[u, 0] - dist[w, 0]
            continue
        r = root[u]
        q = len(ov_ptr) - 1
        cov_row[u] = -1 - q
        cov_d[u] = 0.0
        start = len(ov_row)
        for lf in range(first[r], first[r] + count[r]):
            wb = -1
            for i in range(leaf_ptr[lf], leaf_ptr[lf + 1]):
                if chosen[leaf_nodes[i]]:
                    wb = leaf_nodes[i]
                    break
            j = leaf_dest[lf]
            dup = False
            for i in range(start, len(ov_row)):
                if ov_row[i] == row_of[wb]:
                    dup = True
            if not dup:
                ov_row.append(row_of[wb])
                ov_d.append(dist[u, j] - dist[wb, j])
        ov_ptr.append(len(ov_row))
    return cov_row, cov_d, ov_ptr, ov_row, ov_d


def fork_covers(dist, hop, dest, parent, root, depth, min_len):
    """Cover nodes and per-source covers with sub-paths extended to ``min_len`` nodes (``L``).

    ``dist`` and ``hop`` are the ``(n, |D|)`` tables of :func:`starsplus.oracle.cover.build.destination_trees`,
    ``dest`` the destination of each column.
    """
    need = int(min_len) - 1
    dest_nodes = np.asarray(dest, np.int64)
    first, count, leaf_ptr, leaf_nodes, leaf_dest = _all_leaves(hop, dest_nodes, root, need)
    ptr, items, _, _ = _sets(parent, root, depth, need, first, count, leaf_ptr, leaf_nodes)
    chosen = greedy_hitting_set(ptr, items, parent.shape[0])
    cover = np.flatnonzero(chosen).astype(np.int32)
    row_of = np.full(parent.shape[0], -1, np.int32)
    row_of[cover] = np.arange(cover.size, dtype=np.int32)
    cov_row, cov_d, ov_ptr, ov_row, ov_d = _covers(parent, depth, need, root, first, count, leaf_ptr, leaf_nodes,
                                                   leaf_dest, chosen, row_of, dist)
    return cover, cov_row, cov_d, (np.asarray(ov_ptr, np.int64), np.asarray(ov_row, np.int32),
                                   np.asarray(ov_d, np.float32))

