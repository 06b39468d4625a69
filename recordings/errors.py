"""The errors of the recordings package: a file that cannot be read as a recording."""

from __future__ import annotations

from pathlib import Path


class RecordingError(ValueError):
    """An unreadable, truncated or not-MCAP recording; the message names the file.

    A ``ValueError``, so callers that refuse bad input in general (the ``swarm`` CLI: exit
    code 2) need not know this package.
    """


class CorruptRecording(RecordingError):
    """A recording whose bytes fail an integrity check (a CRC, a length, an index entry).

    ``chunk`` is the damaged chunk's number (0-based, in file order) and ``offset`` its byte
    offset in the file; ``chunk`` is ``None`` when the damage is outside any chunk (``offset``
    too when the message names its place itself: summary, footer).
    """

    def __init__(self, path: Path | str, reason: str, *, chunk: int | None = None, offset: int | None = None) -> None:
        self.path, self.reason, self.chunk, self.offset = Path(path), reason, chunk, offset
        place = (f"chunk {chunk} at byte {offset}: " if chunk is not None
                 else f"byte {offset}: " if offset is not None else "")
        super().__init__(f"{path}: corrupt recording: {place}{reason} "
                         f"(`swarm inspect --check {path}` lists every problem; "
                         f"`swarm recover {path} -o FIXED.mcap` keeps the intact chunks)")


class Damaged(Exception):
    """Internal: a record that fails a check; the reader turns it into a :class:`CorruptRecording`
    naming the file and the place (a bare ``Damaged`` does not know either)."""
