"""``swarm recover BROKEN.mcap -o FIXED.mcap``: every complete chunk of a killed writer's file.

A writer killed mid-run leaves no summary or footer, so a seeking reader cannot open the file;
a streaming reader still reads it front to back. Schemas, channels, messages (with their
original times and sequence numbers), metadata and attachments are copied, chunk by chunk,
into a new indexed file; reading stops at the first record that is cut off or fails its CRC.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import zstandard
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from recordings.errors import RecordingError
from recordings.writer import RecordingWriter

#: What a cut-off or corrupted record raises while it is read or unpacked.
_DAMAGE = (McapError, struct.error, zstandard.ZstdError, ValueError, EOFError)


class _Copy:
    """Copies records into a :class:`RecordingWriter`, mapping the old ids to new channels."""

    def __init__(self, writer: RecordingWriter) -> None:
        self.writer = writer
        self.schemas: dict[int, Schema] = {}
        self.topics: dict[int, str] = {}
        self.messages = 0

    def add(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.topics[record.id] = record.topic
            schema = self.schemas.get(record.schema_id)
            self.writer.channel(record.topic, schema=(schema.name, schema.data) if schema else None)
        elif isinstance(record, Message):
            topic = self.topics.get(record.channel_id)
            if topic is not None:
                self.writer.add(topic, record.log_time, record.publish_time, record.data, sequence=record.sequence)
                self.messages += 1
        elif isinstance(record, Metadata):
            self.writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            self.writer.add_attachment(record.name, bytes(record.data), record.media_type,
                                       log_time=record.log_time, create_time=record.create_time)


def recover(broken: Path, fixed: Path) -> dict[str, Any]:
    """Rewrite what ``broken`` holds up to its first damaged record into the new file ``fixed``.

    Returns ``{"messages", "chunks", "truncated", "error"}``: messages and complete chunks
    recovered, whether the file ended before its footer, and what stopped the reading.
    """
    broken, fixed = Path(broken), Path(fixed)
    if not broken.is_file():
        raise FileNotFoundError(f"{broken}: no such file")
    if fixed.exists() or fixed.resolve() == broken.resolve():
        raise FileExistsError(f"{fixed}: output file exists, will not overwrite it")
    with open(broken, "rb") as stream:
        records = StreamReader(stream, emit_chunks=True, validate_crcs=True).records
        try:
            first = next(records)
        except (InvalidMagic, *_DAMAGE) as exc:
            raise RecordingError(f"{broken}: not an MCAP file ({exc})") from None
        chunks = 0
        finished = False
        error = ""
        with RecordingWriter(fixed) as writer:
            copy = _Copy(writer)
            copy.add(first)
            try:
                for record in records:
                    if isinstance(record, Chunk):
                        inner = breakup_chunk(record, validate_crc=True)
                        for item in inner:
                            copy.add(item)
                        chunks += 1
                    elif isinstance(record, (DataEnd, Footer)):
                        finished = True
                        break
                    else:
                        copy.add(record)
            except _DAMAGE as exc:
                error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            result = {"messages": copy.messages, "chunks": chunks, "truncated": not finished, "error": error}
            writer.add_metadata("recovered", {"source": broken.name, **{k: str(v) for k, v in result.items()}})
    return result
