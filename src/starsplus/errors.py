"""The one exception type users see.

Every error meant for a user is a :class:`StarsError` whose message names the file, row,
column or configuration key at fault and what was expected. The CLI prints the message on
one line and exits with status 2; nothing else should reach the user as a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class StarsError(Exception):
    """A user-facing error: bad input file, bad configuration, impossible request."""

    def __init__(self, message: str, *, source: str | None = None) -> None:
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``choices`` to a misspelt ``name``, else ``""``."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
