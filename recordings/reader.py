"""Reading a finished recording: messages by key with simulated and wall time, metadata, attachments.

Every read checks what it reads, and a damaged file fails with
:class:`~recordings.errors.CorruptRecording` naming the file and the chunk, never with a wrong
answer: the footer and summary section against the footer's ``summary_crc``; every chunk record
against its chunk index entry (offset, length, times, sizes, compression: the length prefix and
header are not covered by any CRC); its decompressed records against its ``uncompressed_crc``;
the whole data section (message indexes, metadata, attachments) against the DataEnd
``data_section_crc``; the message count against the summary's statistics. A CRC of 0 means
"not computed" (MCAP spec): then decompression, record parsing and the chunk's time range are
the only checks.

Only regular files are opened: opening a FIFO for reading blocks until a writer comes, and a
device or /proc file is no recording. A file whose writer was killed has no summary; it is
refused with a message pointing at ``swarm recover``, which reads with :func:`scan` (every
top-level record in file order, resynchronising after damage), as does ``swarm inspect --check``.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import re
import stat
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, NamedTuple

import msgspec
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream
from mcap.summary import Summary

from beaconswarm.bus import codec
from beaconswarm.bus.messages import Radio, decode_body
from beaconswarm.recordings.chunked import MAGIC
from beaconswarm.recordings.errors import CorruptRecording, Damaged, RecordingError
from beaconswarm.recordings.writer import kind_of, message_type

#: Opcode and body length, in front of every record.
_PREFIX = struct.Struct("<BQ")
#: The footer record: prefix, summary start, summary offset start, summary CRC.
_FOOTER = struct.Struct("<BQQQI")
_DATA_END_SIZE = _PREFIX.size + 4
#: A chunk body's fixed fields before its compression name: start, end, uncompressed size, CRC.
_CHUNK_FIXED = 8 + 8 + 8 + 4
_COMPRESSIONS = frozenset({"", "zstd", "lz4"})
_RECORD_TYPES: dict[int, Any] = {
    Opcode.HEADER: Header, Opcode.FOOTER: Footer, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
    Opcode.MESSAGE: Message, Opcode.CHUNK: Chunk, Opcode.MESSAGE_INDEX: MessageIndex,
    Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT: Attachment, Opcode.ATTACHMENT_INDEX: AttachmentIndex,
    Opcode.STATISTICS: Statistics, Opcode.METADATA: Metadata, Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.SUMMARY_OFFSET: SummaryOffset, Opcode.DATA_END: DataEnd,
}
#: What damaged bytes raise inside the mcap package's record readers and zstandard.
_PARSE_ERRORS = (McapError, struct.error, ValueError, EOFError, OverflowError, zstandard.ZstdError)
#: ... and what a damaged chunk raises while decompressed (``lz4.frame`` raises RuntimeError).
_DECOMPRESS_ERRORS = (*_PARSE_ERRORS, RuntimeError)
#: Top-level records a reader can resynchronise on after damage (message indexes and summary
#: records only describe what is elsewhere; a chunk, metadata, attachment or the end is worth finding).
_RESYNC = re.compile(rb"[\x02\x06\x09\x0c\x0f]")
_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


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


class Top(NamedTuple):
    """A top-level record: its byte offset, opcode, body length and what the mcap package read."""

    offset: int
    opcode: int
    length: int
    record: Any

    @property
    def end(self) -> int:
        return self.offset + _PREFIX.size + self.length


class Gap(NamedTuple):
    """Bytes ``offset`` to ``end`` that hold no readable record; ``reason``: why the first failed."""

    offset: int
    end: int
    reason: str


class Tail(NamedTuple):
    """The footer (at byte ``offset``) and the summary section it points at (``None``: there is none)."""

    footer: Footer
    offset: int
    summary: Summary | None


# -- opening ---------------------------------------------------------------------------------
def regular_size(path: Path) -> int:
    """The size of ``path`` if it is a regular file of at least the magic's size.

    ``FileNotFoundError`` if it is missing, :class:`RecordingError` for anything else (a FIFO,
    directory, device, socket, or a /proc file, which reports size 0) — all without opening it.
    """
    try:
        info = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        raise FileNotFoundError(f"{path}: no such file") from None
    _require_regular(path, info)
    return info.st_size


def _require_regular(path: Path, info: os.stat_result) -> None:
    if not stat.S_ISREG(info.st_mode):
        kind = next((name for test, name in _FILE_KINDS if test(info.st_mode)), "not a regular file")
        raise RecordingError(f"{path}: is {kind}, not an MCAP file")
    if info.st_size < len(MAGIC):
        raise RecordingError(f"{path}: not an MCAP file (it reports {info.st_size} bytes: empty, "
                             "or a file like those in /proc, which are not read)")


@contextmanager
def mapped(path: Path) -> Iterator[tuple[IO[bytes], mmap.mmap]]:
    """``path`` opened and memory-mapped read-only (see :func:`regular_size` for what is refused).

    ``O_NONBLOCK`` and the ``fstat`` after opening cover a path swapped for a FIFO after the
    ``stat``: the open returns at once and the file is refused.
    """
    path = Path(path)
    regular_size(path)
    with open(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as stream:
        _require_regular(path, os.fstat(stream.fileno()))
        try:
            buf = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as exc:  # /sys and some FUSE files are "regular" but not mappable
            why = getattr(exc, "strerror", None) or exc
            raise RecordingError(f"{path}: not an MCAP file on disk (cannot be mapped: {why})") from None
        with buf:
            yield stream, buf


@contextmanager
def _opened(path: Path) -> Iterator[tuple[IO[bytes], mmap.mmap, Tail]]:
    """The mapped file and its checked tail; :class:`RecordingError` if it is not a finished MCAP."""
    path = Path(path)
    with mapped(path) as (stream, buf):
        if buf[: len(MAGIC)] != MAGIC:
            raise RecordingError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
        try:
            tail = read_tail(buf)
        except Damaged as exc:
            raise CorruptRecording(path, str(exc)) from None
        if tail is None:
            raise RecordingError(f"{path}: MCAP file is not finished (writer killed?); "
                                 f"run `swarm recover {path} -o FIXED.mcap`")
        if tail.summary is None:
            raise RecordingError(f"{path}: MCAP file has no summary section (unfinished? try `swarm recover`)")
        yield stream, buf, tail


@contextmanager
def open_recording(path: Path) -> Iterator[SeekingReader]:
    """A seeking MCAP reader on ``path`` once its footer and summary pass their CRC;
    :class:`RecordingError` naming the file if it is not a finished, intact MCAP."""
    with _opened(path) as (stream, _buf, _tail):
        stream.seek(0)
        yield SeekingReader(stream)


# -- records ---------------------------------------------------------------------------------
class _Window:
    """``buf[start:end]`` as a stream for the mcap record readers.

    Reading past ``end`` is damage: a short read would hand them a silently truncated field.
    """

    def __init__(self, buf: Any, start: int, end: int) -> None:
        self._buf, self.pos, self._end = buf, start, end

    def read(self, n: int) -> bytes:
        if self.pos + n > self._end:
            raise Damaged(f"a field of {n} bytes runs past the end of its record")
        data = self._buf[self.pos:self.pos + n]
        self.pos += n
        return data


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def crc32(buf: Any, start: int, end: int, crc: int = 0) -> int:
    """CRC32 of ``buf[start:end]`` continuing ``crc``."""
    # A memoryview: no copy of a large section; released at once so the mmap can close.
    with memoryview(buf) as whole, whole[start:end] as part:
        return zlib.crc32(part, crc)


def _check_chunk_framing(buf: Any, start: int, length: int) -> None:
    """Damaged unless the chunk body's own field lengths add up to its length prefix exactly.

    No CRC covers the length prefix: this is what catches a damaged one before it is trusted.
    """
    fixed = _CHUNK_FIXED + 4 + 8
    if length < fixed:
        raise Damaged(f"chunk length prefix {length} is shorter than a chunk's fixed fields")
    (name_length,) = struct.unpack_from("<I", buf, start + _CHUNK_FIXED)
    if name_length > 16 or fixed + name_length > length:
        raise Damaged(f"chunk compression name of {name_length} bytes (damaged header)")
    (records_length,) = struct.unpack_from("<Q", buf, start + _CHUNK_FIXED + 4 + name_length)
    if fixed + name_length + records_length != length:
        raise Damaged(f"chunk length prefix {length} disagrees with its fields "
                      f"({fixed + name_length + records_length} bytes)")


def read_record(buf: Any, pos: int, *, exact: bool = False) -> Top:
    """The top-level record at byte ``pos``, read by the mcap package.

    :class:`Damaged` if its opcode is unknown, it runs past the end of the file or it does not
    parse; a chunk must fill its length exactly, any record must with ``exact``.
    """
    if pos + _PREFIX.size > len(buf):
        raise Damaged(f"a record header is cut off by the end of the file at byte {len(buf)}")
    opcode, length = _PREFIX.unpack_from(buf, pos)
    kind = _RECORD_TYPES.get(opcode)
    if kind is None:
        raise Damaged(f"unknown record opcode 0x{opcode:02x}")
    start, end = pos + _PREFIX.size, pos + _PREFIX.size + length
    if end > len(buf):
        raise Damaged(f"{Opcode(opcode).name} record claims {length} bytes, past the end of the file "
                      f"at byte {len(buf)} (cut off?)")
    if opcode == Opcode.CHUNK:
        _check_chunk_framing(buf, start, length)
    window = _Window(buf, start, end)
    try:
        stream = ReadDataStream(window)  # type: ignore[arg-type]
        record = kind.read(stream, length) if opcode == Opcode.MESSAGE else kind.read(stream)
    except (Damaged, *_PARSE_ERRORS) as exc:
        raise Damaged(f"{Opcode(opcode).name} record does not parse ({_describe(exc)})") from None
    if exact and window.pos != end:
        raise Damaged(f"{Opcode(opcode).name} record does not fill its length")
    return Top(pos, opcode, length, record)


def unpack_chunk(chunk: Chunk) -> list[tuple[int, Schema | Channel | Message]]:
    """The schemas, channels and messages of ``chunk``, each with its offset in the decompressed records.

    Decompression and the CRC check (skipped for a CRC of 0) are the mcap package's; the walk over
    the records is here because its ``breakup_chunk`` gives no offsets (message indexes point at
    them) and skips unknown records, which in a chunk mean damage. Without a CRC, messages outside
    the chunk's time range are the only sign that a payload decompressed into nonsense.
    """
    if chunk.compression not in _COMPRESSIONS:
        raise Damaged(f"unknown compression {chunk.compression!r}")
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        items = []
        while stream.count < size:
            items.append(_inner_record(stream, size))
    except CRCValidationError as exc:
        raise Damaged(f"CRC mismatch over the decompressed records (stored 0x{exc.expected:08x}, "
                      f"computed 0x{exc.actual:08x})") from None
    except _DECOMPRESS_ERRORS as exc:
        raise Damaged(f"records do not decompress and parse ({_describe(exc)})") from None
    if not chunk.uncompressed_crc:
        _check_times(chunk, items)
    return items


def _inner_record(stream: ReadDataStream, size: int) -> tuple[int, Schema | Channel | Message]:
    offset = stream.count
    opcode, length = stream.read1(), stream.read8()
    end = offset + _PREFIX.size + length
    if end > size:
        raise Damaged(f"a record at decompressed byte {offset} runs past the chunk's end")
    if opcode == Opcode.MESSAGE:
        record: Any = Message.read(stream, length)
    elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
        record = _RECORD_TYPES[opcode].read(stream)
    else:
        raise Damaged(f"a record of opcode 0x{opcode:02x} at decompressed byte {offset}, not allowed in a chunk")
    if stream.count > end:
        raise Damaged(f"the record at decompressed byte {offset} overruns its length")
    stream.read(end - stream.count)  # padding the mcap readers leave (fields newer than them)
    return offset, record


def _check_times(chunk: Chunk, items: list[tuple[int, Any]]) -> None:
    low, high = chunk.message_start_time, chunk.message_end_time
    for offset, record in items:
        if isinstance(record, Message) and not low <= record.log_time <= high:
            raise Damaged(f"a message at decompressed byte {offset} has log time {record.log_time}, outside "
                          f"the chunk's {low}..{high} (no CRC to check: damaged payload)")


def check_against_index(top: Top, index: ChunkIndex) -> None:
    """Damaged unless the chunk record ``top`` is the one ``index`` (CRC-checked) describes."""
    chunk = top.record
    pairs = {"record length": (top.end - top.offset, index.chunk_length),
             "start time": (chunk.message_start_time, index.message_start_time),
             "end time": (chunk.message_end_time, index.message_end_time),
             "compression": (chunk.compression, index.compression),
             "compressed size": (len(chunk.data), index.compressed_size),
             "uncompressed size": (chunk.uncompressed_size, index.uncompressed_size)}
    wrong = [f"{name} {got!r}, index {want!r}" for name, (got, want) in pairs.items() if got != want]
    if wrong:
        raise Damaged("header disagrees with the chunk index: " + "; ".join(wrong))


def attachment_damage(buf: Any, top: Top) -> str | None:
    """Why the attachment record ``top`` fails its own CRC (``None``: it passes or has none)."""
    (stored,) = struct.unpack_from("<I", buf, top.end - 4)
    actual = crc32(buf, top.offset + _PREFIX.size, top.end - 4) if stored else 0
    return f"attachment CRC mismatch (stored 0x{stored:08x}, computed 0x{actual:08x})" if actual != stored else None


# -- the tail: footer and summary --------------------------------------------------------------
def read_tail(buf: Any) -> Tail | None:
    """The footer and summary, checked against the footer's summary CRC (0: not computed).

    ``None`` if the file does not end in a footer and the magic (an unfinished file);
    :class:`Damaged` if the footer, the summary's CRC or a summary record is damaged.
    """
    size = len(buf)
    pos = size - len(MAGIC) - _FOOTER.size
    if pos < len(MAGIC) or buf[size - len(MAGIC):] != MAGIC:
        return None
    opcode, length, start, offsets_start, crc = _FOOTER.unpack_from(buf, pos)
    if opcode != Opcode.FOOTER or length != _FOOTER.size - _PREFIX.size:
        raise Damaged(f"the footer at byte {pos} is damaged (opcode 0x{opcode:02x}, length {length})")
    first = start or pos
    if not len(MAGIC) < first <= pos or not (offsets_start == 0 or first <= offsets_start <= pos):
        raise Damaged(f"the footer at byte {pos} puts the summary at byte {start}, outside the file")
    computed = crc32(buf, first, pos + _FOOTER.size - 4) if crc else 0
    if computed != crc:
        raise Damaged(f"summary section (bytes {first}-{pos + _FOOTER.size}) CRC mismatch "
                      f"(stored 0x{crc:08x}, computed 0x{computed:08x})")
    footer = Footer(summary_start=start, summary_offset_start=offsets_start, summary_crc=crc)
    return Tail(footer, pos, _summary(buf, start, pos) if start else None)


def _summary(buf: Any, start: int, end: int) -> Summary:
    summary = Summary()
    groups: dict[type, Callable[[Any], None]] = {
        Schema: lambda r: summary.schemas.__setitem__(r.id, r),
        Channel: lambda r: summary.channels.__setitem__(r.id, r),
        Statistics: lambda r: setattr(summary, "statistics", r),
        ChunkIndex: summary.chunk_indexes.append,
        AttachmentIndex: summary.attachment_indexes.append,
        MetadataIndex: summary.metadata_indexes.append,
    }
    pos = start
    while pos < end:
        try:
            top = read_record(buf, pos)
        except Damaged as exc:
            raise Damaged(f"summary section: the record at byte {pos}: {exc}") from None
        groups.get(type(top.record), lambda _r: None)(top.record)
        pos = top.end
    if pos != end:
        raise Damaged(f"summary section: its last record overruns the footer at byte {end}")
    return summary


def chunk_order(summary: Summary | None) -> list[ChunkIndex]:
    """The chunk index entries in file order: entry ``k`` describes chunk ``k`` (how chunks are named)."""
    return sorted(summary.chunk_indexes, key=lambda index: index.chunk_start_offset) if summary else []


# -- scanning (recover, check) -------------------------------------------------------------
def scan(buf: Any) -> Iterator[Top | Gap]:
    """Every top-level record after the magic, in file order, up to and including the footer.

    Bytes that do not read as a record become a :class:`Gap` reaching the next plausible chunk,
    metadata, attachment, DataEnd or footer record (or the end of the file), where reading resumes.
    """
    pos = len(MAGIC)
    while pos < len(buf):
        try:
            top = read_record(buf, pos)
        except Damaged as exc:
            resume = _resync(buf, pos + 1)
            yield Gap(pos, resume, str(exc))
            pos = resume
            continue
        yield top
        if top.opcode == Opcode.FOOTER:
            return
        pos = top.end


def _resync(buf: Any, start: int) -> int:
    """The offset of the next plausible record from ``start``; the file's size if there is none."""
    for match in _RESYNC.finditer(buf, start):
        if _plausible(buf, match.start()):
            return match.start()
    return len(buf)


