"""Recordings that prove their integrity: every damaged byte is found, named, and recovered around.

A real in-process run (the recorder's own Sink, ~0.1 s) is written in small chunks; the expected
contents of each chunk are read with the ``mcap`` package itself, not with the code under test.
A byte is flipped in chunk k's compressed payload, length prefix or opcode, for every k:
``swarm inspect`` and ``--check`` exit 2 naming chunk k and its offset, and ``swarm recover``
keeps exactly every message of every other chunk.
"""

from __future__ import annotations

import functools
import json
import os
import stat
import struct
import threading
import zlib
from collections import Counter
from pathlib import Path

import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Message
from mcap.stream_reader import StreamReader, breakup_chunk

import beaconswarm.launcher.inproc

from beaconswarm import launcher
from beaconswarm.agents import scenario as sc
from beaconswarm.launcher.cli import main as swarm
from beaconswarm.recordings import reader
from beaconswarm.recordings.errors import CorruptRecording, RecordingError
from beaconswarm.recordings.check import check
from beaconswarm.recordings.recover import recover
from beaconswarm.recordings.writer import RecordingWriter

SCENARIO = """
name = "integrity"
seed = 3
dt = 0.1
duration = 3.0

[[beacons]]
id = "b1"
position = [0.65, 0.76]
variance = 0.0001

[[beacons]]
id = "b2"
position = [0.65, 0.24]
variance = 0.0001

[[beacons]]
id = "b3"
position = [0.2, 0.5]
variance = 0.0001

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.path]
kind = "thesis"

[sensors]
bearing_var = 0.001
range = 2.0

[radio]
range = 0.9
latency = 1
[radio.loss]
model = "bernoulli"
p = 0.3
"""

CHUNK_SIZE = 8192


def _library_chunks(path: Path) -> list[tuple[int, Counter]]:
    """``(offset, messages)`` of every chunk in file order, read by the mcap package alone."""
    with open(path, "rb") as f:
        channels = make_reader(f).get_summary().channels
        f.seek(0)
        out, offset = [], 8
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                rows = (_row(channels, m) for m in breakup_chunk(record) if isinstance(m, Message))
                out.append((offset, Counter(rows)))
            offset = f.tell()
    return out


def _row(channels, m: Message) -> tuple:
    return (channels[m.channel_id].topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))


