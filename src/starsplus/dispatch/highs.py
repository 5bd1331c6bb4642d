"""HiGHS (through highspy) set up once for the optimisation models of the simulator.

Two models use it: the ILP baseline's assignment ILP (:mod:`starsplus.dispatch.ilp.assign`) and the
rebalancing LP (:func:`starsplus.dispatch.rebalance.rebalance_lp`). Both get a solver that prints
nothing, runs with a fixed seed, and a model passed in one column-wise sparse ``HighsLp``.
"""

from __future__ import annotations

import os
import sys
import threading

import highspy
import numpy as np

#: name of the thread a solve runs in (see :func:`_run`)
SOLVE_THREAD = "starsplus-highs"


def _run(h: highspy.Highs) -> highspy.HighsStatus:
    """``h.run()``, answering Ctrl-C at once: in the main thread the solve runs in a daemon thread
    (highspy releases the GIL while it solves) and the main thread waits in short joins, so a
    KeyboardInterrupt is raised within 0.05 s instead of when the solve ends. The abandoned solve
    finishes on its own; the CLI leaves with ``os._exit`` without waiting for it (a daemon thread:
    :func:`starsplus.cli.main`)."""
    if threading.current_thread() is not threading.main_thread():
        return h.run()  # signals reach the main thread only
    out: list = []

    def solve() -> None:
        try:
            out.append(h.run())
        except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread
            out.append(exc)

    t = threading.Thread(target=solve, name=SOLVE_THREAD, daemon=True)
    t.start()
    while t.is_alive():
        t.join(0.05)
    if isinstance(out[0], BaseException):
        raise out[0]
    return out[0]


def run(h: highspy.Highs) -> None:
    """``h.run()`` (interruptible, :func:`_run`); HiGHS fixes its thread pool at the first run of the
    process, so on a thread count change the run fails: reset the global scheduler once and retry."""
    if _run(h) == highspy.HighsStatus.kError and h.getModelStatus() == highspy.HighsModelStatus.kNotset:
        highspy.Highs.resetGlobalScheduler(True)
        if _run(h) == highspy.HighsStatus.kError:
            raise RuntimeError(f"HiGHS failed: {h.modelStatusToString(h.getModelStatus())}")


def _new_highs() -> highspy.Highs:
    """``highspy.Highs()`` without the banner it prints on stdout (from C++, so at the fd level):
    a run's console output stays the simulator's own."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stream without a file descriptor
        return highspy.Highs()
    sys.stdout.flush()
    saved, devnull = os.dup(fd), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        return highspy.Highs()
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def solver(threads: int, **options) -> highspy.Highs:
    """A quiet HiGHS instance: no output, ``threads`` threads, random seed 0, then ``options``.

    Parameters
    ----------
    threads : int
        HiGHS threads (1 keeps a search reproducible).
    **options
        Further HiGHS options by name (e.g. ``solver="simplex"``, ``time_limit=20.0``).

    Returns
    -------
    highspy.Highs
        With every option set (ValueError for one HiGHS rejects).
    """
    h = _new_highs()
    for k, v in dict(output_flag=False, threads=int(threads), random_seed=0, **options).items():
        if h.setOptionValue(k, v) == highspy.HighsStatus.kError:
            raise ValueError(f"HiGHS rejects option {k}={v!r}")
    return h


def column_lp(cost, row_index, col_start, row_lower, row_upper, integer: bool) -> highspy.HighsLp:
    """A model of 0/1-bounded columns whose constraint matrix holds ones only, column-wise.

    Parameters
    ----------
    cost : array_like of float, shape (n_col,)
        Objective coefficient of each column (minimised).
    row_index, col_start : array_like of int
        The ones of the matrix in compressed-column form: column ``c`` has ones in rows
        ``row_index[col_start[c]:col_start[c + 1]]``.
    row_lower, row_upper : array_like of float, shape (n_row,)
        Row bounds (``-highspy.kHighsInf`` for none).
    integer : bool
        Integer columns (a MIP) rather than continuous ones (an LP).

    Returns
    -------
    highspy.HighsLp
        Ready for ``Highs.passModel``.
    """
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = len(cost), len(row_lower)
    lp.col_cost_ = np.asarray(cost, dtype=np.float64)
    lp.col_lower_, lp.col_upper_ = np.zeros(len(cost)), np.ones(len(cost))
    lp.row_lower_, lp.row_upper_ = np.asarray(row_lower, np.float64), np.asarray(row_upper, np.float64)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = lp.num_col_, lp.num_row_
    lp.a_matrix_.start_ = np.asarray(col_start, dtype=np.int32)
    lp.a_matrix_.index_ = np.asarray(row_index, dtype=np.int32)
    lp.a_matrix_.value_ = np.ones(len(row_index))
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger] * len(cost)
    return lp