def _plausible(buf: Any, pos: int) -> bool:
    # Exact lengths and fixed sizes: random bytes almost never pass, a real record always does.
    try:
        top = read_record(buf, pos, exact=True)
    except Damaged:
        return False
    if top.opcode == Opcode.DATA_END:
        return top.length == _DATA_END_SIZE - _PREFIX.size
    if top.opcode == Opcode.FOOTER:
        return top.length == _FOOTER.size - _PREFIX.size and top.end + len(MAGIC) == len(buf)
    if top.opcode == Opcode.CHUNK:
        return top.record.compression in _COMPRESSIONS and top.record.message_start_time <= top.record.message_end_time
    return True


# -- reading a finished file ---------------------------------------------------------------------
def _data_end(path: Path, buf: Any, tail: Tail) -> tuple[int, int]:
    """Offset of the DataEnd record (just before the summary) and its data section CRC."""
    pos = tail.footer.summary_start - _DATA_END_SIZE
    try:
        if pos < len(MAGIC):
            raise Damaged("the summary starts too early")
        top = read_record(buf, pos)
        if top.opcode != Opcode.DATA_END or top.end != tail.footer.summary_start:
            raise Damaged(f"a {Opcode(top.opcode).name} record instead")
    except Damaged as exc:
        raise CorruptRecording(path, f"no DataEnd record before the summary at byte "
                                     f"{tail.footer.summary_start} ({exc})") from None
    return pos, top.record.data_section_crc


