"""Writing a run's MCAP file: one channel per key, one ``jsonschema`` schema per message kind.

:class:`RecordingWriter` is the only place that lays out a beaconswarm recording; the recorder
process and ``swarm recover`` both write through it, tests write synthetic recordings with it.
The file layout is written by :class:`~recordings.chunked.ChunkedWriter`. Chunks are
zstd-compressed (~1 MiB uncompressed); every finished chunk goes straight to the
operating system (no user-space buffer), so a writer killed mid-run leaves every complete chunk
on disk for :mod:`recordings.recover`.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

from beaconswarm.bus import keys, messages
from beaconswarm.bus.codec import json_schema
from beaconswarm.recordings.chunked import ChunkedWriter

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
CHUNK_SIZE = 1 << 20

#: Schema of a key whose kind has no message type (or is outside the key space).
GENERIC_SCHEMA = json.dumps({"type": "object"}).encode()


def message_type(kind: str | None) -> type | None:
    """The Struct of a key kind from :func:`bus.messages.message_type`, or ``None`` if unknown."""
    if kind is None:
        return None
    try:
        return messages.message_type(kind)
    except ValueError:
        return None


def kind_of(key: str) -> str | None:
    """The kind of a full key (``swarm/<run>/<kind>/...``), ``None`` outside the key space."""
    try:
        return keys.split(key)[1]
    except ValueError:
        return None


def schema_for(kind: str | None) -> tuple[str, bytes]:
    """``(name, jsonschema bytes)`` of the channel schema for messages of ``kind``."""
    struct = message_type(kind)
    if struct is None:
        return (kind or "message", GENERIC_SCHEMA)
    return (struct.__name__, json_schema(struct))


class _Unbuffered:
    """A write-through binary file (the MCAP writer wraps raw files in a buffer; this is not one).

    The MCAP writer only writes when it finishes a chunk or adds metadata/attachments, so there
    is nothing to gain from buffering, and a buffer would keep finished chunks from a killed file.
    """

    def __init__(self, path: Path) -> None:
        self._file = io.FileIO(path, "xb")
        self._position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = self._file.write(view)
            view = view[written:]
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        pass

    def sync(self) -> None:
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


class RecordingWriter:
    """An MCAP recording being written: ``add`` messages by key, then ``close``.

    Channels and schemas are registered on first use; ``sequence`` counts the messages of each
    channel from 1 in the order they were added. The file must not exist yet.
    """

    def __init__(self, path: Path, *, chunk_size: int = CHUNK_SIZE, library: str = "beaconswarm") -> None:
        self.path = Path(path)
        try:
            self._stream = _Unbuffered(self.path)
        except FileExistsError:
            raise FileExistsError(f"{self.path}: file exists, will not overwrite it") from None
        self._writer = ChunkedWriter(self._stream, chunk_size=chunk_size, library=library)  # type: ignore[arg-type]
        self._schemas: dict[str | None, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._closed = False

    def channel(self, key: str, kind: str | None = None, schema: tuple[str, bytes] | None = None) -> int:
        """The channel id of ``key``, registering it (and its kind's schema) the first time."""
        channel_id = self._channels.get(key)
        if channel_id is None:
            if kind is None:
                kind = kind_of(key)
            schema_id = self._schemas.get(kind)
            if schema_id is None:
                name, data = schema if schema is not None else schema_for(kind)
                schema_id = self._writer.register_schema(name=name, encoding=SCHEMA_ENCODING, data=data)
                self._schemas[kind] = schema_id
            channel_id = self._writer.register_channel(
                topic=key, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
            )
            self._channels[key] = channel_id
            self.counts[key] = 0
        return channel_id

    def add(self, key: str, log_time: int, publish_time: int, data: bytes, sequence: int | None = None) -> None:
        """Append one message of ``key`` (``log_time`` = simulated ns, ``publish_time`` = wall ns).

        ``sequence`` defaults to the channel's running count (``swarm recover`` keeps the original).
        """
        channel_id = self._channels.get(key) or self.channel(key)
        count = self.counts[key] + 1
        self.counts[key] = count
        self._writer.add_message(channel_id, log_time, data, publish_time, count if sequence is None else sequence)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream",
                       log_time: int = 0, create_time: int = 0) -> None:
        self._writer.add_attachment(
            create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data
        )

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def flush(self) -> None:
        """Write the open chunk now (a smaller chunk; used before a risky moment, and by tests)."""
        self._writer.flush_chunk()

    def close(self) -> None:
        """Write the indexes and summary and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._stream.sync()
        finally:
            self._stream.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
