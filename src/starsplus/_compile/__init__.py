"""Compiling the kernels: numba's on-disk cache kept consistent with the sources, and the first
run's second compiling process. Private: the rest of the package takes ``njit`` from
:mod:`starsplus._compile.cache`.

* :mod:`starsplus._compile.cache`: the digest-keyed cache folder and its locator, ``njit`` and
  :func:`~starsplus._compile.cache.njit_borrowing` (kernels without reference counting), the compile notice.
* :mod:`starsplus._compile.ahead`: a forked child that compiles, stage by stage, the kernels a run
  calls later while the parent compiles the ones it calls first. What it compiles comes from the
  callers: the simulation loop's own kernels, and a dispatcher's through its ``warmup`` hook
  (:meth:`starsplus.dispatch.protocol.DispatcherBase.warmup`).

Importing :mod:`~starsplus._compile.cache` puts the cache locator first in numba's list, so every
module that defines ``@njit(cache=True)`` kernels imports ``njit`` from there before its decorators run.
"""
