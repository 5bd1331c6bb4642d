"""The dispatchers by name (``dispatch.strategy``), and the registry other packages extend.

A dispatcher (:class:`starsplus.dispatch.protocol.Dispatcher`) has ``dispatch_window(sim, lo, hi,
t_grid)``: assign (or reject) requests ``lo..hi-1`` of the simulation ``sim``, whose decision times
fall in the current rebalancing interval that started at ``t_grid``; ``close``, ``batches`` and
``iterations`` have defaults in :class:`~starsplus.dispatch.protocol.DispatcherBase`.

Three ways to add one, none of which edits this package: pass an instance to
:func:`starsplus.api.simulate` (``dispatcher=``); register a factory ``factory(cfg)`` under a
name with :func:`register_dispatcher` (then ``dispatch.strategy = "name"`` selects it); or, from
another installed package, an entry point in the group ``starsplus.dispatchers`` whose object is
that factory (``[project.entry-points."starsplus.dispatchers"] mine = "mypkg:MyDispatcher"``).
Config strings resolve through :data:`DISPATCHERS`; the simulation loop knows no dispatcher by name.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, MutableMapping
from typing import Generic, TypeVar

from starsplus.config import ScenarioConfig
from starsplus.dispatch.batch import BatchDispatcher
from starsplus.dispatch.greedy import GreedyDispatcher
from starsplus.dispatch.protocol import Dispatcher
from starsplus.errors import StarsError, did_you_mean

F = TypeVar("F")


class Registry(MutableMapping[str, F], Generic[F]):
    """Factories by name, with the entry points of the group ``group`` loaded on first lookup.

    Parameters
    ----------
    group : str
        The entry-point group other packages register under (e.g. ``starsplus.dispatchers``).
    key : str
        The config key whose value names an entry (named in errors).
    builtin : dict
        The built-in factories; they win over an entry point of the same name.
    """

    def __init__(self, group: str, key: str, builtin: dict[str, F]) -> None:
        self.group, self.key = group, key
        self._items: dict[str, F] = dict(builtin)
        self._loaded = False

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        from importlib.metadata import entry_points

        for ep in sorted(entry_points(group=self.group), key=lambda e: e.name):
            if ep.name in self._items:
                continue  # a built-in name is never replaced from outside
            try:
                self._items[ep.name] = ep.load()
            except Exception as exc:  # a broken plug-in names itself, it does not break the others
                raise StarsError(f"the entry point {ep.name!r} = {ep.value!r} of group {self.group!r} cannot be "
                                 f"loaded: {exc}", source=self.key) from None

    def __getitem__(self, name: str) -> F:
        self._load()
        if name not in self._items:
            raise StarsError(f"unknown name {name!r}{did_you_mean(name, self._items)}; known: "
                             f"{', '.join(self._items)} (others register with "
                             f"starsplus.dispatch.registry or the entry-point group {self.group!r})",
                             source=self.key)
        return self._items[name]

    def __setitem__(self, name: str, factory: F) -> None:
        self._items[name] = factory

    def __delitem__(self, name: str) -> None:
        del self._items[name]

    def __iter__(self) -> Iterator[str]:
        self._load()
        return iter(self._items)

    def __len__(self) -> int:
        self._load()
        return len(self._items)


def _ilp(cfg: ScenarioConfig) -> Dispatcher:
    from starsplus.dispatch.ilp.dispatcher import (
        IlpDispatcher,  # imported on use: it pulls in HiGHS
    )

    return IlpDispatcher(cfg)


#: Each strategy's constructor, from the scenario; extended by :func:`register_dispatcher` and the
#: entry points of ``starsplus.dispatchers``.
DISPATCHERS: Registry[Callable[[ScenarioConfig], Dispatcher]] = Registry(
    "starsplus.dispatchers", "dispatch.strategy",
    {"stars+": GreedyDispatcher, "ustars+": lambda cfg: BatchDispatcher(cfg, weighted=False),
     "wstars+": lambda cfg: BatchDispatcher(cfg, weighted=True), "ilp": _ilp})


def register_dispatcher(name: str, factory: Callable[[ScenarioConfig], Dispatcher]) -> None:
    """Make ``dispatch.strategy = name`` build ``factory(cfg)`` (a class taking the config will do)."""
    DISPATCHERS[name] = factory


def make_dispatcher(cfg: ScenarioConfig) -> Dispatcher:
    """The dispatcher named by ``cfg.dispatch.strategy``."""
    return DISPATCHERS[cfg.dispatch.strategy](cfg)