def _verified_chunks(path: Path, buf: Any, tail: Tail) -> Iterator[tuple[int, int, list[tuple[int, Any]]]]:
    """``(k, offset, records)`` of every chunk as the summary indexes it, each checked, then the
    data section CRC (computed on the way: one pass over the file)."""
    data_end, stored = _data_end(path, buf, tail)
    crc = done = 0
    for k, index in enumerate(chunk_order(tail.summary)):
        start, stop = index.chunk_start_offset, index.chunk_start_offset + index.chunk_length
        try:
            if not done <= start < stop <= data_end:
                raise Damaged(f"the chunk index puts it at bytes {start}-{stop}, outside the data section "
                              "or over the chunk before")
            top = read_record(buf, start)
            if top.opcode != Opcode.CHUNK:
                raise Damaged(f"a {Opcode(top.opcode).name} record where the index has a chunk")
            check_against_index(top, index)
            items = unpack_chunk(top.record)
        except Damaged as exc:
            raise CorruptRecording(path, str(exc), chunk=k, offset=start) from None
        crc, done = crc32(buf, done, stop, crc), stop
        yield k, start, items
    crc = crc32(buf, done, data_end, crc)
    if stored and crc != stored:
        raise CorruptRecording(path, f"data section CRC mismatch (stored 0x{stored:08x}, computed 0x{crc:08x}): "
                                     "every chunk checks out, so a message index, metadata or attachment "
                                     "record is damaged")


