"""A lean chunked MCAP writer: the file layout of ``mcap.writer.Writer`` with a fast message path.

``mcap.writer.Writer.add_message`` builds a dataclass and writes five fields one call at a time
(about 20 µs a message here: the recorder could not keep up with a bare subscriber). This
writer packs each message record with one ``struct.pack`` into the open chunk and keeps the
message index as a flat ``array``; everything else — schemas, channels, chunks, indexes,
metadata, attachments, statistics, summary offsets, footer — is written with the ``mcap``
package's own record classes, in the same order as its ``Writer`` (readable by any MCAP reader,
checked against ``mcap.reader`` in the tests). Every CRC the format has is written: each chunk's
(over its uncompressed records), the data section's (in DataEnd) and the summary's (in the footer).
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import IO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
#: opcode, record length, channel id, sequence, log time, publish time (then the payload).
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 2 + 4 + 8 + 8
#: opcode, record length, channel id, byte length of the (log time, offset) pairs.
_MESSAGE_INDEX = struct.Struct("<BQHI")
_FOOTER_PREFIX = struct.Struct("<BQQQ")
_LITTLE = sys.byteorder == "little"


class ChunkedWriter:
    """Writes an MCAP file with zstd chunks of about ``chunk_size`` uncompressed bytes."""

    def __init__(self, stream: IO[bytes], *, chunk_size: int = 1 << 20, library: str = "") -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=3)
        self._chunk = bytearray()
        self._index: dict[int, array] = {}
        self._chunk_start = self._chunk_end = 0
        self._chunk_messages = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self.message_count = 0
        self._start_time = self._end_time = 0
        self._offset = 0
        #: CRC32 of everything written so far: the DataEnd record's data section CRC.
        self._data_crc = 0
        self._write(MAGIC)
        self._write_record(Header(profile="", library=library))

    # -- output ------------------------------------------------------------------------------
    def _write(self, data: bytes | bytearray) -> None:
        self._stream.write(data)
        self._offset += len(data)
        # Cheap: compressed bytes, a fraction of what each chunk's CRC already hashes uncompressed.
        self._data_crc = zlib.crc32(data, self._data_crc)

    def _write_record(self, record: object) -> int:
        """Write one record outside any chunk; returns its offset."""
        builder = RecordBuilder()
        record.write(builder)  # type: ignore[attr-defined]
        offset = self._offset
        self._write(builder.end())
        return offset

    def _chunk_record(self, record: object) -> None:
        builder = RecordBuilder()
        record.write(builder)  # type: ignore[attr-defined]
        self._chunk += builder.end()

    # -- data section ------------------------------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._chunk_record(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata={})
        self._channels.append(channel)
        self._channel_counts[channel.id] = 0
        self._index[channel.id] = array("Q")
        self._chunk_record(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        chunk = self._chunk
        if self._chunk_messages:
            if log_time < self._chunk_start:
                self._chunk_start = log_time
            elif log_time > self._chunk_end:
                self._chunk_end = log_time
        else:
            self._chunk_start = self._chunk_end = log_time
        index = self._index[channel_id]
        index.append(log_time)
        index.append(len(chunk))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time, publish_time)
        chunk += data
        self._chunk_messages += 1
        self._channel_counts[channel_id] += 1
        if len(chunk) > self._chunk_size:
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes (nothing if it is empty)."""
        if not self._chunk_messages:
            return
        raw = bytes(self._chunk)
        if self.message_count == 0:
            self._start_time, self._end_time = self._chunk_start, self._chunk_end
        else:
            self._start_time = min(self._start_time, self._chunk_start)
            self._end_time = max(self._end_time, self._chunk_end)
        self.message_count += self._chunk_messages
        compressed = self._zstd.compress(raw)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=self._chunk_start,
                      message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(raw),
                      uncompressed_size=len(raw))
        chunk_offset = self._write_record(chunk)
        chunk_length = self._offset - chunk_offset
        index_start = self._offset
        offsets: dict[int, int] = {}
        indexes = bytearray()
        for channel_id, pairs in self._index.items():
            if not pairs:
                continue
            if not _LITTLE:
                pairs.byteswap()
            body = pairs.tobytes()
            offsets[channel_id] = index_start + len(indexes)
            indexes += _MESSAGE_INDEX.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body))
            indexes += body
            self._index[channel_id] = array("Q")
        self._write(indexes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=len(indexes), compression="zstd", compressed_size=len(compressed),
            uncompressed_size=len(raw)))
        self._chunk = bytearray()
        self._chunk_messages = 0

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._write_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._offset - offset, name=name))

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        offset = self._write_record(Attachment(create_time=create_time, log_time=log_time, name=name,
                                               media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=self._offset - offset, create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))

    # -- summary -----------------------------------------------------------------------------
    def finish(self) -> None:
        """Write the last chunk, the summary section (repeated schemas and channels, statistics,
        chunk/attachment/metadata indexes, summary offsets) and the footer."""
        self.flush_chunk()
        self._write_record(DataEnd(data_section_crc=self._data_crc))
        summary_start = self._offset
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        statistics = Statistics(
            message_count=self.message_count, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes), message_start_time=self._start_time,
            message_end_time=self._end_time, channel_message_counts=dict(self._channel_counts))
        groups: list[tuple[Opcode, list]] = [
            (Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels), (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes), (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        for opcode, records in groups:
            start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=builder.count - start))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(_FOOTER_PREFIX.pack(Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
                         zlib.crc32(summary))
        self._write(summary)
        self._write_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                  summary_crc=crc))
        self._write(MAGIC)
