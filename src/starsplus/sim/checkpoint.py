"""Checkpoints of a long simulation: the loop's state on disk every so often, resumed after a kill.

An ILP day at the paper's demand takes hours; a run killed on the way (a reboot, Ctrl-C, a machine
taken back) starts again from its last checkpoint instead of from midnight. ``output.checkpoint_s``
sets the wall-clock seconds between two saves; the file lies beside the run directory
(``<run dir>.checkpoint``) and is removed once the run directory is written.

A checkpoint holds everything the loop changes: the simulation state (fleet, requests, grid,
counters), the dispatcher and the rebalancer objects (their carried requests, pools, random
generators), the shifts still to come and their generator, the next interval and the time spent so
far. What the loop only reads, the oracle's and the walking network's arrays, is not written: the
run that resumes builds them again from the same inputs and they are put back in place (pickle's
persistent ids), so a checkpoint of the five boroughs is not the size of its cover cache.

A run resumed from a checkpoint writes the same run directory, byte for byte, as one that ran
through (``run.json``'s timings aside): the state is all there is. A checkpoint is used only by
the run it belongs to: its key hashes the config (less the output keys), the input files and
the package's own source, so a changed config, input or version starts afresh (the stale file is
replaced at the first save).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: the objects of a :class:`~starsplus.dispatch.state.Simulation` a checkpoint leaves out (read-only)
EXTERNAL = ("time_to", "next_hop_to", "node_x", "node_y", "meeting_points")


def source_digest() -> str:
    """sha256 of the package's Python source files (which state a checkpoint can be read back into)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def run_key(config: dict[str, Any], input_hashes: dict[str, str]) -> str:
    """The key of a run's checkpoints: its config (without ``output``), inputs and source code."""
    cfg = {k: v for k, v in config.items() if k != "output"}
    text = json.dumps({"config": cfg, "inputs": input_hashes, "source": source_digest()}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _externals(sim: Any) -> dict[int, str]:
    """``id(object) -> name`` of the read-only objects of ``sim`` and of their arrays."""
    out: dict[int, str] = {}
    for name in EXTERNAL:
        obj = getattr(sim, name)
        out[id(obj)] = name
        parts = obj if isinstance(obj, tuple) else tuple(getattr(obj, "__dict__", {}).values())
        for i, part in enumerate(parts):
            if hasattr(part, "shape"):  # an array of a tuple (an oracle's) or of a dataclass (meeting points)
                out.setdefault(id(part), f"{name}.{i}")
    return out


def _resolve(sim: Any, name: str) -> Any:
    head, _, idx = name.partition(".")
    obj = getattr(sim, head)
    if not idx:
        return obj
    parts = obj if isinstance(obj, tuple) else tuple(getattr(obj, "__dict__", {}).values())
    return parts[int(idx)]


@dataclass
class Checkpoint:
    """Where and how often a run saves its loop state, and which run it belongs to.

    Attributes
    ----------
    path : Path
        The checkpoint file (written atomically: a kill while saving keeps the previous one).
    every_s : float
        Wall-clock seconds between two saves (the first one ``every_s`` after the loop starts).
    key : str
        The run's key (:func:`run_key`); a file with another key is not resumed from.
    saves : int
        Saves made by this process.
    resumed_at : int or None
        The interval the run resumed at, when it did.
    """

    path: Path
    every_s: float
    key: str
    saves: int = 0
    resumed_at: int | None = None
    _last: float = field(default_factory=time.perf_counter)

    def due(self) -> bool:
        """Whether ``every_s`` have passed since the last save (or the start)."""
        return time.perf_counter() - self._last >= self.every_s

    def save(self, sim: Any, loop: dict[str, Any]) -> None:
        """Write ``sim`` (less its read-only arrays) and the loop's own state ``loop``."""
        ext = _externals(sim)

        class _Pickler(pickle.Pickler):
            def persistent_id(self, obj: Any) -> str | None:
                return ext.get(id(obj))

        buf = io.BytesIO()
        _Pickler(buf, protocol=5).dump({"key": self.key, "sim": sim, "loop": loop})
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            fh.write(buf.getbuffer())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)
        self.saves += 1
        self._last = time.perf_counter()

    def load(self, sim: Any) -> tuple[Any, dict[str, Any]] | None:
        """The saved ``(sim, loop)`` with ``sim``'s read-only arrays put back, or None when there is
        no checkpoint of this run (none, another key, or a file that cannot be read)."""
        if not self.path.is_file():
            return None

        class _Unpickler(pickle.Unpickler):
            def persistent_load(self, pid: Any) -> Any:
                return _resolve(sim, str(pid))

        try:
            with open(self.path, "rb") as fh:
                data = _Unpickler(fh).load()
        except Exception:  # noqa: BLE001 (a truncated or foreign file: start afresh, it is replaced)
            return None
        if not isinstance(data, dict) or data.get("key") != self.key:
            return None
        self.resumed_at = int(data["loop"]["k"])
        self._last = time.perf_counter()
        return data["sim"], data["loop"]

    def remove(self) -> None:
        """Delete the checkpoint (the run directory is written)."""
        self.path.unlink(missing_ok=True)
