"""``swarm recover BROKEN.mcap -o FIXED.mcap``: every intact chunk of a killed or damaged file.

A writer killed mid-run leaves no summary or footer, so the reader refuses the file; a flipped
byte damages one chunk. Recovery reads record by record (:func:`recordings.reader.scan`): a chunk
that fails its CRC or does not decompress is dropped and skipped by its (checked) length prefix;
bytes that do not read as a record — a damaged length prefix or header, the cut-off tail — are
skipped up to the next plausible record. Schemas, channels, messages (with their original times
and sequence numbers), metadata and attachments of everything else are copied, chunk by chunk,
into a new indexed file. A message whose channel was defined only in a dropped chunk keeps its
channel when the file's summary is intact (it repeats every channel), else it is counted as
orphaned.

Chunks are numbered from 0 in file order, as the summary's chunk index lists them (as found
when there is no intact summary), the same numbers ``swarm inspect`` and ``--check`` use.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.summary import Summary

from beaconswarm.recordings import reader
from beaconswarm.recordings.errors import Damaged, RecordingError
from beaconswarm.recordings.reader import Gap, Top
from beaconswarm.recordings.writer import RecordingWriter


class _Copy:
    """Copies records into a :class:`RecordingWriter`, mapping the old channel ids to new channels."""

    def __init__(self, writer: RecordingWriter, summary: Summary | None) -> None:
        self.writer = writer
        self.schemas: dict[int, Schema] = dict(summary.schemas) if summary else {}
        # The summary's channels stand in for those defined in a dropped chunk.
        self.spare: dict[int, Channel] = dict(summary.channels) if summary else {}
        self.topics: dict[int, str] = {}
        self.messages = 0
        self.orphaned = 0

    def add(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self._register(record)
        elif isinstance(record, Message):
            self._message(record)
        elif isinstance(record, Metadata):
            self.writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            self.writer.add_attachment(record.name, bytes(record.data), record.media_type,
                                       log_time=record.log_time, create_time=record.create_time)

    def _register(self, channel: Channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        self.writer.channel(channel.topic, schema=(schema.name, schema.data) if schema else None)
        self.topics[channel.id] = channel.topic
        return channel.topic

    def _message(self, message: Message) -> None:
        topic = self.topics.get(message.channel_id)
        if topic is None:
            spare = self.spare.get(message.channel_id)
            if spare is None:
                self.orphaned += 1
                return
            topic = self._register(spare)
        self.writer.add(topic, message.log_time, message.publish_time, message.data, sequence=message.sequence)
        self.messages += 1


class _Salvage:
    """Takes the records of :func:`recordings.reader.scan` in order, copying what is intact."""

    def __init__(self, buf: Any, copy: _Copy, summary: Summary | None) -> None:
        self.buf, self.copy = buf, copy
        order = reader.chunk_order(summary)
        self.numbers = {index.chunk_start_offset: k for k, index in enumerate(order)}
        self.indexes = {index.chunk_start_offset: index for index in order}
        self.next_number = 0
        self.chunks = 0
        self.dropped: list[dict[str, Any]] = []
        self.notes: list[str] = []
        self.finished = False
        self.error = ""

    def take(self, item: Top | Gap) -> bool:
        """Handle one scanned item; ``True`` once the data section is over (DataEnd or footer)."""
        if isinstance(item, Gap):
            self._gap(item)
        elif item.opcode == Opcode.CHUNK:
            self._chunk(item)
        elif item.opcode in (Opcode.DATA_END, Opcode.FOOTER):
            self.finished = True
        elif item.opcode == Opcode.ATTACHMENT and (problem := reader.attachment_damage(self.buf, item)):
            self.dropped.append({"chunk": None, "offset": item.offset, "reason": f"attachment: {problem}"})
        else:
            self.copy.add(item.record)  # metadata, attachments; indexes are rebuilt by the writer
        return self.finished

    def _number(self, offset: int) -> int:
        k = self.numbers.get(offset, self.next_number)
        self.next_number = k + 1
        return k

    def _chunk(self, top: Top) -> None:
        k = self._number(top.offset)
        try:
            items = reader.unpack_chunk(top.record)
        except Damaged as exc:
            self.dropped.append({"chunk": k, "offset": top.offset, "reason": str(exc)})
            return
        self._compare(k, top)
        for _offset, record in items:
            self.copy.add(record)
        self.chunks += 1

    def _compare(self, k: int, top: Top) -> None:
        """Note a header that disagrees with the chunk index: no CRC covers it, the records are fine."""
        index = self.indexes.get(top.offset)
        if index is None:
            return
        try:
            reader.check_against_index(top, index)
        except Damaged as exc:
            self.notes.append(f"chunk {k} at byte {top.offset}: {exc} (kept: its records check out)")

    def _gap(self, gap: Gap) -> None:
        if gap.end == len(self.buf):
            # Nothing readable up to the end: the tail a killed writer left. (A file with an intact
            # summary cannot end in a gap: its footer is a record to resume on.)
            self.error = gap.reason
            return
        hit = [(offset, k) for offset, k in sorted(self.numbers.items()) if gap.offset <= offset < gap.end]
        if not self.numbers and self.buf[gap.offset] == Opcode.CHUNK:
            hit = [(gap.offset, self.next_number)]  # no index: a gap starting on a chunk opcode is that chunk
        for offset, k in hit:
            self.dropped.append({"chunk": k, "offset": offset, "reason": gap.reason})
            self.next_number = k + 1
        if not hit:
            self.dropped.append({"chunk": None, "offset": gap.offset, "end": gap.end, "reason": gap.reason})


def _summary_of(buf: Any) -> tuple[Summary | None, str]:
    """The file's summary if its CRC checks out, and a note on why there is none."""
    try:
        tail = reader.read_tail(buf)
    except Damaged as exc:
        return None, f"summary not used: {exc}"
    return (tail.summary if tail else None), ""  # no tail: cut off, which `truncated` says


