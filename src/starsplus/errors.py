"""The one exception type users see.

Every error meant for a user is a :class:`StarsError` whose message names the file, row,
column or configuration key at fault and what was expected. The CLI prints the message on
one line and exits with status 2; nothing else should reach the user as a traceback.
"""

from __future__ import annotations


class StarsError(Exception):
    """A user-facing error: bad input file, bad configuration, impossible request."""

    def __init__(self, message: str, *, source: str | None = None) -> None:
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)
