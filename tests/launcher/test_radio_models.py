"""The radio models in whole runs on the in-process transport (and one over real processes):
every decision recorded, counted against what was sent and what the models predict.

The ``chirp`` plug-in (``tests/plugins/chirp.py``, copied beside each scenario as a user keeps
one) sends a known number of messages of known size every tick.
"""

from __future__ import annotations

import math
import shutil
from collections import Counter
from pathlib import Path

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.bus import channel, keys, messages, radio
from beaconswarm.launcher import testing
from beaconswarm.recordings import inspect, reader
from beaconswarm.recordings.digest import digest

PLUGIN = Path(__file__).parents[1] / "plugins" / "chirp.py"

HEAD = """
name = "{name}"
seed = {seed}
dt = 0.1
duration = {duration}
plugins = ["chirp"]
mission = [[0, 0], [100, 0], [100, 20], [0, 20]]

[[beacons]]
id = "b1"
position = [1.0, 10.0]
behaviour = {{kind = "listen"}}
"""

ROBOT = """
[[robots]]
id = "{id}"
pose = [{x}, {y}, 0.0]
localize = false
behaviour = {{kind = "chirp", {params}}}
"""


def scenario(folder: Path, name: str, robots: list[dict], radio_toml: str, duration: float = 5.0, seed: int = 1) -> Path:
    shutil.copy(PLUGIN, folder / "chirp.py")
    text = HEAD.format(name=name, seed=seed, duration=duration)
    for r in robots:
        text += ROBOT.format(**r)
    path = folder / f"{name}.toml"
    path.write_text(text + radio_toml)
    return path


def records(path: Path, kind: str) -> list:
    out = []
    for r in reader.records(path):
        if keys.split(r.key)[1] == kind:
            out.append(msgspec.json.decode(r.data, type=messages.message_type(kind)))
    return out


def decisions(path: Path, receiver: str = "b1") -> list[tuple[int, str, int, str | None]]:
    """(tick, src, seq, reason or None) of every decision ``receiver`` took."""
    out = []
    for report in records(path, keys.CHANNEL):
        if report.receiver == receiver:
            out += [(report.tick, src, seq, None) for src, seq, _c, _at in report.delivered]
            out += [(report.tick, src, seq, reason) for src, seq, reason in report.dropped]
    return out


PROPAGATION = """
[radio.propagation]
exponent = 3.0
shadowing = 2.0
decorrelation = 0.3
"""


@pytest.fixture(scope="module")
def moving(tmp_path_factory) -> Path:
    """A robot driving away from a beacon at 3 m/s, four messages a tick, for 30 s."""
    folder = tmp_path_factory.mktemp("moving")
    path = scenario(folder, "moving", [dict(id="r1", x=1.5, y=10.0, params='velocity = [3.0, 0.0], per_tick = 4, pad = 60')],
                    PROPAGATION, duration=30.0)
    return Path(testing.run(path, folder / "moving.mcap").path)


def test_a_moving_robots_delivery_ratio_falls_with_distance_as_its_snr_says(moving):
    """Every decision at the beacon against the SNR of its link in the row the world sent: the
    delivered count equals the sum of 1 - PER(snr, bits) within the 99 % band of that sum, and
    the ratio falls from the near third of the path to the far third."""
    rows = {row.tick: row for row in records(moving, keys.LINKS) if row.agent == "b1"}
    bits = {m.seq: channel.message_bits(m.body) for m in records(moving, keys.RADIO)}
    prop = sc.Propagation(exponent=3.0, shadowing=2.0, decorrelation=0.3)
    p, delivered, by_tick = [], [], []
    for tick, src, seq, reason in decisions(moving):
        snr = rows[tick].links[src].snr
        p.append(1.0 - float(radio.packet_error_rate(prop.curve, snr, bits[seq], snr50_db=prop.snr50,
                                                      slope_db=prop.slope, reference_bits=prop.reference_bits)))
        delivered.append(reason is None)
        by_tick.append(tick)
        assert reason in (None, channel.ERROR_REASON)
    p, delivered, by_tick = np.array(p), np.array(delivered), np.array(by_tick)
    assert len(p) >= 1000
    assert abs(delivered.sum() - p.sum()) <= 2.576 * math.sqrt((p * (1 - p)).sum()) + 1
    thirds = np.array_split(np.argsort(by_tick, kind="stable"), 3)
    ratios = [delivered[t].mean() for t in thirds]
    assert ratios[0] > 0.9 and ratios[2] < 0.1 and ratios[0] > ratios[1] > ratios[2], ratios


