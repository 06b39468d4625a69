"""The recorder's bookkeeping without Zenoh: stop protocol and what a payload's time becomes."""

from beaconswarm.bus import codec, keys, messages
from beaconswarm.recordings import reader
from beaconswarm.recordings.recorder import Completeness, Sink
from beaconswarm.recordings.writer import RecordingWriter

RUN = "r1"


def k(kind, name=None):
    return keys.key(RUN, kind, name)


def stats(process, published):
    return codec.encode(messages.Stats(sim_ns=0, process=process, published=published))


def hello(name):
    return codec.encode(messages.Hello(sim_ns=0, id=name, kind="robot", pid=1))


def test_stop_waits_for_every_hello_and_every_published_count():
    c = Completeness(RUN)
    for name in ("a", "b", "c"):
        c.observe(k(keys.HELLO, name), hello(name))
    c.observe(k(keys.CONTROL, "stop"), b"{}")
    assert c.stop_requested and c.missing_stats() == ["a", "b", "c"]
    c.observe(k(keys.STATS, "a"), stats("a", {k(keys.RADIO, "a"): 3}))
    c.observe(k(keys.STATS, "b"), stats("b", {k(keys.STATE, "b"): 2}))
    c.observe(k(keys.CONTROL, "crashed"), codec.encode(messages.Control(sim_ns=0, verb="crashed", process="c")))
    assert c.missing_stats() == []
    recorded = {k(keys.RADIO, "a"): 3, k(keys.STATE, "b"): 1}
    assert c.shortfall(recorded) == {k(keys.STATE, "b"): (1, 2)}
    assert not c.complete(recorded)
    recorded[k(keys.STATE, "b")] = 2
    assert c.complete(recorded)
    c.observe(k(keys.STATS, "d"), b"not json")
    assert c.malformed_stats == 1


def test_two_processes_publishing_one_key_add_up():
    c = Completeness(RUN)
    c.observe(k(keys.STATS, "world"), stats("world", {k(keys.CONTROL, "stalled"): 2}))
    c.observe(k(keys.STATS, "launcher"), stats("launcher", {k(keys.CONTROL, "stalled"): 1}))
    assert c.shortfall({k(keys.CONTROL, "stalled"): 2}) == {k(keys.CONTROL, "stalled"): (2, 3)}
    assert c.complete({k(keys.CONTROL, "stalled"): 3})


def test_log_time_is_sim_ns_and_malformed_payloads_are_kept(tmp_path):
    path = tmp_path / "s.mcap"
    with RecordingWriter(path) as writer:
        sink = Sink(writer, RUN)
        sink.write(k(keys.RADIO, "a"), b'{"sim_ns": 500, "x": 1}', None)
        sink.write(k(keys.RADIO, "a"), b"\x00garbage", None)  # not JSON: last sim time
        sink.write(k(keys.RADIO, "a"), b'{"x": 2}', None)  # no sim_ns: last sim time
        sink.write(k(keys.RADIO, "a"), b'{"sim_ns": -4}', None)  # impossible time: last sim time
        sink.write(k(keys.RADIO, "a"), b'{"sim_ns": 700}', None)
        assert sink.malformed == 1
    got = list(reader.records(path))
    assert [r.sim_ns for r in got] == [500, 500, 500, 500, 700]
    assert got[1].data == b"\x00garbage"
    assert [r.sequence for r in got] == [1, 2, 3, 4, 5]


def test_a_hello_or_stats_not_of_the_process_its_key_names_is_rejected():
    c = Completeness(RUN)
    c.observe(k(keys.HELLO, "a"), hello("a"))
    c.observe(k(keys.HELLO, "zz"), b"garbage")  # would hold the stop open for a process that never was
    c.observe(k(keys.HELLO, "yy"), hello("a"))
    c.observe(k(keys.STATS, "a"), stats("b", {}))  # another's Stats cannot stand for a's
    assert c.rejected == 3
    assert c.missing_stats() == ["a"]
    c.observe(k(keys.STATS, "a"), stats("a", {}))
    assert c.missing_stats() == [] and c.complete({})
