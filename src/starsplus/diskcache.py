"""One disk cache for the expensive, deterministic arrays: oracle matrices, meeting points, cover cache.

Layout under the cache root (:func:`cache_root`)::

    <root>/<kind>/<key>/                 a complete entry: its files, and ``manifest.json`` written last
    <root>/<kind>/<key>.lock             the entry's inter-process lock (``fcntl.flock``; never deleted)
    <root>/<kind>/<key>.work/            scratch a resumable build keeps between attempts (the cover cache)
    <root>/<kind>/.<key>.tmp-XXXX/       an entry being written, renamed to ``<key>/`` once complete

The protocol, so that many processes may start on one cache at once:

- **Complete or absent.** An entry is written into a temporary folder beside its final place; every
  file is fsynced, then the manifest (names and sizes of the files), then the folder is renamed into
  place (``os.replace``). A reader sees no entry or a complete one, never half of one; a folder
  without a manifest (an older layout, a foreign write) counts as absent.
- **One builder.** A builder holds an exclusive lock on ``<key>.lock``. A second process that
  wants the same entry waits for the lock, then finds the entry complete and loads it: nobody
  computes twice. Readers of a complete entry take no lock. A builder killed half-way leaves only a
  temporary folder (removed by the next builder) and its lock is released by the kernel.
- **Damage is found and said.** The manifest also holds a checksum of each file's ends (size,
  first and last 64 KiB: cheap on GB files). An entry whose manifest is missing or of another
  format, or whose file is missing, of another size or fails its checksum, is built again, and a
  :class:`CacheRebuilt` warning says so once (the CLI prints it as one ``note:`` line).
- **Read-only is fine.** When the root cannot be written, the value is computed and not stored.

The usual call is :func:`get_or_build`; :class:`Entry` gives the pieces (lock, building, scratch)
to a build that needs more, such as the resumable cover cache.

This is a foundation module: it imports only the standard library, numpy and ``starsplus.errors``.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import secrets
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from starsplus.errors import StarsError

__all__ = ["CACHE_ENV", "DAMAGED", "MANIFEST", "Entry", "cache_root", "entry", "get_or_build", "make_key", "write_atomic"]

CACHE_ENV = "STARSPLUS_CACHE"
MANIFEST = "manifest.json"
_MANIFEST_FORMAT = "starsplus-diskcache-v1"
#: what a damaged or foreign entry raises when it is read; such an entry is rebuilt
DAMAGED = (OSError, ValueError, KeyError, EOFError)
_EDGE_BYTES = 1 << 16  # a file's checksum covers its first and last 64 KiB (and its size): cheap on GB files


class CacheRebuilt(UserWarning):
    """An entry was found damaged (truncated, changed, or of an older format) and built again."""


def edge_checksum(path: Path) -> str:
    """sha256 of a file's size, first and last 64 KiB: catches truncation and damaged ends at no cost."""
    size = path.stat().st_size
    h = hashlib.sha256(str(size).encode())
    with open(path, "rb") as f:
        h.update(f.read(_EDGE_BYTES))
        if size > _EDGE_BYTES:
            f.seek(max(_EDGE_BYTES, size - _EDGE_BYTES))
            h.update(f.read(_EDGE_BYTES))
    return h.hexdigest()

T = TypeVar("T")
KeyPart = bytes | str | int | float | np.ndarray