def recover(broken: Path, fixed: Path) -> dict[str, Any]:
    """Rewrite every intact record of ``broken`` into the new file ``fixed``.

    Returns ``{"messages", "chunks", "truncated", "error", "dropped", "orphaned", "notes"}``:
    messages and chunks recovered, whether the data section ended before its DataEnd record,
    what cut it off, the chunks (``chunk``: number, ``offset``: byte, ``reason``) and other
    regions dropped, messages lost with their channel's definition, and other findings (why the
    summary was not used, a chunk header that disagreed with the index).
    """
    broken, fixed = Path(broken), Path(fixed)
    reader.regular_size(broken)  # a FIFO or device is refused before anything is opened or created
    if fixed.exists() or fixed.resolve() == broken.resolve():
        raise FileExistsError(f"{fixed}: output file exists, will not overwrite it")
    with reader.mapped(broken) as (_stream, buf):
        if buf[: len(reader.MAGIC)] != reader.MAGIC:
            raise RecordingError(f"{broken}: not an MCAP file (it does not start with the MCAP magic)")
        summary, note = _summary_of(buf)
        with RecordingWriter(fixed) as writer:
            copy = _Copy(writer, summary)
            salvage = _Salvage(buf, copy, summary)
            for item in reader.scan(buf):
                if salvage.take(item):
                    break
            result = {"messages": copy.messages, "chunks": salvage.chunks, "truncated": not salvage.finished,
                      "error": salvage.error, "dropped": salvage.dropped, "orphaned": copy.orphaned,
                      "notes": ([note] if note else []) + salvage.notes}
            writer.add_metadata("recovered", _metadata(broken, result))
    return result


def _metadata(broken: Path, result: dict[str, Any]) -> dict[str, str]:
    dropped = ",".join(f"{d['chunk'] if d['chunk'] is not None else '-'}@{d['offset']}" for d in result["dropped"])
    plain = {k: str(v) for k, v in result.items() if k not in ("dropped", "notes")}
    return {"source": broken.name, **plain, "dropped": dropped, "notes": "; ".join(result["notes"])}
