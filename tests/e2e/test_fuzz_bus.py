"""10⁴ random and mutated payloads on every key kind a run's processes read, during a real run.

The fuzzer's session gets past authentication (the run's router is opened without it, as a
client holding credentials would be): so the payloads do reach the world, the agents, the
launcher and the recorder. No process may crash, every payload must be counted by every
process that reads its key, and the run must record exactly what it records alone.
"""

from __future__ import annotations

import collections
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
import zenoh

from beaconswarm.agents import scenario as scn
from beaconswarm.bus import keys, messages, session
from beaconswarm.launcher import runner
from beaconswarm.recordings import digest, reader

N = 10_000
ROBOTS = ("r1", "r2")
AGENTS = ("b1", "b2", "b3", "r1", "r2")


def payload(rng: np.random.Generator) -> bytes:
    """Bytes that no typed decoder of the run accepts: noise, JSON of the wrong shape, or a real
    message with one field of the wrong type or one required field missing."""
    kind = rng.integers(6)
    if kind == 0:
        return rng.bytes(int(rng.integers(0, 200)))
    if kind == 1:  # JSON, but not an object
        return msgspec.json.encode([int(v) for v in rng.integers(-9, 9, int(rng.integers(0, 6)))] if rng.random() < 0.5
                                   else "x" * int(rng.integers(0, 50)))
    if kind == 2:
        depth = int(rng.integers(1, 64))
        return b"[" * depth + b"]" * depth
    base = {"sim_ns": int(rng.integers(0, 10**9)), "tick": int(rng.integers(0, 40)), "agent": "r1", "id": "r1",
            "verb": "crashed", "process": "r1", "src": "b1", "seq": 0, "dst": "r1", "expected": [], "rows": [],
            "published": {}, "kind": "robot", "pid": 1, "receiver": "r1", "messages": [], "links": {}}
    if kind == 3:  # every field of the wrong type
        return msgspec.json.encode({k: {"bad": [v]} for k, v in base.items()})
    if kind == 4:  # required fields missing
        keep = [k for k in base if rng.random() < 0.3 and k not in ("sim_ns", "tick")]
        return msgspec.json.encode({k: base[k] for k in keep})
    raw = msgspec.json.encode(base)  # truncated JSON
    return raw[: int(rng.integers(1, len(raw) - 1))]


def targets(run: str) -> list[tuple[str, str]]:
    """``(key, who reads it)`` for every key kind some process of the small run decodes."""
    k = lambda kind, name=None: keys.key(run, kind, name)  # noqa: E731
    out = [(k(keys.DONE, a), "world") for a in AGENTS]
    out += [(k(keys.HELLO, a), "world+recorder") for a in AGENTS]
    out += [(k(keys.SENSE, r), r) for r in ROBOTS]
    out += [(k(keys.LINKS, a), a) for a in AGENTS]
    out += [(keys.radio(run, "b1", a), a) for a in AGENTS if a != "b1"]
    out += [(k(keys.CLOCK), "launcher"), (k(keys.CONTROL, "crashed"), "launcher"), (k(keys.CONTROL, "rejected"), "launcher")]
    out += [(k(keys.STATS, a), "recorder") for a in AGENTS]
    return out


def content(path: Path, sent: collections.Counter | None = None) -> str:
    """The digest of the recording at ``path`` without the fuzzer's messages (``sent``), and
    with each process's count of malformed messages (its Stats say how many it dropped) zeroed."""
    left = collections.Counter(sent or {})
    kept = []
    for r in reader.records(path):
        if left[(r.key, r.data)] > 0:
            left[(r.key, r.data)] -= 1
            continue
        data = r.data
        if f"/{keys.STATS}/" in r.key:
            data = msgspec.json.encode(msgspec.structs.replace(msgspec.json.decode(data, type=messages.Stats), malformed=0))
        kept.append((r.sim_ns, r.key, data))
    assert sum(left.values()) == 0, "some fuzz payloads were not recorded"
    return digest.digest_of(kept, reader.metadata(path).get("run", {}), reader.attachments(path))


def test_ten_thousand_bad_payloads_crash_nothing_are_all_counted_and_change_nothing(small_scenario, small_run, tmp_path):
    s = scn.load(small_scenario)
    rng = np.random.default_rng(11)
    sent: collections.Counter = collections.Counter()
    started = threading.Event()
    fuzzed = threading.Event()

    def fuzz(endpoint: str, run: str) -> None:
        started.wait(60)
        where = targets(run)
        with session.client(endpoint) as zs:
            publishers = {key: zs.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK) for key, _ in where}
            time.sleep(0.2)  # learn the subscribers before the first put (writer-side filtering)
            for i in range(N):
                key, _ = where[i % len(where)]
                data = payload(rng)
                publishers[key].put(data)
                sent[(key, data)] += 1
        fuzzed.set()

    with session.router() as endpoint:
        run = runner.run_id(s, "f022")
        fuzzer = threading.Thread(target=fuzz, args=(endpoint, run), daemon=True)
        fuzzer.start()
        result = runner.execute(s, tmp_path / "fuzzed.mcap", connect=endpoint, nonce="f022", realtime=True,
                                on_started=lambda pids: started.set())
    fuzzer.join(30)
    assert fuzzed.is_set(), "the fuzzer did not get through its payloads during the run"
    assert result.problems() == [] and result.failures == [] and result.stopped == "completed"

    # Every payload counted once by every process that reads its key.
    readers: collections.Counter = collections.Counter()
    for (key, _), n in sent.items():
        who = dict(targets(run))[key]
        for process in who.split("+"):
            readers[process] += n
    stats = {m.process: m.malformed for key, _, _, m in reader.messages(tmp_path / "fuzzed.mcap")
             if "/stats/" in key and m is not None}
    summary = reader.metadata(tmp_path / "fuzzed.mcap")["recorder"]
    for process in ("world", "launcher", *AGENTS):
        assert stats[process] == readers[process], process
    on = lambda kind: sum(n for (k, _), n in sent.items() if f"/{kind}/" in k)  # noqa: E731
    assert int(summary["malformed_stats"]) == on(keys.STATS) and int(summary["rejected"]) == on(keys.HELLO)
    assert summary["complete"] == "true"

    assert content(tmp_path / "fuzzed.mcap", sent) == content(small_run)
