"""``swarm inspect FILE --check``: the doctor. It reads every byte of a recording and lists every
problem (naming chunk k and its byte offset), where the summary (through
:mod:`recordings.reader`) stops at the first: every record's framing, every CRC, each chunk
against its index, message indexes against what each chunk holds, the per-channel, metadata and
attachment counts, and the recorder's own ``complete`` flag.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, NamedTuple

from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Message

from beaconswarm.recordings import reader
from beaconswarm.recordings.errors import Damaged
from beaconswarm.recordings.reader import Gap, Top


class Problem(NamedTuple):
    """One thing wrong with a recording: in chunk ``chunk`` (its number) or at byte ``offset``."""

    chunk: int | None
    offset: int | None
    what: str

    def __str__(self) -> str:
        if self.chunk is not None:
            return f"chunk {self.chunk} at byte {self.offset}: {self.what}"
        return f"byte {self.offset}: {self.what}" if self.offset is not None else self.what


class _Open(NamedTuple):
    """The chunk whose message indexes are being read: its number, offset, messages by channel."""

    k: int
    offset: int
    entries: dict[int, list[tuple[int, int]]]
    indexes: dict[int, int]  # channel -> offset of its message index record


class _Doctor:
    """Reads a mapped recording record by record (:func:`recordings.reader.scan`), noting every problem."""

    def __init__(self, buf: Any) -> None:
        self.buf = buf
        self.problems: list[Problem] = []
        self.notes: list[str] = []
        self.tail: reader.Tail | None = None
        self.order: list[ChunkIndex] = []
        self.numbers: dict[int, int] = {}
        self.found: dict[int, int] = {}  # chunk offset -> number
        self.bad_chunks: set[int] = set()
        self.open: _Open | None = None
        self.channels: set[int] = set()
        self.per_channel: Counter[int] = Counter()
        self.messages = 0
        self.metadata: dict[str, dict[str, str]] = {}
        self.offsets: dict[int, set[int]] = {Opcode.METADATA: set(), Opcode.ATTACHMENT: set()}
        self.tail_problems = 0

    def problem(self, what: str, chunk: int | None = None, offset: int | None = None) -> None:
        self.problems.append(Problem(chunk, offset, what))
        if chunk is not None:
            self.bad_chunks.add(chunk)

    def run(self) -> None:
        if self.buf[: len(reader.MAGIC)] != reader.MAGIC:
            self.problem("not an MCAP file: it does not start with the MCAP magic", offset=0)
            return
        self._read_tail()
        self.tail_problems = len(self.problems)
        for item in reader.scan(self.buf):
            if self._take(item):
                break
        else:
            self.problem("no DataEnd record: the data section does not end")
        self._cross_check()
        self._completeness()

    def _read_tail(self) -> None:
        try:
            self.tail = reader.read_tail(self.buf)
        except Damaged as exc:
            self.problem(f"{exc} (chunks are numbered as found)")
            return
        if self.tail is None:
            self.problem("no footer and closing magic: unfinished (writer killed?) or cut off; try `swarm recover`")
        elif self.tail.summary is None:
            self.problem("no summary section")
        else:
            self.order = reader.chunk_order(self.tail.summary)
            self.numbers = {index.chunk_start_offset: k for k, index in enumerate(self.order)}
            self.channels = set(self.tail.summary.channels)

    # -- the data section --------------------------------------------------------------------
    def _take(self, item: Top | Gap) -> bool:
        """Check one scanned item; ``True`` at the end of the data section."""
        if isinstance(item, Gap):
            self._gap(item)
            return False
        if item.offset == len(reader.MAGIC) and item.opcode != Opcode.HEADER:
            self.problem("the first record is not a Header", offset=item.offset)
        if item.opcode == Opcode.CHUNK:
            self._chunk(item)
        elif item.opcode in (Opcode.CHANNEL, Opcode.MESSAGE):  # outside chunks: valid MCAP, not the recorder's
            self._count(item.record, None, item.offset)
        elif item.opcode == Opcode.MESSAGE_INDEX:
            self._message_index(item)
        elif item.opcode in self.offsets:
            self._indexed(item)
        elif item.opcode == Opcode.DATA_END:
            self._data_end(item)
            return True
        elif item.opcode == Opcode.FOOTER:
            self.problem("no DataEnd record before the footer", offset=item.offset)
            return True
        return False

    def _gap(self, gap: Gap) -> None:
        self.open = None  # its message indexes may be in the gap: no second report for them
        hit = [(offset, k) for offset, k in self.numbers.items() if gap.offset <= offset < gap.end]
        for offset, k in hit:
            self.problem(f"unreadable ({gap.reason}); read on at byte {gap.end}", k, offset)
        if not hit:
            self.problem(f"bytes {gap.offset}-{gap.end} unreadable ({gap.reason})", offset=gap.offset)

    def _chunk(self, top: Top) -> None:
        self._close_chunk()
        k = self.numbers.get(top.offset)
        if k is None:
            k = max(self.found.values(), default=-1) + 1
            if self.order:
                self.problem("a chunk the summary's chunk index does not list", k, top.offset)
        self.found[top.offset] = k
        if k < len(self.order) and self.order[k].chunk_start_offset == top.offset:
            try:
                reader.check_against_index(top, self.order[k])
            except Damaged as exc:
                self.problem(str(exc), k, top.offset)
        try:
            items = reader.unpack_chunk(top.record)
        except Damaged as exc:
            self.problem(str(exc), k, top.offset)
            return
        entries: dict[int, list[tuple[int, int]]] = defaultdict(list)
        for offset, record in items:
            if self._count(record, k, top.offset):
                entries[record.channel_id].append((record.log_time, offset))
        self.open = _Open(k, top.offset, entries, {})

    def _count(self, record: Any, k: int | None, offset: int) -> bool:
        """Note a channel, or count a message (of chunk ``k``, or top-level); ``True`` for a message."""
        if isinstance(record, Channel):
            self.channels.add(record.id)
            return False
        if not isinstance(record, Message):
            return False
        if record.channel_id not in self.channels:
            self.problem(f"a message on channel {record.channel_id}, which nothing defines", k, offset)
        self.per_channel[record.channel_id] += 1
        self.messages += 1
        return True

    def _message_index(self, top: Top) -> None:
        if self.open is None:
            return  # follows a damaged chunk: nothing to check it against
        index = top.record
        want = sorted(self.open.entries.get(index.channel_id, []))
        if sorted(index.records) != want:
            self.problem(f"the message index of channel {index.channel_id} at byte {top.offset} lists "
                         f"{len(index.records)} messages, which do not match the chunk's {len(want)}",
                         self.open.k, self.open.offset)
        self.open.indexes[index.channel_id] = top.offset

    def _close_chunk(self) -> None:
        """Check that the open chunk's message indexes are the ones its chunk index entry lists."""
        chunk, self.open = self.open, None
        if chunk is None:
            return
        if chunk.indexes and set(chunk.indexes) != set(chunk.entries):
            self.problem(f"message indexes for channels {sorted(chunk.indexes)}, messages on "
                         f"{sorted(chunk.entries)}", chunk.k, chunk.offset)
        if chunk.k < len(self.order) and self.order[chunk.k].message_index_offsets != chunk.indexes:
            self.problem("the chunk index's message index offsets disagree with the message indexes found",
                         chunk.k, chunk.offset)

    def _indexed(self, top: Top) -> None:
        self.offsets[top.opcode].add(top.offset)
        if top.opcode == Opcode.METADATA:
            self.metadata[top.record.name] = dict(top.record.metadata)
        elif problem := reader.attachment_damage(self.buf, top):
            self.problem(f"attachment {top.record.name!r}: {problem}", offset=top.offset)

    def _data_end(self, top: Top) -> None:
        self._close_chunk()
        stored = top.record.data_section_crc
        computed = reader.crc32(self.buf, 0, top.offset) if stored else 0
        if computed != stored:
            why = ("explained by the damage above" if len(self.problems) > self.tail_problems
                   else "damage outside the chunks' records: a message index, metadata or attachment")
            self.problem(f"data section CRC mismatch (stored 0x{stored:08x}, computed 0x{computed:08x}): {why}",
                         offset=top.offset)
        elif not stored:
            self.notes.append("no data section CRC (written as 0)")
        if self.tail is not None and self.tail.footer.summary_start not in (0, top.end):
            self.problem(f"the footer puts the summary at byte {self.tail.footer.summary_start}, "
                         f"the DataEnd record ends at byte {top.end}", offset=top.offset)

    # -- the summary against what was read -----------------------------------------------------
    def _cross_check(self) -> None:
        summary = self.tail.summary if self.tail is not None else None
        if summary is None:
            return
        for k, index in enumerate(self.order):
            if index.chunk_start_offset not in self.found and k not in self.bad_chunks:
                self.problem("listed in the chunk index, but no chunk record is there", k, index.chunk_start_offset)
        if self.problems:
            return  # the counts below would only repeat the damage already listed
        stats = summary.statistics
        counts = {"messages": (self.messages, stats.message_count if stats else None),
                  "chunks": (len(self.found), stats.chunk_count if stats else None),
                  "metadata records": (len(self.offsets[Opcode.METADATA]), stats.metadata_count if stats else None),
                  "attachments": (len(self.offsets[Opcode.ATTACHMENT]), stats.attachment_count if stats else None)}
        for what, (got, want) in counts.items():
            if want is not None and got != want:
                self.problem(f"the summary's statistics count {want} {what}, the file holds {got}")
        if stats and {c: n for c, n in stats.channel_message_counts.items() if n} != dict(self.per_channel):
            self.problem("the summary's per-channel message counts disagree with the chunks")
        indexes = {Opcode.METADATA: summary.metadata_indexes, Opcode.ATTACHMENT: summary.attachment_indexes}
        for opcode, entries in indexes.items():
            if {entry.offset for entry in entries} != self.offsets[opcode]:
                self.problem(f"the summary's {Opcode(opcode).name.lower()} index disagrees with the records found")

    def _completeness(self) -> None:
        """The recorder's own verdict on the run (``recordings.recorder.Sink.summary``)."""
        recovered = self.metadata.get("recovered")
        if recovered is not None:
            self.notes.append(f"written by `swarm recover` from {recovered.get('source', '?')}: "
                              f"{recovered.get('messages', '?')} messages kept, dropped chunks: "
                              f"{recovered.get('dropped') or 'none'}, truncated: {recovered.get('truncated', '?')}")
        recorder = self.metadata.get("recorder")
        if recorder is None:
            if recovered is None:
                self.notes.append("no `recorder` metadata: not written by `swarm run`, completeness unknown")
            return
        if recorder.get("complete") != "true":
            missing = recorder.get("missing_stats") or "none"
            shortfall = len(self.metadata.get("shortfall", {}))
            self.problem(f"the recorder marked the run incomplete (stopped by {recorder.get('stopped_by', '?')}; "
                         f"missing stats from: {missing}; keys short of their published count: {shortfall})")

    def report(self, path: Path) -> dict[str, Any]:
        return {"file": str(path), "ok": not self.problems, "chunks": len(self.found), "messages": self.messages,
                "problems": [str(p) for p in self.problems], "notes": self.notes}


