"""The dispatchers by name (``dispatch.strategy``): adding one means a module and a line here.

A dispatcher (:class:`starsplus.dispatch.protocol.Dispatcher`) has ``dispatch_window(sim, lo, hi,
t_grid)``: assign (or reject) requests ``lo..hi-1`` of the simulation ``sim``, whose decision times
fall in the current rebalancing interval that started at ``t_grid``; ``close``, ``batches`` and
``iterations`` have defaults in :class:`~starsplus.dispatch.protocol.DispatcherBase`. Adding one
means writing a module and registering it here; the simulation loop does not change.
"""

from __future__ import annotations

from collections.abc import Callable

from starsplus.config import ScenarioConfig
from starsplus.dispatch.batch import BatchDispatcher
from starsplus.dispatch.greedy import GreedyDispatcher
from starsplus.dispatch.protocol import Dispatcher

#: Each strategy's constructor, from the scenario.
DISPATCHERS: dict[str, Callable[[ScenarioConfig], Dispatcher]] = {
    "stars+": GreedyDispatcher,
    "ustars+": lambda cfg: BatchDispatcher(cfg, weighted=False),
    "wstars+": lambda cfg: BatchDispatcher(cfg, weighted=True),
    "ilp": lambda cfg: _ilp(cfg),
}


def _ilp(cfg: ScenarioConfig) -> Dispatcher:
    from starsplus.dispatch.ilp.dispatcher import (
        IlpDispatcher,  # imported on use: it pulls in HiGHS
    )

    return IlpDispatcher(cfg)


def make_dispatcher(cfg: ScenarioConfig) -> Dispatcher:
    """The dispatcher named by ``cfg.dispatch.strategy``."""
    return DISPATCHERS[cfg.dispatch.strategy](cfg)
