"""Run directories written whole or not at all, and read only when complete.

A run directory is what every later command trusts, so it must never mix two runs. The writer
(:func:`starsplus.rundir.write.write_tables`) fills a hidden sibling, ``.NAME.partial-PID``, and
only then puts it in place with :func:`replace_dir`: on Linux one ``renameat2(RENAME_EXCHANGE)``
swaps the new folder with the old one atomically, elsewhere two renames do (a kill between them
leaves the earlier run under ``.NAME.old-PID``, never a mixed folder). A run killed at any moment
therefore leaves the target as it was: absent, or the previous complete run, untouched.

``run.json``, written last, lists every other file with its size and sha256 (``files``);
:func:`check_complete` refuses a folder where one is missing, has another size, or is not listed
(the audit, :mod:`starsplus.audit`, also checks the hashes, independently).
"""

from __future__ import annotations

import ctypes
import os
import shutil
from pathlib import Path

from starsplus.diskcache import file_sha256, fsync_path
from starsplus.errors import StarsError

#: The files a run directory may hold besides ``run.json`` (``batches.parquet`` only for the ILP).
RUN_FILES = ("requests.parquet", "stops.parquet", "vehicles.parquet", "nodes.parquet", "edges.parquet",
             "metrics.json", "batches.parquet")
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def partial_dir(target: Path) -> Path:
    """A fresh hidden sibling of ``target`` to write into; stale ones of dead processes are removed."""
    target.parent.mkdir(parents=True, exist_ok=True)
    for old in target.parent.glob(f".{target.name}.partial-*"):
        pid = old.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(old, ignore_errors=True)
    tmp = target.parent / f".{target.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    return tmp


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # someone else's process
    return True


def refuse_foreign(target: Path) -> None:
    """Refuse to replace a folder that is not a run directory (it would be deleted)."""
    if target.exists() and (not target.is_dir() or (any(target.iterdir()) and not (target / "run.json").exists())):
        raise StarsError("exists and is not a run directory (no run.json); the run would replace it: choose "
                         "another output folder or remove it", source=str(target))


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where the system cannot."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2  # the C library already loaded: no search for it
    except (OSError, AttributeError):
        return False
    return fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


def replace_dir(tmp: Path, target: Path) -> None:
    """Put the complete folder ``tmp`` at ``target``, replacing an earlier one (module docstring)."""
    _sync(tmp)  # the files are on disk before the folder that holds them is in place
    if not target.exists():
        os.rename(tmp, target)
        return
    if _exchange(tmp, target):
        shutil.rmtree(tmp)  # now the earlier run
        return
    old = target.parent / f".{target.name}.old-{os.getpid()}"
    shutil.rmtree(old, ignore_errors=True)
    os.rename(target, old)
    os.rename(tmp, target)
    shutil.rmtree(old)


def _sync(folder: Path) -> None:
    for path in folder.iterdir():
        fsync_path(path)
    fsync_path(folder, directory=True)


def manifest(folder: Path) -> dict[str, dict[str, int | str]]:
    """``{name: {"bytes", "sha256"}}`` of the run files in ``folder`` (what ``run.json`` lists)."""
    return {name: {"bytes": (folder / name).stat().st_size, "sha256": file_sha256(folder / name)}
            for name in RUN_FILES if (folder / name).is_file()}


def check_complete(folder: Path, run_info: dict) -> None:
    """Raise :class:`StarsError` (one line, naming the files) unless ``folder`` is one complete run.

    A folder written before the manifest existed (no ``files`` in ``run.json``) is accepted as it is.
    """
    files = run_info.get("files")
    if files is None:
        return
    if not isinstance(files, dict):
        raise StarsError("run.json: 'files' must be an object", source=str(folder))
    missing = sorted(n for n in files if not (folder / n).is_file())
    changed = sorted(n for n in files if n not in missing and (folder / n).stat().st_size != files[n].get("bytes"))
    extra = sorted(n for n in RUN_FILES if n not in files and (folder / n).is_file())
    if missing or changed or extra:
        parts = [f"{label}: {', '.join(names)}" for label, names in
                 (("missing", missing), ("not of this run", changed), ("not listed in run.json", extra)) if names]
        raise StarsError("incomplete or mixed run directory (" + "; ".join(parts) + ")", source=str(folder))
