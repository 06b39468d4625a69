"""The error of the recordings package: a file that cannot be read as a recording."""

from __future__ import annotations


class RecordingError(ValueError):
    """An unreadable, truncated or not-MCAP recording; the message names the file.

    A ``ValueError``, so callers that refuse bad input in general (the ``swarm`` CLI: exit
    code 2) need not know this package.
    """