def test_the_per_link_table_counts_every_decision(moving):
    summary = inspect.summarize(moving)
    (link,) = [link for link in summary["links"] if link["src"] == "r1" and link["dst"] == "b1"]
    made = decisions(moving)
    assert link["sent"] == len(made)
    assert link["delivered"] == sum(r is None for *_, r in made)
    assert link["dropped"] == dict(Counter(r for *_, r in made if r is not None))
    sizes = {m.seq: channel.message_bits(m.body) for m in records(moving, keys.RADIO)}
    assert link["bits"] == sum(sizes[seq] for _t, _s, seq, _r in made)
    assert link["mean_latency"] == 1.0  # decided the tick after it was sent, delivered at once
    text = inspect.format_links(summary)
    assert "r1" in text and f"{link['sent']:>7}" in text


def test_an_override_beats_the_global_model_for_its_link_only(tmp_path):
    toml = """
[radio]
loss = {model = "bernoulli", p = 0.4}
[[radio.links]]
src = ["r1"]
dst = ["b1"]
loss = {model = "none"}
"""
    robots = [dict(id="r1", x=2.0, y=10.0, params='to = "b1", per_tick = 5'),
              dict(id="r2", x=3.0, y=10.0, params='per_tick = 5')]
    path = testing.run(scenario(tmp_path, "override", robots, toml, duration=20.0, seed=3), tmp_path / "o.mcap").path
    made = decisions(Path(path))
    mine = [r for _t, src, _q, r in made if src == "r1"]
    theirs = [r for _t, src, _q, r in made if src == "r2"]
    assert len(mine) == len(theirs) == 1000
    assert mine.count(None) == 1000
    lost = sum(r == channel.LOSS_REASON for r in theirs) / len(theirs)
    assert abs(lost - 0.4) <= 2.576 * math.sqrt(0.24 / 1000) + 1e-3
    # the reverse direction and the other receivers keep the global model
    others = [r for _t, src, _q, r in decisions(Path(path), "r2") if src == "r1"]
    assert len(others) == 0  # r1 unicasts to b1 only
    heard_by_r1 = [r for _t, src, _q, r in decisions(Path(path), "r1") if src == "r2"]
    assert abs(sum(r == channel.LOSS_REASON for r in heard_by_r1) / len(heard_by_r1) - 0.4) <= 2.576 * math.sqrt(0.24 / 1000) + 1e-3


def test_queue_drops_are_the_fifos_and_delays_add_to_delivery(tmp_path):
    """Three messages a tick through a sender FIFO of 1600 bits per tick and 2 waiting: the
    recorded ``queue`` drops are those of :func:`bus.radio.queue_delays` on the recorded sizes,
    and each delivered message arrives its queue wait after the next tick."""
    toml = "\n[radio.capacity]\nbits_per_tick = 1600\nqueue = 2\n"
    robots = [dict(id="r1", x=2.0, y=10.0, params='to = "b1", per_tick = 3, pad = 40')]
    path = Path(testing.run(scenario(tmp_path, "queue", robots, toml, duration=4.0), tmp_path / "q.mcap").path)
    sent = sorted((m.seq, m.tick, channel.message_bits(m.body)) for m in records(path, keys.RADIO))
    waits = radio.queue_delays([t for _s, t, _b in sent], [b for *_, b in sent], 1600, 2)
    expected_drops = {seq for (seq, _t, _b), w in zip(sent, waits) if w < 0}
    assert expected_drops  # the load (3 x ~700 bits a tick) overflows it
    made = {seq: r for _t, _src, seq, r in decisions(path)}
    assert {seq for seq, r in made.items() if r == channel.QUEUE_REASON} == expected_drops & set(made)
    due = {seq: at for report in records(path, keys.CHANNEL) for _src, seq, _c, at in report.delivered}
    for (seq, tick, _b), w in zip(sent, waits):
        if seq in due:
            assert due[seq] == tick + 1 + w


