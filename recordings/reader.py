"""Reading a finished recording: messages by key with simulated and wall time, metadata, attachments.

A file whose writer was killed has no summary; :func:`open_recording` refuses it with a message
pointing at ``swarm recover``.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, NamedTuple

import msgspec
from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from bus import codec
from bus.messages import Radio, decode_body
from recordings.errors import RecordingError
from recordings.writer import kind_of, message_type


class Record(NamedTuple):
    """One recorded message: its key, ``sim_ns`` (MCAP log time), HLC wall ns, sequence and payload."""

    key: str
    sim_ns: int
    publish_ns: int
    sequence: int
    data: bytes


class Decoded(NamedTuple):
    """One recorded message, decoded (``message`` is ``None`` when the payload was malformed)."""

    key: str
    sim_ns: int
    publish_ns: int
    message: Any


def _check(path: Path) -> Path:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, not an MCAP file")
    return path


@contextmanager
def open_recording(path: Path) -> Iterator[SeekingReader]:
    """A seeking MCAP reader on ``path``; :class:`RecordingError` naming the file if it is not a finished MCAP."""
    path = _check(path)
    with open(path, "rb") as stream:
        try:
            reader = SeekingReader(stream)
            summary = reader.get_summary()
        except (McapError, OSError, ValueError, struct.error) as exc:  # struct.error: shorter than the magic
            raise RecordingError(_unreadable(path, stream, exc)) from None
        if summary is None:
            raise RecordingError(f"{path}: MCAP file has no summary section (unfinished? try `swarm recover`)")
        yield reader


def _unreadable(path: Path, stream: IO[bytes], exc: Exception) -> str:
    stream.seek(0)
    if stream.read(8) == b"\x89MCAP0\r\n":
        return f"{path}: MCAP file is not finished (writer killed?); run `swarm recover {path} -o FIXED.mcap`"
    return f"{path}: not an MCAP file ({exc})"


def records(path: Path) -> Iterator[Record]:
    """Every message of the recording in file order."""
    with open_recording(path) as reader:
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            yield Record(channel.topic, message.log_time, message.publish_time, message.sequence, message.data)


def decode(key: str, data: bytes) -> Any:
    """The message on ``key``: its :mod:`bus.messages` Struct if the kind has one, else plain JSON.

    Raises ``msgspec.DecodeError`` (a ``ValueError``) for a malformed payload.
    """
    struct = message_type(kind_of(key))
    if struct is None:
        return msgspec.json.decode(data)
    message = codec.decode(data, struct)
    if isinstance(message, Radio):
        # A radio body stays raw until decoded against the registered bodies; one nobody
        # registered in this process stays raw.
        with contextlib.suppress(msgspec.DecodeError, msgspec.ValidationError):
            message = msgspec.structs.replace(message, body=decode_body(message.body))
    return message


def messages(path: Path) -> Iterator[Decoded]:
    """Every message of the recording in file order, decoded (see :func:`decode`)."""
    for record in records(path):
        try:
            message = decode(record.key, record.data)
        except msgspec.DecodeError:
            message = None
        yield Decoded(record.key, record.sim_ns, record.publish_ns, message)


def feed(path: Path, kinds: Iterable[str], take: Callable[[Any], None]) -> None:
    """Hand ``take`` every message of the given ``kinds`` (their :mod:`bus.messages` Structs,
    radio bodies raw) in file order; messages of other kinds and malformed ones are skipped."""
    from bus import keys
    from bus.codec import decoder

    structs = {kind: message_type(kind) for kind in kinds}
    for record in records(path):
        try:
            struct = structs.get(keys.split(record.key)[1])
        except ValueError:
            continue
        if struct is None:
            continue
        try:
            take(decoder(struct).decode(record.data))
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue


def section(path: Path, make: Callable[[dict[str, bytes], str], Any], kinds: Iterable[str]) -> Any:
    """One inspect section of the recording at ``path`` on its own pass: the accumulator
    ``make(attachments, source)`` builds (``None``: the section does not apply) fed every message
    of ``kinds``, and its ``result()``."""
    from agents.scenario.canonical import SCENARIO_ATTACHMENT

    acc = make(attachments(path), f"{path}: {SCENARIO_ATTACHMENT}")
    if acc is None:
        return None
    feed(path, kinds, acc.add)
    return acc.result()


def metadata(path: Path) -> dict[str, dict[str, str]]:
    """Every metadata record by name (a later record of the same name wins)."""
    with open_recording(path) as reader:
        return {record.name: dict(record.metadata) for record in reader.iter_metadata()}


def attachments(path: Path) -> dict[str, bytes]:
    """Every attachment's bytes by name."""
    with open_recording(path) as reader:
        return {record.name: bytes(record.data) for record in reader.iter_attachments()}
