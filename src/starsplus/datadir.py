"""Where the real data lives.

The project never copies the shared data; it reads it in place. The directory is, in order:
the ``STARSPLUS_DATA`` environment variable, an explicit argument (config ``data_dir`` or the
CLI's ``--data-dir``), then ``../shared/data`` next to the current directory or next to the
repository this package was installed from. Paths in configs may start with ``{data}``.
"""

from __future__ import annotations

import os
from pathlib import Path

from starsplus.errors import StarsError

ENV_VAR = "STARSPLUS_DATA"


def _candidates() -> list[Path]:
    here = Path(__file__).resolve()
    roots = [Path.cwd(), *Path.cwd().parents[:2], *here.parents[:4]]
    return [r / ".." / "shared" / "data" for r in roots] + [r / "shared" / "data" for r in roots]


def data_dir(explicit: str | os.PathLike | None = None) -> Path | None:
    """Return the data directory, or ``None`` when none can be found."""
    env = os.environ.get(ENV_VAR)
    # an explicit folder (--data-dir, data_dir=) wins over the environment variable
    chosen = (Path(explicit), "data_dir") if explicit else (Path(env), ENV_VAR) if env else None
    if chosen is not None:
        cand, source = chosen
        if cand.is_dir():
            return cand.resolve()
        raise StarsError(f"data directory {cand} does not exist", source=source)
    for cand in _candidates():
        if cand.is_dir():
            return cand.resolve()
    return None


def resolve_path(path: str | os.PathLike, *, base: Path | None = None, data: str | os.PathLike | None = None) -> Path:
    """Expand ``{data}`` in ``path`` and make it absolute (relative paths are taken from ``base``)."""
    text = str(path)
    if "{data}" in text:
        d = data_dir(data)
        if d is None:
            raise StarsError(
                f"path {text!r} uses {{data}} but no data directory was found; set {ENV_VAR} or --data-dir"
            )
        text = text.replace("{data}", str(d))
    p = Path(text).expanduser()
    if not p.is_absolute() and base is not None:
        p = base / p
    return p