def cache_root(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The cache root: ``explicit``, else ``$STARSPLUS_CACHE``, else ``~/.cache/starsplus``.

    Parameters
    ----------
    explicit : path, optional
        A folder chosen by the caller (e.g. ``network.cache_dir`` of a scenario).

    Returns
    -------
    Path
        The folder (not created here).
    """
    if explicit:
        return Path(explicit)
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "starsplus"


def _part_bytes(part: KeyPart) -> bytes:
    if isinstance(part, np.ndarray):
        return np.ascontiguousarray(part).tobytes()
    if isinstance(part, bytes):
        return part
    if isinstance(part, str):
        return part.encode()
    if isinstance(part, (bool, int, np.integer)):
        return np.int64(part).tobytes()
    if isinstance(part, (float, np.floating)):
        return np.float64(part).tobytes()
    raise TypeError(f"a cache key part must be bytes, str, int, float or an array, not {type(part).__name__}")


def make_key(version: str, *parts: KeyPart, length: int = 32) -> str:
    """A cache key: the sha256 of a format version and the raw bytes of ``parts``, in hex.

    Parameters
    ----------
    version : str
        The format version of the kind (e.g. ``"matrix-v1"``); bump it when the stored layout or the
        computation changes, and every old entry is left unread.
    *parts : bytes, str, int, float or ndarray
        What the cached value depends on, in a fixed order: arrays by their contiguous bytes (not
        dtype or shape), strings as UTF-8, ints as int64, floats as float64. The parts are hashed
        one after the other with no separator (as the caches always did, so that the key recorded
        in ``run.json`` as ``network.oracle_key`` stays the same): a kind must hash a fixed sequence
        of parts whose sizes follow from the data.
    length : int
        Hex digits kept (32 = 128 bits).

    Returns
    -------
    str
        ``length`` lower-case hex digits.
    """
    h = hashlib.sha256(version.encode())
    for part in parts:
        h.update(_part_bytes(part))
    return h.hexdigest()[:length]


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The sha256 of a file's bytes (hex), read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def fsync_path(path: Path, directory: bool = False) -> None:
    """Flush a file (or a folder's entries) to disk; file systems that cannot are skipped."""
    try:
        fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a directory; the rename is still atomic
    finally:
        os.close(fd)


def _fresh_name(parent: Path, prefix: str, suffix: str = "") -> Path:
    # pid + random: unique across processes and hosts; created with the umask's permissions (mkstemp
    # and mkdtemp would make them private, and a cache may be shared)
    return parent / f"{prefix}{os.getpid()}-{secrets.token_hex(4)}{suffix}"


def write_atomic(path: str | os.PathLike[str], write: Callable[[Path], object]) -> Path:
    """Write one file atomically: ``write(tmp)`` beside it, fsync, then rename over ``path``.

    Parameters
    ----------
    path : path
        The final file. Its suffix is kept at the end of the temporary name, so ``np.save`` and
        ``np.savez`` write exactly the name they are given.
    write : callable(Path)
        Writes the content to the temporary path it is given.

    Returns
    -------
    Path
        ``path``; readers see the old file or the new one, never part of one.
    """
    path = Path(path)
    tmp = _fresh_name(path.parent, f".{path.stem}.", f".tmp{path.suffix}")
    try:
        write(tmp)
        fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_path(path.parent, directory=True)
    return path


@dataclass(frozen=True)
class Entry:
    """One cache entry: the folder ``<root>/<kind>/<key>`` and the files beside it (see the module docstring).

    Parameters
    ----------
    folder : Path
        The entry's final folder; its parent is the kind's folder, its name the key.
    """

    folder: Path

    @property
    def key(self) -> str:
        """The entry's key (its folder name)."""
        return self.folder.name

    @property
    def lock_path(self) -> Path:
        """The lock file beside the folder."""
        return self.folder.with_name(self.folder.name + ".lock")

    @property
    def work(self) -> Path:
        """Scratch folder for a resumable build (kept between attempts; the builder removes it when done)."""
        return self.folder.with_name(self.folder.name + ".work")

    def manifest(self) -> dict | None:
        """The manifest of a complete entry (``files``: name -> bytes, ``meta``), or None when incomplete."""
        try:
            data = json.loads((self.folder / MANIFEST).read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) and data.get("format") == _MANIFEST_FORMAT else None

    def damage(self) -> str | None:
        """Why the folder in place is not a usable entry (None when it is complete, or absent).

        Checks the manifest (format), every file's size and, where the manifest has them, the
        checksums of the files' ends (:func:`edge_checksum`).
        """
        if not self.folder.exists():
            return None
        man = self.manifest()
        if man is None:
            return "no manifest of this format (an older version's cache, or a write cut short)"
        try:
            for name, size in man["files"].items():
                path = self.folder / name
                if not path.is_file():
                    return f"{name} missing"
                if path.stat().st_size != size:
                    return f"{name} has {path.stat().st_size:,} bytes, the manifest says {size:,} (truncated?)"
                want = man.get("checksums", {}).get(name)
                if want is not None and edge_checksum(path) != want:
                    return f"{name} differs from what was written (checksum)"
        except (OSError, KeyError, AttributeError) as exc:
            return f"unreadable ({exc})"
        return None

    def is_complete(self) -> bool:
        """Whether a complete entry is in place (its manifest exists and every file has its size)."""
        man = self.manifest()
        if man is None:
            return False
        try:
            return all((self.folder / name).stat().st_size == size for name, size in man["files"].items())
        except (OSError, KeyError, AttributeError):
            return False

    @contextmanager
    def lock(self) -> Iterator[bool]:
        """Hold the entry's exclusive inter-process lock (blocks while another process holds it).

        Yields
        ------
        bool
            True when this process may write the entry: the lock is held (or the file system has no
            locks; writes stay atomic, only the "nobody computes twice" promise is lost). False when
            the cache cannot be written (read-only root): compute, write nothing.
        """
        try:
            self.folder.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            fd = -1
        if fd < 0:
            yield False
            return
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
                locked = True
            except OSError:
                locked = False  # e.g. ENOLCK on some network file systems
            if locked:
                self._remove_stale_temporaries()
            yield True
        finally:
            os.close(fd)  # releases the lock; the lock file stays (deleting it would race with openers)

    def _remove_stale_temporaries(self) -> None:
        """Remove what builders of this entry killed half-way left (only the lock holder builds)."""
        for stale in self.folder.parent.glob(f".{self.key}.tmp-*"):
            shutil.rmtree(stale, ignore_errors=True)
        for stale in self.folder.parent.glob(f".{self.key}.old-*"):
            shutil.rmtree(stale, ignore_errors=True)

    @contextmanager
    def building(self, meta: dict | None = None) -> Iterator[Path]:
        """Write the entry: yield a temporary folder to fill, then make it the entry, atomically.

        Call it while holding :meth:`lock`. On a normal exit every file is fsynced, the manifest is
        written last, and the folder replaces any previous one; on an exception it is removed and
        the previous state is kept.

        Parameters
        ----------
        meta : dict, optional
            JSON-serialisable facts stored in the manifest under ``meta``.

        Yields
        ------
        Path
            The temporary folder (same file system as the entry, so the final rename is atomic).
        """
        parent = self.folder.parent
        parent.mkdir(parents=True, exist_ok=True)
        tmp = _fresh_name(parent, f".{self.key}.tmp-")
        tmp.mkdir()
        old: Path | None = None
        try:
            yield tmp
            files, sums = {}, {}
            for p in sorted(tmp.rglob("*")):
                if p.is_file():
                    fsync_path(p)
                    files[p.relative_to(tmp).as_posix()] = p.stat().st_size
                    sums[p.relative_to(tmp).as_posix()] = edge_checksum(p)
            manifest = {"format": _MANIFEST_FORMAT, "key": self.key, "files": files, "checksums": sums,
                        "meta": meta or {}}
            write_atomic(tmp / MANIFEST, lambda p: p.write_text(json.dumps(manifest, indent=1) + "\n"))
            fsync_path(tmp, directory=True)
            if self.folder.exists():  # a folder cannot be renamed over a non-empty one: move it aside first
                old = _fresh_name(parent, f".{self.key}.old-")
                os.replace(self.folder, old)
            os.replace(tmp, self.folder)
            fsync_path(parent, directory=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if old is not None and not self.folder.exists():  # interrupted between the two renames
                os.replace(old, self.folder)
                old = None
            raise
        finally:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)


def said_rebuilt(where: Entry, damage: str) -> None:
    """Say, once per entry and reason, that a damaged entry is being built again (a :class:`CacheRebuilt`
    warning; the CLI prints it as one line)."""
    import warnings

    warnings.warn(f"cache entry {where.folder}: {damage}; building it again", CacheRebuilt, stacklevel=3)


def entry(kind: str, key: str, root: str | os.PathLike[str] | None = None) -> Entry:
    """The entry ``key`` of ``kind`` under the cache root (see :func:`cache_root` for ``root``).

    Parameters
    ----------
    kind : str
        What is cached (a folder name, e.g. ``"oracle"``, ``"meeting_points"``, ``"cover"``).
    key : str
        The entry's key, e.g. from :func:`make_key`: a plain name (no path separator, no leading dot).
    root : path, optional
        The cache root.
    """
    for name, what in ((kind, "kind"), (key, "key")):
        if not name or name.startswith(".") or "/" in name or os.sep in name:
            raise StarsError(f"a disk-cache {what} must be a plain folder name, not {name!r}", source="diskcache")
    return Entry(cache_root(root) / kind / key)


def get_or_build(
    where: Entry,
    build: Callable[[], T],
    save: Callable[[T, Path], object],
    load: Callable[[Path], T],
    *,
    use_cache: bool = True,
    meta: dict | None = None,
) -> tuple[T, bool]:
    """Load an entry when it is complete, otherwise build it once (across processes) and store it.

    Parameters
    ----------
    where : Entry
        The entry (:func:`entry`).
    build : callable() -> value
        Computes the value (deterministic: every process must get the same).
    save : callable(value, Path)
        Writes the value's files into the folder it is given.
    load : callable(Path) -> value
        Reads them back from the entry's folder; raising ``OSError``, ``ValueError``, ``KeyError`` or
        ``EOFError`` marks the entry damaged, and it is rebuilt.
    use_cache : bool
        False: always build, read and write nothing.
    meta : dict, optional
        Stored in the manifest.

    Returns
    -------
    value, hit : tuple
        The value, and whether it came from the cache (False: this process built it).
    """
    if not use_cache:
        return build(), False
    damage = where.damage()
    if damage is None and where.folder.exists():
        try:
            return load(where.folder), True
        except DAMAGED as exc:
            damage = f"unreadable ({exc})"  # rebuilt below, under the lock
    with where.lock() as writable:
        if writable:
            damage = where.damage()
            if damage is None and where.folder.exists():
                try:
                    return load(where.folder), True  # another process built it while we waited
                except DAMAGED as exc:
                    damage = f"unreadable ({exc})"
        if damage is not None:
            said_rebuilt(where, damage)
        value = build()
        if writable:
            try:
                with where.building(meta) as tmp:
                    save(value, tmp)
            except OSError:
                pass  # a full disk only costs the computation next time
        return value, False
