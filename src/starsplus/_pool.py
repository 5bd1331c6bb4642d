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

#: seconds :func:`stop` waits for the pool's manager thread to notice its ended workers
MANAGER_JOIN_S = 5.0


def stop(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued tasks of ``pool``, end (SIGTERM) its worker processes and wait for the
    pool's manager thread to finish.

    The wait is for CPython 3.11's exit hook: it checks that the manager's wake-up pipe is open,
    then writes to it, while the manager thread may close the pipe in between (it does once it
    sees the ended workers); the lost race prints an ``OSError: [Errno 9] Bad file descriptor``
    traceback after "interrupted". Joined first, the pipe is closed before the hook looks.
    """
    for pid in list(getattr(pool, "_processes", None) or {}):  # no public way before Python 3.14
        try:
            os.kill(pid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            pass
    pool.shutdown(wait=False, cancel_futures=True)
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None and manager.is_alive():
        manager.join(MANAGER_JOIN_S)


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