def test_an_agent_out_of_energy_stops_transmitting_and_it_is_recorded(tmp_path):
    """Appendix A's costs: the ledger holds gamma b + beta b d^2 per message sent, eta b per
    message heard; the robot runs out at the tick its budget says, then every message is
    dropped ``energy`` and ``control/energy`` names it once."""
    budget = 0.004
    toml = f"\n[radio.energy]\nbudget = {budget}\n"
    robots = [dict(id="r1", x=3.0, y=10.0, params='to = "b1", pad = 200')]
    path = Path(testing.run(scenario(tmp_path, "energy", robots, toml, duration=6.0), tmp_path / "e.mcap").path)
    e = sc.Energy(budget=budget)
    sent = sorted((m.seq, channel.message_bits(m.body)) for m in records(path, keys.RADIO))
    cost = [e.gamma * b + e.beta * b * 2.0 ** 2 for _s, b in sent]  # the robot is 2 m from b1
    spent = np.cumsum(cost)
    n_sent = int(np.searchsorted(spent, budget, side="left")) + 1  # the message that reaches the budget is sent
    made = {seq: r for _t, _src, seq, r in decisions(path)}
    assert [r for seq, r in sorted(made.items())][:n_sent] == [None] * n_sent
    assert set(r for seq, r in made.items() if seq >= n_sent) == {channel.ENERGY_REASON}
    # b1 pays eta b for hearing each message, a little less than r1 pays for sending it: it runs
    # out a message later (it sends nothing, so nothing of its own is dropped)
    heard = np.cumsum([e.eta * b for _s, b in sent[:n_sent]])
    controls = [c.process for c in records(path, keys.CONTROL) if c.verb == "energy"]
    assert controls == (["r1", "b1"] if heard[-1] >= budget else ["r1"])
    summary = inspect.summarize(path)["energy"]
    ledger = summary["agents"]
    assert ledger["r1"]["tx"] == pytest.approx(spent[n_sent - 1], rel=1e-12)
    assert ledger["b1"]["rx"] == pytest.approx(heard[-1], rel=1e-12)
    assert ledger["r1"]["bits_tx"] == sum(b for _s, b in sent[:n_sent])
    assert summary["depleted"] == sorted(controls)


ALL_MODELS = {
    "propagation": PROPAGATION,
    "capacity": "\n[radio.capacity]\nbits_per_tick = 1200\nqueue = 1\nreceive_bits_per_tick = 2000\n",
    "jitter": "\n[radio.jitter]\ndistribution = \"geometric\"\np = 0.4\nmax = 5\n",
    "collisions": "\n[radio.collisions]\nper_contender = 0.3\n",
    "energy": "\n[radio.energy]\nbudget = 0.002\n",
    "override": "\n[[radio.links]]\nsrc = [\"r1\"]\ndst = [\"b1\", \"r2\"]\nsymmetric = true\nlatency = 2\nloss = {model = \"gilbert_elliott\", p_gb = 0.2, p_bg = 0.3}\n",
}


@pytest.mark.parametrize("model", sorted(ALL_MODELS))
def test_same_digest_twice_for_every_model(tmp_path, model):
    robots = [dict(id="r1", x=2.0, y=10.0, params='velocity = [3.0, 0.0], per_tick = 2, pad = 50'),
              dict(id="r2", x=2.0, y=12.0, params='to = "b1", pad = 30')]
    path = scenario(tmp_path, model, robots, ALL_MODELS[model], duration=3.0, seed=9)
    first = testing.run(path, tmp_path / "1.mcap")
    second = testing.run(path, tmp_path / "2.mcap")
    assert digest(Path(first.path)) == digest(Path(second.path))
    without = testing.run(scenario(tmp_path, model, robots, "", duration=3.0, seed=9), tmp_path / "0.mcap")
    assert digest(Path(without.path)) != digest(Path(first.path))  # the model changed what happened
    assert len(decisions(Path(first.path))) == len(decisions(Path(without.path))) > 50


#: The digests of shipped scenarios on the in-process runtime, recorded before the radio models
#: existed (commit df59c30): a scenario without them must decide and record exactly as before.
RANGE_DISK_DIGESTS = {
    "demo": "0a5ed0cc3a0b9e2e864e3d5da1daeea7a1aa27fbb8751f8a5ad08bf2535f1da9",
    "lossy": "fad36287efeabd820cbd0db385dcd482954a393d640c192114e20976ef66b131",
}


@pytest.mark.parametrize("name", sorted(RANGE_DISK_DIGESTS))
def test_a_range_disk_scenario_records_what_it_recorded_before_the_models(tmp_path, name):
    view = testing.run(name, tmp_path / f"{name}.mcap")
    assert digest(Path(view.path)) == RANGE_DISK_DIGESTS[name]


def test_models_over_real_processes_give_the_in_process_digest(tmp_path):
    """One agent per process over Zenoh: the sizes ride in each Done, the verdicts in each row."""
    robots = [dict(id="r1", x=2.0, y=10.0, params='velocity = [3.0, 0.0], per_tick = 3, pad = 50'),
              dict(id="r2", x=2.0, y=12.0, params='to = "b1", pad = 30')]
    toml = PROPAGATION + ALL_MODELS["capacity"] + ALL_MODELS["collisions"] + "\n[radio.energy]\nbudget = 0.01\n"
    path = scenario(tmp_path, "real", robots, toml, duration=3.0, seed=2)
    inproc = testing.run(path, tmp_path / "in.mcap")
    real = testing.run(path, tmp_path / "real.mcap", inproc=False)
    assert digest(Path(real.path)) == digest(Path(inproc.path))
    summary = inspect.summarize(Path(real.path))
    assert summary["control_plane"]["missing"] == {}
    assert {"queue", "collision"} <= set(summary["radio"]["dropped"])