def check(path: Path) -> dict[str, Any]:
    """Validate the recording at ``path`` completely (``swarm inspect --check``).

    The magic at both ends, every record's framing and parse, every chunk's header against its
    index entry, its CRC and decompression, its message indexes against its messages, the
    attachments' CRCs, the data section CRC, the footer and summary CRC, the summary's statistics
    and indexes against what the file holds, and the recorder's completeness marker. Returns
    ``{"file", "ok", "chunks", "messages", "problems", "notes"}`` (problems as text naming chunk
    ``k`` and its byte offset where there is one). A path that is no regular file raises
    :class:`~recordings.errors.RecordingError`, as everywhere.
    """
    path = Path(path)
    with reader.mapped(path) as (_stream, buf):
        doctor = _Doctor(buf)
        doctor.run()
    return doctor.report(path)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def format_check(result: dict[str, Any]) -> str:
    """The result of :func:`check` as a short report: one line per problem."""
    counts = f"{_plural(result['chunks'], 'chunk')}, {_plural(result['messages'], 'message')}"
    if result["ok"]:
        lines = [f"{result['file']}: OK ({counts}; every CRC, length and index checks out)"]
    else:
        lines = [f"{result['file']}: {_plural(len(result['problems']), 'problem')} ({counts} readable)"]
        lines += [f"  {problem}" for problem in result["problems"]]
    return "\n".join(lines + [f"note: {note}" for note in result["notes"]])