def _library_messages(path: Path) -> Counter:
    with open(path, "rb") as f:
        return Counter((c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
                       for _s, c, m in make_reader(f).iter_messages(log_time_order=False))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> tuple[Path, list[tuple[int, Counter]], int]:
    """A real run's recording with >= 4 chunks, its chunks' contents and its message count."""
    folder = tmp_path_factory.mktemp("integrity")
    path = folder / "run.mcap"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(launcher.inproc, "RecordingWriter", functools.partial(RecordingWriter, chunk_size=CHUNK_SIZE))
        launcher.inproc.execute_inproc(sc.loads(SCENARIO), path)
    chunks = _library_chunks(path)
    written = int(reader.metadata(path)["recorder"]["messages"])  # what the Sink wrote
    assert len(chunks) >= 4 and sum(sum(c.values()) for _o, c in chunks) == written
    return path, chunks, written


def _flipped(source: Path, target: Path, position: int, mask: int = 0x5A) -> Path:
    data = bytearray(source.read_bytes())
    data[position] ^= mask
    target.write_bytes(bytes(data))
    return target


def _payload(path: Path, offset: int) -> tuple[int, int]:
    """Start and size of the compressed records of the chunk record at ``offset`` (MCAP layout:
    opcode, length, start and end time, uncompressed size, CRC, compression name, records length)."""
    data = path.read_bytes()
    (name_length,) = struct.unpack_from("<I", data, offset + 9 + 28)
    start = offset + 9 + 28 + 4 + name_length + 8
    (size,) = struct.unpack_from("<Q", data, start - 8)
    return start, size


def _payload_middle(path: Path, offset: int) -> int:
    start, size = _payload(path, offset)
    return start + size // 2


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = swarm(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


PLACES = {"payload": _payload_middle,
          "length prefix": lambda _path, offset: offset + 1,
          "opcode": lambda _path, offset: offset}


def test_a_clean_recording_passes_check(recording, capsys):
    path, chunks, written = recording
    code, out, err = _run(capsys, "inspect", "--check", str(path))
    assert code == 0 and err == "" and f"OK ({len(chunks)} chunks, {written} messages" in out
    assert check(path)["problems"] == []
    code, out, _ = _run(capsys, "inspect", str(path))
    assert code == 0 and f"messages       {written} on" in out
    assert sum(1 for _ in reader.records(path)) == written


def test_the_writer_writes_every_crc(recording):
    path = recording[0]
    with open(path, "rb") as f:  # the mcap package's own validation of the chunk and data CRCs
        records = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert all(c.uncompressed_crc == zlib.crc32(zstandard.decompress(c.data, c.uncompressed_size)) != 0
               for c in chunks)
    assert next(r for r in records if isinstance(r, DataEnd)).data_section_crc != 0
    assert next(r for r in records if isinstance(r, Footer)).summary_crc != 0


@pytest.mark.parametrize("place", PLACES)
def test_a_flipped_byte_in_chunk_k_is_named_and_recovered_around(recording, tmp_path, capsys, place):
    path, chunks, written = recording
    everything = _library_messages(path)
    assert sum(everything.values()) == written
    for k, (offset, contents) in enumerate(chunks):
        broken = _flipped(path, tmp_path / f"broken{k}.mcap", PLACES[place](path, offset))
        named = f"chunk {k} at byte {offset}"

        code, out, err = _run(capsys, "inspect", str(broken))
        assert code == 2 and named in err and "Traceback" not in err and out == "", (k, err)
        code, out, err = _run(capsys, "inspect", "--check", str(broken))
        assert code == 2 and named in out, (k, out)
        with pytest.raises(CorruptRecording, match=named):
            list(reader.records(broken))

        fixed = tmp_path / f"fixed{k}.mcap"
        code, out, err = _run(capsys, "recover", str(broken), "-o", str(fixed))
        kept = written - sum(contents.values())
        assert code == 0 and f"recovered {kept} messages" in out and f"dropped {named}" in out, (k, out, err)
        assert _library_messages(fixed) == everything - contents  # exactly every other chunk's messages
        assert _run(capsys, "inspect", "--check", str(fixed))[0] == 0


def test_recover_reports_what_it_dropped(recording, tmp_path):
    path, chunks, written = recording
    broken = tmp_path / "two.mcap"
    data = bytearray(path.read_bytes())
    for k in (1, 3):
        data[_payload_middle(path, chunks[k][0])] ^= 0xFF
    broken.write_bytes(bytes(data))
    result = recover(broken, tmp_path / "fixed.mcap")
    assert [(d["chunk"], d["offset"]) for d in result["dropped"]] == [(1, chunks[1][0]), (3, chunks[3][0])]
    assert all("CRC mismatch" in d["reason"] or "decompress" in d["reason"] for d in result["dropped"])
    assert result["messages"] == written - sum(chunks[1][1].values()) - sum(chunks[3][1].values())
    assert result["chunks"] == len(chunks) - 2 and result["truncated"] is False and result["orphaned"] == 0
    meta = reader.metadata(tmp_path / "fixed.mcap")
    assert meta["recovered"]["dropped"] == f"1@{chunks[1][0]},3@{chunks[3][0]}"
    assert meta["recorder"]["complete"] == "true"  # the original's metadata is kept


def test_damage_outside_the_chunks_is_found(recording, tmp_path, capsys):
    path, chunks, _written = recording
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    first = sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset)[0]
    # a message index of chunk 0: only the data section CRC covers it
    index_byte = first.chunk_start_offset + first.chunk_length + 20
    broken = _flipped(path, tmp_path / "index.mcap", index_byte)
    code, _out, err = _run(capsys, "inspect", str(broken))
    assert code == 2 and "data section CRC mismatch" in err
    code, out, _ = _run(capsys, "inspect", "--check", str(broken))
    assert code == 2 and f"chunk 0 at byte {chunks[0][0]}" in out and "message index" in out
    # the summary section, covered by the footer's CRC
    summary_byte = path.stat().st_size - 8 - 29 - 40
    code, _out, err = _run(capsys, "inspect", str(_flipped(path, tmp_path / "summary.mcap", summary_byte)))
    assert code == 2 and "summary section" in err and "CRC mismatch" in err and "Traceback" not in err


def test_a_chunk_without_crc_still_fails_on_undecodable_bytes(recording, tmp_path, capsys):
    """CRC 0 means "not computed": then the zstd frame's own checks must catch the damage."""
    path, chunks, written = recording
    data = bytearray(path.read_bytes())
    for offset, _contents in chunks:
        struct.pack_into("<I", data, offset + 9 + 24, 0)  # uncompressed_crc = 0
    data_end = int.from_bytes(data[-8 - 29 + 9:-8 - 29 + 17], "little") - 13  # the footer's summary start
    struct.pack_into("<I", data, data_end + 9, 0)  # data_section_crc = 0
    unchecked = tmp_path / "nocrc.mcap"
    unchecked.write_bytes(bytes(data))
    assert sum(1 for _ in reader.records(unchecked)) == written
    result = check(unchecked)
    assert result["ok"] and "no data section CRC (written as 0)" in result["notes"]
    k, offset = 2, chunks[2][0]
    broken = _flipped(unchecked, tmp_path / "magic.mcap", _payload(unchecked, offset)[0], 0xFF)  # zstd frame magic
    code, _out, err = _run(capsys, "inspect", str(broken))
    assert code == 2 and f"chunk {k} at byte {offset}" in err and "decompress" in err
    assert recover(broken, tmp_path / "fixed.mcap")["messages"] == written - sum(chunks[k][1].values())


def test_a_cut_file_recovers_every_complete_chunk(recording, tmp_path, capsys):
    path, chunks, _written = recording
    data = path.read_bytes()
    for k in (1, len(chunks) - 1):
        cut = tmp_path / f"cut{k}.mcap"
        cut.write_bytes(data[: _payload_middle(path, chunks[k][0])])  # the writer killed mid-chunk k
        code, _out, err = _run(capsys, "inspect", str(cut))
        assert code == 2 and "swarm recover" in err
        fixed = tmp_path / f"fixed{k}.mcap"
        result = recover(cut, fixed)
        complete = sum((contents for _o, contents in chunks[:k]), Counter())
        assert result["truncated"] and result["chunks"] == k and result["dropped"] == []
        assert result["messages"] == sum(complete.values()) and _library_messages(fixed) == complete
        assert _run(capsys, "inspect", "--check", str(fixed))[0] == 0


def test_a_cut_file_with_a_damaged_chunk_keeps_the_rest(recording, tmp_path):
    """No summary to number chunks or restore channels: chunks are counted as found, and the
    messages whose channel only the dropped chunk defined are counted as orphaned."""
    path, chunks, _written = recording
    data = bytearray(path.read_bytes()[: _payload_middle(path, chunks[-1][0])])
    data[_payload_middle(path, chunks[0][0])] ^= 0xFF
    broken = tmp_path / "cut.mcap"
    broken.write_bytes(bytes(data))
    result = recover(broken, tmp_path / "fixed.mcap")
    intact = sum((contents for _o, contents in chunks[1:-1]), Counter())
    assert result["dropped"][0]["chunk"] == 0 and result["chunks"] == len(chunks) - 2
    assert result["messages"] + result["orphaned"] == sum(intact.values()) and result["orphaned"] > 0
    assert _library_messages(tmp_path / "fixed.mcap") <= intact


def test_check_reports_an_incomplete_run(tmp_path, capsys):
    path = tmp_path / "short.mcap"
    with RecordingWriter(path) as writer:
        writer.add("swarm/r/state/a", 0, 0, b"{}")
        writer.add_metadata("recorder", {"complete": "false", "stopped_by": "timeout", "missing_stats": "b1"})
    code, out, _ = _run(capsys, "inspect", "--check", "--json", str(path))
    result = json.loads(out)
    assert code == 2 and not result["ok"] and result["messages"] == 1
    assert result["problems"] == ["the recorder marked the run incomplete (stopped by timeout; missing stats "
                                  "from: b1; keys short of their published count: 0)"]


def _in_thread(argv: list[str]) -> tuple[bool, list]:
    """Run ``swarm argv`` in a thread; ``(finished within 10 s, [exit code])``."""
    got: list = []
    thread = threading.Thread(target=lambda: got.append(swarm(argv)), daemon=True)
    thread.start()
    thread.join(10)
    return not thread.is_alive(), got


def _not_files(tmp_path: Path) -> list[tuple[Path, str]]:
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    cases = [(fifo, "FIFO"), (tmp_path, "directory"), (Path("/proc/self/status"), "0 bytes")]
    if Path("/dev/null").exists() and stat.S_ISCHR(os.stat("/dev/null").st_mode):
        cases.append((Path("/dev/null"), "character device"))
    return cases


@pytest.mark.parametrize("command", [["inspect"], ["inspect", "--check"], ["inspect", "--digest"], ["recover"]])
def test_a_path_that_is_no_regular_file_is_refused_at_once(tmp_path, capsys, command):
    for path, says in _not_files(tmp_path):
        argv = [*command, str(path)] + (["-o", str(tmp_path / "out.mcap")] if command == ["recover"] else [])
        finished, got = _in_thread(argv)
        if not finished:  # a regression: the FIFO open blocks; unblock it so the suite goes on
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        assert finished and got == [2], (path, got)
        err = capsys.readouterr().err
        assert str(path) in err and says in err and "Traceback" not in err
    assert not (tmp_path / "out.mcap").exists()


def test_the_library_refuses_them_too(tmp_path):
    for path, says in _not_files(tmp_path):
        for call in (lambda p: list(reader.records(p)), check, lambda p: recover(p, tmp_path / "o.mcap")):
            with pytest.raises(RecordingError, match=says):
                call(path)


@pytest.mark.parametrize("chunked", [True, False], ids=["chunked", "unchunked"])
def test_files_of_the_mcap_package_read_and_check_clean(tmp_path, chunked):
    """The checks are the MCAP format's, not this writer's habits: the reference writer's files pass."""
    from mcap.writer import Writer

    path = tmp_path / "library.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, use_chunking=chunked, chunk_size=300)
        writer.start()
        channel = writer.register_channel("swarm/r/state/a", "json", writer.register_schema("s", "jsonschema", b"{}"))
        for i in range(50):
            writer.add_message(channel, i, b'{"sim_ns":%d}' % i, i)
        writer.add_metadata("run", {"seed": "1"})
        writer.finish()
    assert [r.sim_ns for r in reader.records(path)] == list(range(50))
    result = check(path)
    assert result["ok"] and result["messages"] == 50 and (result["chunks"] > 1) == chunked
