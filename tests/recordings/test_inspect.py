"""``summarize`` on a synthetic recording of known content; ``swarm inspect`` output and errors."""

import json
import math
import typing

import msgspec
import pytest

from beaconswarm.bus import codec, keys, messages
from beaconswarm.launcher.cli import main as swarm
from beaconswarm.recordings.digest import digest
from beaconswarm.recordings.inspect import summarize
from beaconswarm.recordings.writer import RecordingWriter

RUN = "demo-s1"
S = 100_000_000  # one tick of 0.1 s in ns


def make(struct: type, **given) -> bytes:
    """Encode ``struct`` with ``given`` fields and empty values for any other required field."""
    empty = {dict: {}, list: [], tuple: (), bool: False, int: 0, float: 0.0, str: ""}
    for field in msgspec.structs.fields(struct):
        if field.required and field.name not in given:
            origin = typing.get_origin(field.type) or field.type
            given[field.name] = empty[origin]
    return codec.encode(struct(**given))


def synthetic(path, latency=0):
    """10 ticks, 10 radio messages (7 delivered, 3 dropped), 4 robot states with known errors;
    each delivered copy falls due ``latency`` ticks after it was sent."""
    k = lambda kind, name=None: keys.key(RUN, kind, name)  # noqa: E731
    rows = []
    for pid, (name, kind) in enumerate([("world", "world"), ("b1", "beacon"), ("b2", "beacon"), ("r1", "robot")]):
        rows.append((k(keys.HELLO, name), 0, make(messages.Hello, sim_ns=0, id=name, kind=kind, pid=1000 + pid)))
    for tick in range(10):
        rows.append((k(keys.CLOCK), tick * S, make(messages.Tick, sim_ns=tick * S, tick=tick)))
        body = messages.PositionReply(position=(1.0, 2.0), variance=0.1)
        rows.append((k(keys.RADIO, "b1"), tick * S, make(messages.Radio, sim_ns=tick * S, src="b1", seq=tick,
                                                        tick=tick, dst="*", body=body)))
    rows.append((k(keys.RADIO, "b1"), 9 * S, b"\xffgarbage"))
    delivered = [("b1", seq, 1, seq + latency) for seq in (0, 1, 2, 4, 5, 7, 9)]
    dropped = [("b1", 3, "loss"), ("b1", 6, "loss"), ("b1", 8, "out_of_range")]
    rows.append((k(keys.CHANNEL, "r1"), 9 * S, make(messages.ChannelReport, sim_ns=9 * S, tick=9, receiver="r1",
                                                    delivered=delivered, dropped=dropped)))
    # robot estimate vs truth: errors 5, 0, 1, 2 m; a state without a truth and a beacon state don't count
    truth = [(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (3.0, 3.0)]
    estimate = [(3.0, 4.0), (1.0, 1.0), (3.0, 0.0), (3.0, 5.0), (9.0, 9.0)]
    for tick, (x, y) in enumerate(estimate):
        rows.append((k(keys.STATE, "r1"), tick * S, make(messages.State, sim_ns=tick * S, tick=tick, id="r1",
                                                         kind="robot", pose=[x, y, 0.0])))
    for tick, (x, y) in enumerate(truth):
        rows.append((k(keys.TRUTH, "r1"), tick * S, make(messages.Truth, sim_ns=tick * S, tick=tick, id="r1",
                                                         pose=(x, y, 0.0))))
    rows.append((k(keys.STATE, "b2"), 0, make(messages.State, sim_ns=0, tick=0, id="b2", kind="beacon", pose=[50.0, 50.0])))
    stats = {
        "world": {k(keys.HELLO, "world"): 1, k(keys.CLOCK): 10, k(keys.TRUTH, "r1"): 4},
        "b1": {k(keys.HELLO, "b1"): 1, k(keys.RADIO, "b1"): 11},
        "r1": {k(keys.HELLO, "r1"): 1, k(keys.STATE, "r1"): 6, k(keys.CHANNEL, "r1"): 1},  # one state missing
    }
    for name, published in stats.items():
        rows.append((k(keys.STATS, name), 9 * S, make(messages.Stats, sim_ns=9 * S, process=name, published=published)))
    with RecordingWriter(path, chunk_size=1000) as writer:
        writer.add_metadata("run", {"scenario": "demo", "seed": "1"})
        for i, (key, sim, data) in enumerate(rows):
            # wall clock from 1 s to 3 s over the run
            writer.add(key, sim, 10**9 + round(2 * 10**9 * i / (len(rows) - 1)), data)
    return rows


def test_a_copy_falling_due_after_the_last_tick_is_not_counted_delivered(tmp_path):
    path = tmp_path / "late.mcap"
    synthetic(path, latency=3)  # the copies of seq 7 and 9 fall due at ticks 10 and 12; the last is 9
    s = summarize(path)
    assert s["radio"] == {"sent": 10, "delivered": 5, "dropped": {"after_end": 2, "loss": 2, "out_of_range": 1}}


def test_summary_of_known_content(tmp_path):
    path = tmp_path / "run.mcap"
    rows = synthetic(path)
    s = summarize(path)
    assert s["agents"] == [{"id": "b1", "kind": "beacon", "behaviour": "", "pid": 1001}, {"id": "b2", "kind": "beacon", "behaviour": "", "pid": 1002},
                           {"id": "r1", "kind": "robot", "behaviour": "", "pid": 1003}, {"id": "world", "kind": "world", "behaviour": "", "pid": 1000}]
    assert s["ticks"] == 10 and s["last_tick"] == 9
    assert s["sim_seconds"] == pytest.approx(0.9)
    assert s["wall_seconds"] == pytest.approx(2.0)
    assert s["rtf"] == pytest.approx(0.45)
    assert s["radio"] == {"sent": 10, "delivered": 7, "dropped": {"loss": 2, "out_of_range": 1}}
    assert s["malformed"] == 1
    assert s["topics"][keys.key(RUN, keys.RADIO, "b1")] == 11
    assert sum(s["topics"].values()) == s["messages"] == len(rows)
    assert s["control_plane"] == {"published": 1 + 10 + 4 + 1 + 11 + 1 + 6 + 1, "recorded": 34,
                                  "missing": {keys.key(RUN, keys.STATE, "r1"): 1}, "resent": 0}
    assert s["localization"]["samples"] == 4
    assert s["localization"]["rmse"] == pytest.approx(math.sqrt((25 + 0 + 1 + 4) / 4))
    assert s["localization"]["max_error"] == pytest.approx(5.0)
    r1 = s["localization"]["robots"]["r1"]  # per robot, the same figures (b2 is a beacon: no row)
    assert list(s["localization"]["robots"]) == ["r1"] and r1["samples"] == 4
    assert r1["rmse"] == pytest.approx(s["localization"]["rmse"]) and r1["max_error"] == pytest.approx(5.0)
    assert r1["updates"] == 0 and r1["beacons_known"] == 0
    assert s["digest"] == digest(path)


def test_cli_json_digest_and_text(tmp_path, capsys):
    path = tmp_path / "run.mcap"
    synthetic(path)
    assert swarm(["inspect", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for field in ("agents", "topics", "ticks", "sim_seconds", "wall_seconds", "rtf", "radio", "control_plane",
                  "localization", "digest"):
        assert field in out
    assert swarm(["inspect", str(path), "--digest"]) == 0
    assert capsys.readouterr().out.strip() == out["digest"]
    assert swarm(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert "sent 10, delivered 7" in text and out["digest"] in text


BAD_FILES = [("bad.mcap", None), ("bad.mcap", b"plain text, not MCAP"), ("bad.mcap", b"\x89MCAP0\r\n\x01\x02"),
             ("somefile.txt", b"plain text, not MCAP")]


@pytest.mark.parametrize("name, content", BAD_FILES)
@pytest.mark.parametrize("flag", [[], ["--json"], ["--digest"]])
def test_cli_bad_files_exit_2_naming_the_file(tmp_path, capsys, name, content, flag):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    assert swarm(["inspect", str(path), *flag]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm inspect: error: ") and name in err and "Traceback" not in err


@pytest.mark.parametrize("name, content", BAD_FILES)
def test_summarize_refuses_bad_files_naming_them(tmp_path, name, content):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises((ValueError, FileNotFoundError), match=name):
        summarize(path)


def test_cli_os_errors_exit_2_naming_the_file(tmp_path, capsys, monkeypatch):
    import beaconswarm.recordings.inspect
    from beaconswarm import recordings

    def denied(path):
        raise PermissionError(13, "Permission denied")  # as root, chmod 0 would not stop the read

    monkeypatch.setattr(recordings.inspect, "summarize", denied)
    assert swarm(["inspect", str(tmp_path / "locked.mcap")]) == 2
    err = capsys.readouterr().err
    assert "locked.mcap: " in err and "Permission denied" in err and "Traceback" not in err


def test_the_worlds_verbatim_resend_counts_once_in_the_control_plane(tmp_path):
    """The world publishes an unanswered row or reading again (agents.world.clock.RESEND_S) and
    its Stats count it once: so does the control plane's recorded count; other repeats still count."""
    path = tmp_path / "resent.mcap"
    k = lambda kind, name=None: keys.key(RUN, kind, name)  # noqa: E731
    row = [make(messages.Links, sim_ns=tick * S, tick=tick, messages=[], links={}) for tick in range(2)]
    radio = make(messages.Radio, sim_ns=0, src="b1", seq=0, tick=0, dst="*", body=messages.PositionReply(position=(1.0, 2.0), variance=0.1))
    rows = [(k(keys.LINKS, "b1"), 0, row[0]), (k(keys.LINKS, "b1"), 0, row[0]),  # tick 0's row, resent
            (k(keys.LINKS, "b1"), S, row[1]),
            (k(keys.RADIO, "b1"), 0, radio), (k(keys.RADIO, "b1"), 0, radio),  # a radio repeat is no resend
            (k(keys.STATS, "world"), S, make(messages.Stats, sim_ns=S, process="world", published={k(keys.LINKS, "b1"): 2})),
            (k(keys.STATS, "b1"), S, make(messages.Stats, sim_ns=S, process="b1", published={k(keys.RADIO, "b1"): 1}))]
    with RecordingWriter(path, chunk_size=1000) as writer:
        writer.add_metadata("run", {"scenario": "demo", "seed": "1"})
        for i, (key, sim, data) in enumerate(rows):
            writer.add(key, sim, 10**9 + i, data)
    s = summarize(path)
    assert s["topics"][k(keys.LINKS, "b1")] == 3 and s["topics"][k(keys.RADIO, "b1")] == 2
    assert s["control_plane"] == {"published": 3, "recorded": 4, "missing": {}, "resent": 1}
