"""Progress of a long run: a live bar on a terminal, plain lines elsewhere, or the caller's callback.

``progress="auto"`` (the API's default) draws a bar on a terminal (``sys.stderr.isatty()``);
elsewhere (a notebook, a log file) it prints a plain line to stderr at most every 30 s, so a
short run prints nothing. ``True`` shows progress, ``False`` or ``None`` hides it, and a callable
is called as ``progress(done, total, sim_time_s)``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Literal

from starsplus.errors import StarsError

#: ``"auto"``, True, False/None, or a callable ``progress(done, total, sim_time_s)``
ProgressArg = bool | Literal["auto"] | Callable[..., None] | None


class Lines:
    """Progress as plain lines on stderr, at most one per ``every_s`` seconds (notebooks, log files)."""

    def __init__(self, what: str, every_s: float = 30.0) -> None:
        self.what, self.every_s = what, every_s
        self.t0: float | None = None
        self.last = 0.0
        self.printed = False

    def __call__(self, done: int, total: int, sim_time_s: float | None = None) -> None:
        now = time.perf_counter()
        if self.t0 is None:
            self.t0 = self.last = now
        finished = done >= total
        if now - self.last < self.every_s and not (finished and self.printed):
            return
        self.last, self.printed = now, True
        line = f"{self.what}: {done:,} / {total:,} ({100.0 * done / max(total, 1):.0f}%)"
        if sim_time_s is not None:
            h, m = divmod(int(sim_time_s) // 60, 60)
            line += f", sim {h:02d}:{m:02d}, {done / max(now - self.t0, 1e-9):,.0f} req/s"
        print(line, file=sys.stderr, flush=True)


@contextmanager
def rich_bar(what: str, sim_clock: bool) -> Iterator[Callable[..., None]]:
    """A live progress bar on stderr (a terminal), with the simulated clock and the rate when ``sim_clock``."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeRemainingColumn,
    )

    extra = [TextColumn("sim {task.fields[sim]}"), TextColumn("{task.fields[rate]} req/s")] if sim_clock else []
    bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), TaskProgressColumn(), *extra,
                   TimeRemainingColumn(), console=Console(stderr=True), transient=False)
    state: dict[str, Any] = {}

    def on_progress(done: int, total: int, sim_time_s: float | None = None) -> None:
        if "task" not in state:
            state["task"] = bar.add_task(what, total=total, sim="", rate="")
            state["t0"] = time.perf_counter()
        if sim_clock and sim_time_s is not None:
            h, m = divmod(int(sim_time_s) // 60, 60)
            rate = done / max(time.perf_counter() - state["t0"], 1e-9)
            bar.update(state["task"], completed=done, sim=f"{h:02d}:{m:02d}", rate=f"{rate:,.0f}")
        else:
            bar.update(state["task"], completed=done)

    with bar:
        yield on_progress


@contextmanager
def reporter(progress: ProgressArg, what: str, sim_clock: bool) -> Iterator[Callable[..., None] | None]:
    """The progress callback for ``progress`` (see the module docstring), for the time of a ``with``."""
    if callable(progress):
        yield progress
    elif progress is None or progress is False:
        yield None
    elif progress is True or progress == "auto":
        if sys.stderr.isatty():  # a terminal: a live bar; a notebook or a file would get a broken one
            with rich_bar(what, sim_clock) as on_progress:
                yield on_progress
        else:
            yield Lines(what)
    else:
        raise StarsError(f"progress must be 'auto', True, False, None or a callable, got {progress!r}",
                         source="progress")
