"""The dispatchers by name (``dispatch.strategy``): adding one means a module and a line here.

A dispatcher has ``dispatch_window(sim, lo, hi, t_grid)``: assign (or reject) requests ``lo..hi-1``
of the simulation ``sim``, whose decision times fall in the current rebalancing interval that
started at ``t_grid``. Adding one means writing a module and registering it here; the simulation
loop does not change.
"""

from __future__ import annotations

from starsplus.dispatch.batch import BatchDispatcher
from starsplus.dispatch.greedy import GreedyDispatcher

DISPATCHERS = {
    "stars+": GreedyDispatcher,
    "ustars+": lambda cfg: BatchDispatcher(cfg, weighted=False),
    "wstars+": lambda cfg: BatchDispatcher(cfg, weighted=True),
    "ilp": lambda cfg: _ilp(cfg),
}


def _ilp(cfg):
    from starsplus.dispatch.ilp.dispatcher import (
        IlpDispatcher,  # imported on use: it pulls in HiGHS
    )

    return IlpDispatcher(cfg)


def make_dispatcher(cfg):
    """The dispatcher named by ``cfg.dispatch.strategy``."""
    return DISPATCHERS[cfg.dispatch.strategy](cfg)
