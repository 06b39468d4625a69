"""The digest is a function of content only: arrival order, wall time, pids and run id stay out."""

import json
import random

from beaconswarm.bus import codec, keys, messages
from beaconswarm.recordings.digest import digest, digest_of
from beaconswarm.recordings.writer import RecordingWriter


def _content(run: str = "demo-s1", pid: int = 100, x: float = 1.5) -> list[tuple[str, int, bytes]]:
    out = [(keys.key(run, keys.HELLO, "b1"), 0, codec.encode(messages.Hello(sim_ns=0, id="b1", kind="beacon", pid=pid)))]
    for tick in range(20):
        sim = tick * 100_000_000
        out.append((keys.key(run, keys.CLOCK), sim, json.dumps({"sim_ns": sim, "tick": tick}).encode()))
        state = {"sim_ns": sim, "tick": tick, "id": "b1", "pose": [x, 2.0], "wall_ns": 10**18 + pid}
        out.append((keys.key(run, keys.STATE, "b1"), sim, json.dumps(state).encode()))
    return out


def _write(path, content, *, seed="1", wall=0, order=None):
    items = list(content)
    if order is not None:
        random.Random(order).shuffle(items)
    with RecordingWriter(path, chunk_size=300) as writer:
        writer.add_metadata("run", {"scenario": "demo", "seed": seed, "versions": f"zenoh {wall}"})
        writer.add_attachment("scenario.toml", b"name = 'demo'\n")
        for i, (key, sim, data) in enumerate(items):
            writer.add(key, sim, wall + i, data)
    return digest(path)


def test_same_content_in_another_arrival_order_same_digest(tmp_path):
    a = _write(tmp_path / "a.mcap", _content())
    b = _write(tmp_path / "b.mcap", _content(), order=3, wall=10**18)
    assert a == b and len(a) == 64


def test_pid_run_id_and_versions_do_not_count(tmp_path):
    a = _write(tmp_path / "a.mcap", _content())
    b = _write(tmp_path / "b.mcap", _content(run="other-run", pid=4242), wall=77)
    assert a == b


def test_one_changed_value_changes_the_digest(tmp_path):
    base = _write(tmp_path / "a.mcap", _content())
    assert _write(tmp_path / "b.mcap", _content(x=1.5000001)) != base
    assert _write(tmp_path / "c.mcap", _content(), seed="2") != base
    dropped = _content()[:-1]
    assert _write(tmp_path / "d.mcap", dropped) != base


def test_wall_ns_inside_a_payload_and_duplicates():
    one = [(5, "swarm/r/x/a", b'{"sim_ns":5,"v":1,"wall_ns":1}')]
    assert digest_of(one) == digest_of([(5, "swarm/r/x/a", b'{"v":1,"sim_ns":5,"wall_ns":99}')])
    # a duplicated message is content (the channel model may duplicate)
    assert digest_of(one * 2) != digest_of(one)
    # a malformed payload is hashed as it is
    assert digest_of([(0, "k", b"\xff")]) != digest_of([(0, "k", b"\xfe")])


def test_a_verbatim_resend_of_a_row_or_reading_counts_once():
    """The world publishes an unanswered row or reading again (clock.RESEND_S), and the agent
    its Done again (lockstep.AgentCore._answer_again): same content."""
    row = [(5, "swarm/r/links/a", b'{"sim_ns":5,"tick":0,"agent":"a","messages":[],"links":{}}')]
    sense = [(5, "swarm/r/sense/a", b'{"sim_ns":5,"tick":0,"agent":"a"}')]
    done = [(5, "swarm/r/done/a", b'{"sim_ns":5,"tick":0,"agent":"a"}')]
    assert digest_of(row * 2) == digest_of(row) and digest_of(sense * 3) == digest_of(sense)
    assert digest_of(done * 2) == digest_of(done)
    assert digest_of(row + sense) != digest_of(row) and digest_of(row + done) != digest_of(row)
