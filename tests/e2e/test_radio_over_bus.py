"""The radio over real processes: every recorded channel decision is the channel model's, none
crosses beyond range, every transmission gets its decisions, and the control plane loses nothing."""

import collections
import math

import pytest

from beaconswarm.bus import channel
from beaconswarm.agents import scenario as scn
from beaconswarm.recordings import reader


@pytest.fixture(scope="module")
def recording(small_run, small_scenario):
    s = scn.load(small_scenario)
    by_kind = collections.defaultdict(list)
    counts = collections.Counter()
    for key, sim_ns, _, message in reader.messages(small_run):
        assert message is not None, key
        by_kind[key.split("/")[2]].append((key, message))
        counts[key] += 1
    return s, by_kind, counts


def test_every_recorded_decision_is_the_channel_models(recording):
    s, by_kind, _ = recording
    rows = {(m.agent, m.tick): m.links for _, m in by_kind["links"]}
    sent = {(m.src, m.seq): m for _, m in by_kind["radio"]}
    reasons = collections.Counter()
    delivered = 0
    for _, report in by_kind["channel"]:
        row = rows.get((report.receiver, report.tick), {})
        for src, seq, copies, at in report.delivered:
            decision = channel.decide(s.seed, src, report.receiver, seq, row.get(src, channel.OUT_OF_RANGE))
            assert decision.delivered and decision.copies == copies
            assert at == report.tick + decision.deliver_tick_offset
            assert (src, seq) in sent
            delivered += 1
        for src, seq, reason in report.dropped:
            decision = channel.decide(s.seed, src, report.receiver, seq, row.get(src, channel.OUT_OF_RANGE))
            assert not decision.delivered and decision.reason == reason
            reasons[reason] += 1
    # The small scenario exercises each kind of decision.
    assert delivered > 0 and reasons["loss"] > 0 and reasons["out_of_range"] > 0


def test_every_transmission_is_decided_once_by_each_addressee(recording):
    s, by_kind, _ = recording
    agents = scn.agent_ids(s)
    final = scn.n_ticks(s)
    decided = collections.Counter()
    for _, report in by_kind["channel"]:
        for src, seq, *_ in report.delivered:
            decided[(src, seq, report.receiver)] += 1
        for src, seq, _ in report.dropped:
            decided[(src, seq, report.receiver)] += 1
    expected = collections.Counter()
    for _, message in by_kind["radio"]:
        if message.tick == final:
            continue  # sent in the last tick: no later tick exists to receive it
        for receiver in agents:
            if receiver != message.src and message.dst in ("*", receiver):
                expected[(message.src, message.seq, receiver)] += 1
    assert decided == expected


def test_no_message_is_delivered_beyond_radio_range(recording):
    s, by_kind, _ = recording
    positions = {(b.id, t): b.position for b in s.beacons for t in range(scn.n_ticks(s) + 1)}
    for _, truths in by_kind["truths"]:
        for truth in truths.each():
            positions[(truth.id, truth.tick)] = truth.pose[:2]
    checked = 0
    for _, report in by_kind["channel"]:
        for src, seq, *_ in report.delivered:
            a, b = positions[(src, report.tick)], positions[(report.receiver, report.tick)]
            assert math.dist(a, b) <= s.radio.range + 1e-9
            checked += 1
        for src, seq, reason in report.dropped:
            if reason == "out_of_range":
                a, b = positions[(src, report.tick)], positions[(report.receiver, report.tick)]
                assert math.dist(a, b) > s.radio.range - 1e-9
    assert checked > 0


def test_control_plane_published_equals_recorded(recording):
    s, by_kind, counts = recording
    stats = {m.process: m for _, m in by_kind["stats"]}
    assert set(stats) == set(scn.agent_ids(s)) | {"world", "launcher"}
    for process, message in stats.items():
        assert message.malformed == 0
        for key, published in message.published.items():
            assert counts[key] == published, (process, key)
    # Everything recorded (but the stop protocol's own messages) was accounted for by some Stats.
    accounted = {key for m in stats.values() for key in m.published}
    unaccounted = {k for k in counts if k not in accounted and k.split("/")[2] not in ("stats", "control")}
    assert unaccounted == set()
