"""Local process pools that stop at once on Ctrl-C or a failure.

``with ProcessPoolExecutor(...)`` ends in ``shutdown(wait=True)``: on Ctrl-C it would still run
every queued task (an experiment's cells, a cover cache's partitions) before the interrupt shows.
:func:`process_pool` cancels the queued tasks and ends the running ones instead; their work is
written atomically, so what an ended task leaves is swept or redone when the job is resumed.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager


def stop(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued tasks of ``pool`` and end (SIGTERM) its worker processes."""
    for pid in list(getattr(pool, "_processes", None) or {}):  # no public way before Python 3.14
        try:
            os.kill(pid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            pass
    pool.shutdown(wait=False, cancel_futures=True)


@contextmanager
def process_pool(jobs: int, **kwargs) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``max(1, jobs)`` workers (``kwargs`` passed on) that is
    shut down normally when the block ends, and :func:`stop`-ped when it raises."""
    pool = ProcessPoolExecutor(max_workers=max(1, jobs), **kwargs)
    try:
        yield pool
    except BaseException:
        stop(pool)
        raise
    pool.shutdown()
