"""``recover``: a file cut anywhere gives an indexed file with exactly its complete chunks."""

import pytest
from mcap.reader import make_reader

from beaconswarm.launcher.cli import main as swarm
from beaconswarm.recordings import reader
from beaconswarm.recordings.errors import RecordingError
from beaconswarm.recordings.recover import recover
from beaconswarm.recordings.writer import RecordingWriter

N = 600


def _payload(i: int) -> bytes:
    return b'{"sim_ns":%d,"value":%d}' % (i, i * i)


def _finished(path):
    """A finished file: messages with log_time i (so chunk i covers a known range of i)."""
    with RecordingWriter(path, chunk_size=2000) as writer:
        writer.add_metadata("run", {"scenario": "demo", "seed": "3"})
        writer.add_attachment("scenario.toml", b"seed = 3\n")
        for i in range(N):
            writer.add(f"swarm/r/state/a{i % 3}", i, 10**9 + i, _payload(i))
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def test_complete_chunks_of_a_cut_file_are_recovered(tmp_path):
    whole = tmp_path / "whole.mcap"
    chunks = _finished(whole)
    data = whole.read_bytes()
    data_end = chunks[-1].chunk_start_offset + chunks[-1].chunk_length
    cuts = [chunks[0].chunk_start_offset + 3,  # inside the first chunk: metadata only
            chunks[3].chunk_start_offset + chunks[3].chunk_length + 5,  # inside chunk 3's message index
            chunks[7].chunk_start_offset + chunks[7].chunk_length // 2,  # mid-chunk
            data_end - 1]
    for n, cut in enumerate(cuts):
        broken, fixed = tmp_path / f"broken{n}.mcap", tmp_path / f"fixed{n}.mcap"
        broken.write_bytes(data[:cut])
        complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        expected = sum(c.message_end_time - c.message_start_time + 1 for c in complete)
        result = recover(broken, fixed)
        assert result["truncated"] and result["chunks"] == len(complete) and result["messages"] == expected
        got = list(reader.records(fixed))  # a seeking reader opens it: it is indexed
        assert sorted(r.sim_ns for r in got) == list(range(expected))
        for r in got:
            assert r.data == _payload(r.sim_ns) and r.publish_ns == 10**9 + r.sim_ns
            assert r.key == f"swarm/r/state/a{r.sim_ns % 3}" and r.sequence == r.sim_ns // 3 + 1
        assert reader.metadata(fixed)["run"] == {"scenario": "demo", "seed": "3"}
        assert reader.attachments(fixed) == {"scenario.toml": b"seed = 3\n"}
    assert expected == N - (chunks[-1].message_end_time - chunks[-1].message_start_time + 1)


def test_a_finished_file_is_copied_whole(tmp_path):
    _finished(tmp_path / "whole.mcap")
    result = recover(tmp_path / "whole.mcap", tmp_path / "copy.mcap")
    assert result["truncated"] is False and result["messages"] == N
    assert len(list(reader.records(tmp_path / "copy.mcap"))) == N


def test_errors_name_the_file(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("not an mcap file")
    with pytest.raises(RecordingError, match="notes.txt: not an MCAP file"):
        recover(tmp_path / "notes.txt", tmp_path / "out.mcap")
    _finished(tmp_path / "whole.mcap")
    (tmp_path / "taken.mcap").write_bytes(b"x")
    with pytest.raises(FileExistsError, match="taken.mcap"):
        recover(tmp_path / "whole.mcap", tmp_path / "taken.mcap")
    assert (tmp_path / "taken.mcap").read_bytes() == b"x"
    for argv in (["recover", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "o.mcap")],
                 ["recover", str(tmp_path / "whole.mcap"), "-o", str(tmp_path / "taken.mcap")],
                 ["recover", str(tmp_path / "notes.txt"), "-o", str(tmp_path / "o.mcap")]):
        assert swarm(argv) == 2
        err = capsys.readouterr().err
        assert ("missing.mcap" in err or "taken.mcap" in err or "notes.txt" in err) and "Traceback" not in err
    assert swarm(["recover", str(tmp_path / "whole.mcap"), "-o", str(tmp_path / "o.mcap")]) == 0
    assert f"recovered {N} messages" in capsys.readouterr().out
