"""The run's router authenticates every client and enforces the ACL (real router, real sessions)."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from beaconswarm.bus import access as acl
from beaconswarm.bus import keys, session

RUN = "acl-s1-0badcafe"
AGENTS = ["b1", "r1", "observer"]  # an agent may be called like a role: it is not that role


def _open(connect, timeout_ms: int = 2000) -> zenoh.Session:
    conf = session.config(mode="client", connect=connect)
    conf.insert_json5("connect/timeout_ms", str(timeout_ms))
    return zenoh.open(conf)


class Heard:
    """What one session received on ``key_expr``, and a way to wait for a sentinel key."""

    def __init__(self, zs: zenoh.Session, key_expr: str) -> None:
        self.keys: list[str] = []
        self._got = threading.Condition()
        self._sub = zs.declare_subscriber(key_expr, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._got:
            self.keys.append(str(sample.key_expr))
            self._got.notify_all()

    def clear(self) -> None:
        with self._got:
            self.keys.clear()

    def wait_for(self, key: str, timeout: float = 5.0) -> bool:
        with self._got:
            return self._got.wait_for(lambda: key in self.keys, timeout)


@pytest.fixture(scope="module")
def run():
    access = acl.Access(RUN, AGENTS)
    with session.router(access=access.router_settings()) as endpoint:
        sessions = {name: _open(access.link(endpoint, name)) for name in ("recorder", "world", "launcher")}
        sessions.update({name: _open(access.agent_link(endpoint, name)) for name in AGENTS})
        recorded = Heard(sessions["recorder"], keys.wildcard(RUN))
        time.sleep(0.3)  # let the subscriptions reach the publishers (writer-side filtering)
        yield access, endpoint, sessions, recorded
        for zs in sessions.values():
            zs.close()


def _said(recorded: Heard, zs: zenoh.Session, forged: list[str], sentinel: str, by: zenoh.Session | None = None) -> list[str]:
    """Put every key of ``forged`` then ``sentinel`` from ``zs`` (or the sentinel from ``by``);
    which forged ones were recorded."""
    recorded.clear()
    for key in forged:
        zs.put(key, b"{}")
    if by is not None:
        time.sleep(0.2)  # two sessions' puts are not ordered: give the forged ones a head start
    (by or zs).put(sentinel, b"{}")
    assert recorded.wait_for(sentinel), f"the allowed put on {sentinel} was not recorded"
    return [key for key in forged if key in recorded.keys]


def test_a_client_without_the_runs_credentials_cannot_connect(run):
    access, endpoint, _, _ = run
    with pytest.raises(zenoh.ZError):
        _open(endpoint)  # anonymous
    with pytest.raises(zenoh.ZError):
        _open(acl.Link(endpoint, access.agent_link(endpoint, "b1").user, "not-the-password"))
    with pytest.raises(zenoh.ZError):
        _open(acl.Link(endpoint, "agent.intruder", "guess"))


def test_an_agent_publishes_only_on_its_own_keys(run):
    _, _, sessions, recorded = run
    k = lambda kind, name=None: keys.key(RUN, kind, name)  # noqa: E731
    forged = [k(keys.DONE, "r1"), k(keys.HELLO, "zz"), k(keys.STATS, "world"), k(keys.CONTROL, "stop"),
              k(keys.CLOCK), k(keys.SENSE, "b1"), k(keys.TRUTHS), keys.radio(RUN, "r1"), keys.radio(RUN, "r1", "b1"),
              k(keys.STATE, "r1"), k(keys.JOIN, "b9")]
    assert _said(recorded, sessions["b1"], forged, k(keys.DONE, "b1")) == []
    own = [k(keys.STATE, "b1"), k(keys.EVENT, "b1"), keys.radio(RUN, "b1"), keys.radio(RUN, "b1", "r1"), k(keys.HELLO, "b1")]
    assert sorted(_said(recorded, sessions["b1"], own, k(keys.STATS, "b1"))) == sorted(own)


def test_only_the_launcher_may_stop_the_run(run):
    _, _, sessions, recorded = run
    stop = keys.key(RUN, keys.CONTROL, "stop")
    assert _said(recorded, sessions["world"], [stop], keys.key(RUN, keys.CONTROL, "end")) == []
    assert _said(recorded, sessions["r1"], [stop], keys.key(RUN, keys.STATE, "r1")) == []
    assert _said(recorded, sessions["launcher"], [], stop) == []  # the sentinel itself got through


def test_an_agent_hears_only_what_the_protocol_sends_it(run):
    _, _, sessions, recorded = run
    # More than it may: the router sends nothing for it (within the session, Zenoh still hands it
    # what arrives for the session's other subscriptions).
    everything = Heard(sessions["b1"], keys.wildcard(RUN))
    truths = Heard(sessions["b1"], keys.key(RUN, keys.TRUTHS))
    others = Heard(sessions["b1"], keys.key(RUN, keys.SENSE, "r1"))
    mine = Heard(sessions["b1"], keys.key(RUN, keys.SENSE, "b1"))
    radio = Heard(sessions["b1"], keys.wildcard(RUN, keys.RADIO))
    time.sleep(0.3)
    world = sessions["world"]
    for key in (keys.key(RUN, keys.SENSE, "r1"), keys.key(RUN, keys.TRUTHS), keys.key(RUN, keys.LINKS, "r1")):
        world.put(key, b"{}")
    own = keys.key(RUN, keys.SENSE, "b1")
    world.put(own, b"{}")
    broadcast = keys.radio(RUN, "r1")
    sessions["r1"].put(broadcast, b"{}")
    assert mine.wait_for(own) and radio.wait_for(broadcast)
    assert recorded.wait_for(keys.key(RUN, keys.TRUTHS)) and recorded.wait_for(keys.key(RUN, keys.SENSE, "r1"))
    assert sorted(everything.keys) == sorted([own, broadcast]) and truths.keys == [] and others.keys == []
    assert mine.keys == [own] and radio.keys == [broadcast]


def test_a_joiner_speaks_for_new_agents_but_not_for_the_ones_known_at_the_start(run):
    access, endpoint, _, recorded = run
    zs = _open(access.joiner(endpoint))
    try:
        time.sleep(0.3)
        forged = [keys.key(RUN, keys.DONE, "b1"), keys.radio(RUN, "r1"), keys.key(RUN, keys.STATS, "world")]
        assert _said(recorded, zs, forged, keys.key(RUN, keys.DONE, "b1.1")) == []
        # It talks to the agents known at the start, and hears what is sent to it, not to them.
        to_b1 = Heard(run[2]["b1"], keys.radio_to(RUN, "b1")[1])
        mine = Heard(zs, keys.radio_to(RUN, "b1.1")[1])
        theirs = Heard(zs, keys.radio_to(RUN, "b1")[1])
        time.sleep(0.3)
        zs.put(keys.radio(RUN, "b1.1", "b1"), b"{}")
        run[2]["r1"].put(keys.radio(RUN, "r1", "b1"), b"{}")
        run[2]["r1"].put(keys.radio(RUN, "r1", "b1.1"), b"{}")
        assert to_b1.wait_for(keys.radio(RUN, "b1.1", "b1")) and mine.wait_for(keys.radio(RUN, "r1", "b1.1"))
        assert to_b1.wait_for(keys.radio(RUN, "r1", "b1"))
        assert keys.radio(RUN, "r1", "b1") not in theirs.keys  # (its own put it sees in its own session)
    finally:
        zs.close()


def test_the_observer_reads_everything_and_writes_nothing(run, tmp_path):
    access, endpoint, sessions, recorded = run
    path = acl.write_private(tmp_path / "run.json5", access.observer_config(endpoint))
    assert path.stat().st_mode & 0o777 == 0o600
    zs = zenoh.open(zenoh.Config.from_file(str(path)))  # what a user's own tool does with the file
    try:
        heard = Heard(zs, keys.wildcard(RUN))
        time.sleep(0.3)
        truth = keys.key(RUN, keys.TRUTHS)
        sessions["world"].put(truth, b"{}")
        assert heard.wait_for(truth)
        forged = [keys.key(RUN, keys.CONTROL, "stop"), keys.key(RUN, keys.DONE, "b1"), keys.key(RUN, keys.VIZ, "x")]
        assert _said(recorded, zs, forged, keys.key(RUN, keys.STATE, "r1"), by=sessions["r1"]) == []
    finally:
        zs.close()


def test_no_secret_is_in_the_credentials_repr_or_the_acl():
    access = acl.Access(RUN, AGENTS)
    link = access.agent_link("tcp/127.0.0.1:1", "b1")
    assert link.password and link.password not in repr(link) and link.password not in str(link)
    assert link.password not in json.dumps(acl.acl(access))


def test_an_agent_called_like_a_role_has_an_agents_rights_only(run):
    _, _, sessions, recorded = run
    agent = sessions["observer"]
    forged = [keys.key(RUN, keys.DONE, "b1"), keys.key(RUN, keys.CONTROL, "stop")]
    assert _said(recorded, agent, forged, keys.key(RUN, keys.DONE, "observer")) == []
    snoop = Heard(agent, keys.key(RUN, keys.TRUTHS))
    time.sleep(0.3)
    sessions["world"].put(keys.key(RUN, keys.TRUTHS), b"{}")
    assert recorded.wait_for(keys.key(RUN, keys.TRUTHS)) and snoop.keys == []
