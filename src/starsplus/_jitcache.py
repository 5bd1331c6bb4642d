"""Keep numba's on-disk cache consistent with the sources.

numba's ``cache=True`` keys a cached kernel on the file that defines it, not on the files of the
kernels it calls and inlines: after editing ``fleet.py`` the cached ``greedy_window`` (defined in
``dispatch/greedy.py``) would silently keep running the old ``advance``. So at import we hash
every source file of the package; when the hash differs from the one stored beside the cache,
the package's cached kernels are deleted and recompile on first use.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_ROOT = Path(__file__).resolve().parent


def sources_digest() -> str:
    h = hashlib.sha256()
    for p in sorted(_ROOT.rglob("*.py")):
        h.update(p.relative_to(_ROOT).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def ensure_consistent() -> None:
    stamp = _ROOT / "__pycache__" / "numba-sources.sha256"
    digest = sources_digest()
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for pattern in ("*.nbi", "*.nbc"):
            for f in _ROOT.rglob(pattern):
                f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass  # a read-only install keeps whatever cache it shipped with