def _messages(path: Path, buf: Any, tail: Tail) -> Iterator[tuple[int | None, int, Message]]:
    """``(chunk k, its offset, message)`` of every message: from the indexed chunks or, in a file
    without chunks (valid MCAP, though not what the recorder writes), from the top level."""
    if tail.summary is not None and not tail.summary.chunk_indexes:
        for item in scan(buf):
            if isinstance(item, Gap):
                raise CorruptRecording(path, f"bytes {item.offset}-{item.end} are unreadable ({item.reason})")
            if item.opcode == Opcode.DATA_END:
                return
            if item.opcode == Opcode.MESSAGE:
                yield None, item.offset, item.record
        return
    for k, offset, items in _verified_chunks(path, buf, tail):
        for _, record in items:
            if type(record) is Message:
                yield k, offset, record


def records(path: Path) -> Iterator[Record]:
    """Every message of the recording in file order (checked as the module docstring says)."""
    path = Path(path)
    with _opened(path) as (_stream, buf, tail):
        channels = tail.summary.channels  # type: ignore[union-attr]
        count = 0
        for k, offset, message in _messages(path, buf, tail):
            channel = channels.get(message.channel_id)
            if channel is None:
                raise CorruptRecording(path, f"a message on channel {message.channel_id}, which the summary "
                                             "does not list", chunk=k, offset=offset)
            count += 1
            yield Record(channel.topic, message.log_time, message.publish_time, message.sequence, message.data)
        statistics = tail.summary.statistics  # type: ignore[union-attr]
        if statistics is not None and statistics.message_count != count:
            raise CorruptRecording(path, f"the summary counts {statistics.message_count} messages, "
                                         f"the file holds {count}")


