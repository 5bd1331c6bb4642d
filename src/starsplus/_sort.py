"""Small numba sorting kernels for the simulation's kernels.

numba's own ``np.argsort(..., kind="mergesort")`` is generic code that takes about 2 s to compile
on a first run (and a slice assignment pulls in numba's shape-error message code, 1-3 s more);
these loops compile in a fraction of that and give the same order.
"""

from __future__ import annotations

import numpy as np

from starsplus._compile.cache import njit


@njit(cache=True)
def lex_order(primary, secondary):
    """The permutation sorting by ``(primary, secondary)`` ascending; rows equal on both keep their order.

    A bottom-up merge sort, O(n log n). With ``secondary`` ascending in the input (ids in the order
    they were scanned, say) it is the stable sort by ``primary`` alone, what
    ``np.argsort(primary, kind="mergesort")`` gives.

    Parameters
    ----------
    primary : (n,) float64
        First key (no NaN).
    secondary : (n,) int32
        Second key, for ties of the first.

    Returns
    -------
    (n,) int64
        Row indices in sorted order.
    """
    n = primary.shape[0]
    a = np.empty(n, np.int64)
    for i in range(n):
        a[i] = i
    b = np.empty(n, np.int64)
    width = 1
    while width < n:
        lo = 0
        while lo < n:
            mid = lo + width if lo + width < n else n
            hi = mid + width if mid + width < n else n
            i, j = lo, mid
            for o in range(lo, hi):
                take_left = i < mid
                if take_left and j < hi:  # both runs have rows: the right one goes first only if smaller
                    x, y = a[i], a[j]
                    take_left = not (primary[y] < primary[x] or (primary[y] == primary[x]
                                                                 and secondary[y] < secondary[x]))
                if take_left:
                    b[o] = a[i]
                    i += 1
                else:
                    b[o] = a[j]
                    j += 1
            lo += 2 * width
        for o in range(n):  # not a[:] = b (the slice assignment's compile cost, module docstring)
            a[o] = b[o]
        width *= 2
    return a
