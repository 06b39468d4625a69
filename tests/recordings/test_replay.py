"""``swarm replay``: a real in-process recording republished onto a real Zenoh router.

The expected messages are computed here from the file (read with the mcap package itself, not
with the code under test) and compared with what a subscriber on ``swarm/<run>/**`` receives:
every selected message exactly once, in log-time order (``sim_ns``, file order among equal
times). Pausing, seeking and the rate go through the player's control queryable.
"""

from __future__ import annotations

import json
import os
import re
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from beaconswarm.agents import scenario as sc
from beaconswarm.bus import keys, session
from beaconswarm.launcher import cli, scenarios
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import reader
from beaconswarm.recordings.reader import Record
from beaconswarm.recordings.replay import Player, ReplayClock, Status, select

NS = 1_000_000_000


@pytest.fixture(autouse=True)
def _replay_registered(monkeypatch):
    """A ``launcher.cli`` that still lists its command modules (no discovery) gets this one added."""
    modules = getattr(cli, "COMMAND_MODULES", None)
    if modules is not None and "beaconswarm.launcher.commands.replay" not in modules:
        monkeypatch.setattr(cli, "COMMAND_MODULES", (*modules, "beaconswarm.launcher.commands.replay"))


def swarm(argv: list[str]) -> int:
    """``swarm ARGV``'s exit code (argparse's own errors exit through SystemExit)."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "demo.mcap"
    result = execute_inproc(sc.with_overrides(scenarios.demo(), duration=2.0), path)
    assert result.recording_complete
    return path


@pytest.fixture(scope="module")
def messages(recording) -> list[tuple[str, int, bytes]]:
    """``(key, sim_ns, payload)`` of every message in log-time order, read by the mcap package."""
    with open(recording, "rb") as stream:
        rows = [(channel.topic, message.log_time, message.data)
                for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=False)]
    return sorted(rows, key=lambda row: row[1])  # stable: file order among equal times


@pytest.fixture(scope="module")
def run_id(messages) -> str:
    return messages[0][0].split("/")[1]


@pytest.fixture(scope="module")
def router():
    with session.router() as where:
        yield where


class Listener:
    """A subscriber on ``swarm/<run>/**``: messages and replay clocks in arrival order."""

    def __init__(self, where: str, run: str) -> None:
        self.run, self.got, self.clock = run, [], []
        self._lock = threading.Lock()
        self._session = session.client(where)
        s = self._session.__enter__()
        self._subscriber = s.declare_subscriber(keys.wildcard(run), self._on)
        self.session = s

    def _on(self, sample) -> None:
        key, data = str(sample.key_expr), sample.payload.to_bytes()
        with self._lock:
            if key == keys.key(self.run, "replay", "clock"):
                self.clock.append(json.loads(data)["sim_ns"])
            else:
                self.got.append((key, data))

    def wait_for(self, n: int, timeout: float = 5.0) -> list[tuple[str, bytes]]:
        """What arrived once ``n`` messages did (and a little more time for any duplicate)."""
        deadline = time.monotonic() + timeout
        while len(self.got) < n and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(0.05)
        with self._lock:
            return list(self.got)

    def close(self) -> None:
        self._subscriber.undeclare()
        self._session.__exit__(None, None, None)


@pytest.fixture
def listen(router):
    made = []

    def make(run: str) -> Listener:
        made.append(Listener(router, run))
        return made[-1]

    yield make
    for listener in made:
        listener.close()


def below(key: str) -> str:
    return key.split("/", 2)[2]


# -- the selection, a pure function ------------------------------------------------------------
def test_select_sorts_stably_and_filters():
    r = lambda key, t, data=b"": Record(f"swarm/run1/{key}", t, 0, 0, data)  # noqa: E731
    recs = [r("truth/a", 2 * NS, b"1"), r("clock", 1 * NS), r("truth/b", 1 * NS, b"2"),
            r("truth/a", 1 * NS, b"3"), r("state/a", 0), r("clock", 3 * NS)]
    order = [(p.record.key, p.record.sim_ns, p.record.data) for p in select(recs)]
    assert order == [("swarm/run1/state/a", 0, b""), ("swarm/run1/clock", NS, b""),
                     ("swarm/run1/truth/b", NS, b"2"), ("swarm/run1/truth/a", NS, b"3"),
                     ("swarm/run1/truth/a", 2 * NS, b"1"), ("swarm/run1/clock", 3 * NS, b"")]
    assert [p.key for p in select(recs, topics=["truth/.*"])] == ["swarm/run1/truth/b", "swarm/run1/truth/a",
                                                                  "swarm/run1/truth/a"]
    assert [p.key for p in select(recs, topics=["truth/.*"], exclude=["truth/a"])] == ["swarm/run1/truth/b"]
    # a regex matches the whole key below the run: "truth" alone is no key
    with pytest.raises(ValueError, match=r"--topics: regular expression 'truth' matches no key"):
        select(recs, topics=["truth"])
    with pytest.raises(ValueError, match=r"--exclude: invalid regular expression '\('"):
        select(recs, exclude=["("])
    window = select(recs, start_offset_ns=NS, duration_ns=2 * NS)
    assert [(p.record.key, p.record.sim_ns) for p in window] == [
        ("swarm/run1/clock", NS), ("swarm/run1/truth/b", NS), ("swarm/run1/truth/a", NS), ("swarm/run1/truth/a", 2 * NS)]
    assert {p.key for p in select(recs, remap="other")} == {"swarm/other/" + below(x.key) for x in recs}
    with pytest.raises(ValueError, match="--remap"):
        select(recs, remap="a/b")
    assert select([]) == []


# -- counts and order over a real router ------------------------------------------------------
def test_max_replay_delivers_every_message_once_in_log_time_order(recording, messages, run_id, router, listen, capsys):
    listener = listen(run_id)
    assert swarm(["replay", str(recording), "--max", "--connect", router]) == 0
    expected = [(key, data) for key, _t, data in messages]
    got = listener.wait_for(len(expected))
    assert got == expected
    # the replay clock: once per distinct simulated time, in order
    assert listener.clock == sorted({t for _k, t, _d in messages})
    assert f"{len(expected)} messages" in capsys.readouterr().err


SELECTIONS = {
    "topics": (["--topics", "truths", "done/r1"], lambda k, t: re.fullmatch("truths|done/r1", below(k))),
    "exclude": (["--exclude", "clock", "sense/.*"], lambda k, t: not re.fullmatch("clock|sense/.*", below(k))),
    "offset": (["--start-offset", "0.5"], lambda k, t: t >= NS // 2),
    "duration": (["--start-offset", "0.45", "--duration", "1.0"], lambda k, t: 0.45 * NS <= t < 1.45 * NS),
    "both": (["--topics", "done/.*", "--exclude", "done/r.*", "--duration", "1"],
             lambda k, t: below(k).startswith("done/") and not below(k).startswith("done/r") and t < NS),
}


@pytest.mark.parametrize(("name", "remap"), [(name, None) for name in SELECTIONS]
                         + [("topics", "again"), ("duration", "again.2")])
def test_selected_messages_arrive(recording, messages, run_id, router, listen, name, remap):
    options, keep = SELECTIONS[name]
    run = remap or run_id
    listener = listen(run)
    argv = ["replay", str(recording), "--max", "--connect", router, *options]
    assert swarm(argv + (["--remap", remap] if remap else [])) == 0
    expected = [(f"swarm/{run}/{below(key)}", data) for key, t, data in messages if keep(key, t)]
    assert 0 < len(expected) < len(messages)
    assert listener.wait_for(len(expected)) == expected


def test_paced_replay_takes_simulated_time_over_rate(recording, messages, run_id, router, listen):
    listener = listen(run_id)
    started = time.monotonic()
    assert swarm(["replay", str(recording), "--rate", "10", "--connect", router, "--topics", "clock"]) == 0
    took = time.monotonic() - started
    span = (messages[-1][1] - messages[0][1]) / NS
    assert took >= 0.9 * span / 10  # a lower bound only: pacing never runs ahead of the rate
    expected = [(key, data) for key, _t, data in messages if below(key) == "clock"]
    assert listener.wait_for(len(expected)) == expected


# -- control: pause, seek, resume, rate, status --------------------------------------------------
def query(router: str, run: str, verb: str, value: float | None = None) -> dict:
    with session.client(router) as s:
        payload = json.dumps({"verb": verb, "value": value}).encode()
        for reply in s.get(keys.key(run, "replay", "control"), payload=payload, timeout=3.0):
            assert reply.ok is not None, reply.err.payload.to_bytes()
            return json.loads(reply.ok.payload.to_bytes())
    raise AssertionError("no replay answered")


def test_pause_seek_resume_and_rate(recording, messages, run_id, router, listen, capsys):
    listener = listen(run_id)
    argv = ["replay", str(recording), "--max", "--start-paused", "--connect", router]
    done: list[int] = []
    thread = threading.Thread(target=lambda: done.append(swarm(argv)), daemon=True)
    thread.start()
    deadline = time.monotonic() + 5.0
    status = None
    while status is None and time.monotonic() < deadline:
        try:
            status = query(router, run_id, "status")
        except AssertionError:
            time.sleep(0.05)
    assert status is not None and status["paused"] is True and status["sent"] == 0
    time.sleep(0.3)
    assert query(router, run_id, "status")["sent"] == 0
    assert listener.got == []

    assert query(router, run_id, "rate", 2.5)["rate"] == 2.5
    # the CLI's own --control prints the reply
    assert swarm(["replay", "--control", router, run_id, "status"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["rate"] == 2.5 and printed["paused"] is True

    seek_s = 1.25
    seeked = query(router, run_id, "seek", seek_s)
    assert seeked["sim_ns"] == round(seek_s * NS) and seeked["paused"] is True and seeked["sent"] == 0
    assert swarm(["replay", "--control", router, run_id, "resume"]) == 0
    thread.join(10.0)
    assert done == [0]
    expected = [(key, data) for key, t, data in messages if t >= seek_s * NS]
    assert listener.wait_for(len(expected)) == expected  # from the seek on, nothing before it
    assert min(listener.clock) >= seek_s * NS


def test_player_pause_resume_and_loop(recording, run_id, router, listen):
    """The Player API directly: pause holds, resume continues, a loop starts over until stopped."""
    listener = listen("looped")
    plan = select(list(reader.records(recording)), topics=["clock"], remap="looped")
    with session.client(router) as s:
        player = Player(s, plan, "looped", max_speed=True, loop=True)
        thread = threading.Thread(target=player.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 5.0
        while player.status().sent < 2 * len(plan) and time.monotonic() < deadline:
            time.sleep(0.001)
        player.pause()
        time.sleep(0.05)
        held = player.status()
        assert held.paused and held.sent >= 2 * len(plan) and held.loop
        time.sleep(0.2)
        assert player.status().sent == held.sent
        player.resume()
        while player.status().sent < held.sent + 3 and time.monotonic() < deadline:
            time.sleep(0.001)
        player.stop()
        thread.join(5.0)
        assert not thread.is_alive()
        sent = player.status().sent
    got = listener.wait_for(sent)
    assert len(got) == sent
    payloads = [p.record.data for p in plan]
    assert [data for _k, data in got] == (payloads * (sent // len(payloads) + 1))[:sent]


def test_control_query_validation(recording, run_id):
    player = Player(None, select(list(reader.records(recording))), run_id, paused=True)  # type: ignore[arg-type]
    assert isinstance(player.handle(None), Status)
    assert player.handle(b'{"verb": "rate", "value": 4}').rate == 4.0
    assert player.handle(b'{"verb": "resume"}').paused is False
    for bad, why in [(b'{"verb": "jump"}', "unknown control verb"), (b'{"verb": "rate", "value": 0}', "rate"),
                     (b'{"verb": "seek"}', "needs a value"), (b"not json", "bad control query"),
                     (b'{"verb": "seek", "value": -1}', "seek")]:
        with pytest.raises(ValueError, match=why):
            player.handle(bad)
    assert ReplayClock(5).sim_ns == 5


# -- bad input: exit 2, the argument named --------------------------------------------------------
def test_bad_input_exits_2(recording, tmp_path, router, capsys):
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not an MCAP file\n")
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    cases = [
        ([str(text)], "not an MCAP file"),
        ([str(tmp_path)], "a directory"),
        ([str(fifo)], "FIFO"),
        ([str(tmp_path / "missing.mcap")], "no such file"),
        ([], "FILE is required"),
        ([str(recording), "--rate", "0"], "--rate"),
        ([str(recording), "--rate", "-2"], "--rate"),
        ([str(recording), "--rate", "nan"], "--rate"),
        ([str(recording), "--rate", "inf"], "--rate"),
        ([str(recording), "--rate", "fast"], "--rate"),
        ([str(recording), "--rate", "2", "--max"], "--max"),
        ([str(recording), "--start-offset", "-1"], "--start-offset"),
        ([str(recording), "--duration", "0"], "--duration"),
        ([str(recording), "--start-offset", "100"], "nothing to replay"),
        ([str(recording), "--topics", "clock", "--exclude", "clock"], "nothing to replay"),
        ([str(recording), "--topics", "truth/("], "--topics: invalid regular expression 'truth/('"),
        ([str(recording), "--topics", "truth"], "--topics: regular expression 'truth' matches no key"),
        ([str(recording), "--exclude", "nothing/.*"], "--exclude: regular expression 'nothing/.*' matches no key"),
        ([str(recording), "--remap", "a/b"], "--remap"),
        ([str(recording), "--connect", "nowhere"], "--connect"),
        (["--control", router, "run1"], "--control takes ENDPOINT RUN VERB"),
        (["--control", router, "run1", "jump"], "unknown verb 'jump'"),
        (["--control", router, "run1", "rate"], "rate needs a VALUE"),
        (["--control", router, "run1", "rate", "-1"], "--control rate"),
        (["--control", router, "bad/run", "status"], "run id"),
        (["--control", router, "nobody-here", "status"], "no replay answered"),
    ]
    for argv, named in cases:
        assert swarm(["replay", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert named in err, (argv, err)