def _indexed(path: Path, buf: Any, entries: Iterable[Any], opcode: Opcode, what: str) -> Iterator[Any]:
    """The records the summary's metadata or attachment ``entries`` point at, each checked."""
    for entry in entries:
        try:
            top = read_record(buf, entry.offset)
            if top.opcode != opcode or top.end - top.offset != entry.length:
                raise Damaged(f"no {what} record of {entry.length} bytes there")
            problem = attachment_damage(buf, top) if opcode == Opcode.ATTACHMENT else None
            if problem:
                raise Damaged(problem)
        except Damaged as exc:
            raise CorruptRecording(path, f"{what} {entry.name!r} at byte {entry.offset}: {exc}") from None
        yield top.record


def metadata(path: Path) -> dict[str, dict[str, str]]:
    """Every metadata record by name (a later record of the same name wins)."""
    with _opened(path) as (_stream, buf, tail):
        entries = tail.summary.metadata_indexes  # type: ignore[union-attr]
        return {r.name: dict(r.metadata) for r in _indexed(Path(path), buf, entries, Opcode.METADATA, "metadata")}


def attachments(path: Path) -> dict[str, bytes]:
    """Every attachment's bytes by name."""
    with _opened(path) as (_stream, buf, tail):
        entries = tail.summary.attachment_indexes  # type: ignore[union-attr]
        return {r.name: bytes(r.data) for r in _indexed(Path(path), buf, entries, Opcode.ATTACHMENT, "attachment")}


