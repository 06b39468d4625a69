"""RecordingWriter + reader: a file any MCAP reader accepts, with our layout (channel per key, ...)."""

import json

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from beaconswarm.bus import codec, keys, messages
from beaconswarm.recordings import reader
from beaconswarm.recordings.writer import GENERIC_SCHEMA, RecordingWriter


def _radio(seq: int) -> bytes:
    body = messages.PositionReply(position=(1.0 * seq, 2.0), variance=0.5)
    return codec.encode(messages.Radio(sim_ns=seq * 100, src="b1", seq=seq, tick=seq, dst="*", body=body))


def test_layout_times_sequences_schemas(tmp_path):
    path = tmp_path / "a.mcap"
    radio_key, other_key = keys.key("r1", keys.RADIO, "b1"), "elsewhere/x"
    with RecordingWriter(path, chunk_size=512) as writer:
        writer.add_metadata("run", {"scenario": "demo", "seed": 7})
        writer.add_attachment("scenario.toml", b"name = 'demo'\n", "application/toml")
        for seq in range(50):
            writer.add(radio_key, seq * 100, 10_000 + seq, _radio(seq))
            writer.add(other_key, 5, 1, b'{"a": 1}')
    with open(path, "rb") as f:
        mcap = make_reader(f, validate_crcs=True)
        summary = mcap.get_summary()
        assert summary.statistics.message_count == 100
        assert len(summary.chunk_indexes) > 5  # small chunks: many of them
        assert {c.topic for c in summary.channels.values()} == {radio_key, other_key}
        schemas = {summary.channels[s].topic: summary.schemas[summary.channels[s].schema_id] for s in summary.channels}
        assert schemas[radio_key].name == "Radio" and schemas[radio_key].encoding == "jsonschema"
        assert json.loads(schemas[radio_key].data) == json.loads(codec.json_schema(messages.Radio))
        assert schemas[other_key].data == GENERIC_SCHEMA
        radio = [m for _, c, m in mcap.iter_messages(topics=[radio_key])]
        assert [m.sequence for m in radio] == list(range(1, 51))
        assert [m.log_time for m in radio] == [seq * 100 for seq in range(50)]
        assert [m.publish_time for m in radio] == [10_000 + seq for seq in range(50)]
    # a streaming reader with CRC checks sees the same messages
    with open(path, "rb") as f:
        streamed = [r for r in StreamReader(f, validate_crcs=True).records if type(r).__name__ == "Message"]
    assert len(streamed) == 100
    assert reader.metadata(path) == {"run": {"scenario": "demo", "seed": "7"}}
    assert reader.attachments(path) == {"scenario.toml": b"name = 'demo'\n"}
    decoded = [d for d in reader.messages(path) if d.key == radio_key]
    assert decoded[3].message == messages.Radio(sim_ns=300, src="b1", seq=3, tick=3, dst="*",
                                                body=messages.PositionReply(position=(3.0, 2.0), variance=0.5))


def test_malformed_payload_reads_as_none(tmp_path):
    path = tmp_path / "m.mcap"
    with RecordingWriter(path) as writer:
        writer.add(keys.key("r1", keys.RADIO, "b1"), 0, 0, b"\xff{not json")
    assert [d.message for d in reader.messages(path)] == [None]


def test_existing_file_is_not_overwritten(tmp_path):
    path = tmp_path / "a.mcap"
    path.write_bytes(b"keep")
    with pytest.raises(FileExistsError, match="a.mcap"):
        RecordingWriter(path)
    assert path.read_bytes() == b"keep"


def test_reader_refuses_missing_foreign_and_unfinished_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.mcap"):
        list(reader.records(tmp_path / "nope.mcap"))
    (tmp_path / "text.mcap").write_text("hello, not an mcap file at all")
    with pytest.raises(ValueError, match="text.mcap: not an MCAP file"):
        list(reader.records(tmp_path / "text.mcap"))
    path = tmp_path / "cut.mcap"
    with RecordingWriter(path) as writer:
        writer.add("k", 0, 0, b"{}")
    path.write_bytes(path.read_bytes()[:-40])
    with pytest.raises(ValueError, match="swarm recover"):
        list(reader.records(path))