# -- decoding ------------------------------------------------------------------------------------
def decode(key: str, data: bytes) -> Any:
    """The message on ``key``: its :mod:`bus.messages` Struct if the kind has one, else plain JSON.

    Raises ``msgspec.DecodeError`` (a ``ValueError``) for a malformed payload.
    """
    struct_ = message_type(kind_of(key))
    if struct_ is None:
        return msgspec.json.decode(data)
    message = codec.decode(data, struct_)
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
    from beaconswarm.bus import keys
    from beaconswarm.bus.codec import decoder

    structs = {kind: message_type(kind) for kind in kinds}
    for record in records(path):
        try:
            struct_ = structs.get(keys.split(record.key)[1])
        except ValueError:
            continue
        if struct_ is None:
            continue
        try:
            take(decoder(struct_).decode(record.data))
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue


def section(path: Path, make: Callable[[dict[str, bytes], str], Any], kinds: Iterable[str]) -> Any:
    """One inspect section of the recording at ``path`` on its own pass: the accumulator
    ``make(attachments, source)`` builds (``None``: the section does not apply) fed every message
    of ``kinds``, and its ``result()``."""
    from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT

    acc = make(attachments(path), f"{path}: {SCENARIO_ATTACHMENT}")
    if acc is None:
        return None
    feed(path, kinds, acc.add)
    return acc.result()
