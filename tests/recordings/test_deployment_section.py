"""The ``deployment`` section of ``swarm inspect`` on synthetic recordings of known content.

The designs in these recordings are real outputs of ``design_candidate``, so the offline
re-verification passes; every number is checked against a value computed here; tampering with
one candidate, one decided value or one join is caught.
"""

import importlib.util
import json
import math
import typing
from pathlib import Path

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import polygon
from beaconswarm.agents.deployment.design import design_candidate
from beaconswarm.agents.deployment.params import VARIANCE_CAP
from beaconswarm.agents.deployment.quality import point_variance
from beaconswarm.bus import codec, keys, messages
from beaconswarm.agents.deployment.consensus import agreed_value
from beaconswarm.recordings.deployment import section
from beaconswarm.recordings.digest import digest
from beaconswarm.recordings.inspect import format_summary, summarize
from beaconswarm.recordings.writer import RecordingWriter

# the synthetic-message encoder of the inspect tests, this folder's sibling module
_spec = importlib.util.spec_from_file_location("_inspect_tests", Path(__file__).with_name("test_inspect.py"))
_inspect_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_inspect_tests)
make = _inspect_tests.make

RUN = "deploy-s1"
S = 100_000_000  # one tick of 0.1 s in ns
D_MAX = 0.25
SEPARATION = D_MAX / math.sqrt(3.0)
BEARING_VAR = 0.001
ANCHOR_VAR = 1e-4
PER_SIDE = 20
THRESHOLD = 0.002
MISSION = np.asarray(polygon.UNIT_SQUARE, dtype=float)
ANCHORS = {
    "b1": (0.5 - D_MAX / 2, 0.5 - D_MAX * math.sqrt(3) / 6),
    "b2": (0.5 + D_MAX / 2, 0.5 - D_MAX * math.sqrt(3) / 6),
    "b3": (0.5, 0.5 + D_MAX * math.sqrt(3) / 3),
}
CARRY_OFFSETS = {"b1.1": (0.003, 0.004), "b2.1": (0.0, -0.002)}  # where the robot really dropped them
BELIEF_OFFSETS = {"b1.1": (0.001, 0.002), "b2.1": (-0.003, 0.0)}  # final belief - true position


def scenario_toml(placement: str = "direct", deployment: bool = True, explicit_behaviour: bool = False) -> bytes:
    lines = ['name = "deploy"', "seed = 1", "dt = 0.1", "duration = 10.0",
             "mission = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]"]
    for beacon_id, (x, y) in ANCHORS.items():
        lines += ["[[beacons]]", f'id = "{beacon_id}"', f"position = [{x!r}, {y!r}]", f"variance = {ANCHOR_VAR!r}"]
        if explicit_behaviour:
            lines.append('behaviour = {kind = "position_server"}')
    if placement == "carried":
        lines += ["[[robots]]", 'id = "r1"', "pose = [0.5, 0.5, 0.0]", 'behaviour = {kind = "path_follower"}']
    lines += ["[sensors]", f"bearing_var = {BEARING_VAR!r}"]
    if deployment:
        lines += ["[deployment]", "algorithm = 5", f"d_max = {D_MAX!r}", f"threshold = {THRESHOLD!r}",
                  f"per_side = {PER_SIDE}", f'placement = "{placement}"']
        if placement == "carried":
            lines += ["[[deployment.deployers]]", 'id = "r1"']
    return ("\n".join(lines) + "\n").encode()


def ulp(value: float) -> float:
    return float(np.nextafter(value, np.inf))


class Run:
    """A synthetic deployment run: the events a designer network would record, and what it means."""

    def __init__(self, placement: str = "direct", tamper: str | None = None):
        self.placement, self.tamper = placement, tamper
        self.rows: list[tuple[str, int, bytes]] = []
        self.belief = {b: np.array(p) for b, p in ANCHORS.items()}
        self.cov = {b: ANCHOR_VAR * np.eye(2) for b in ANCHORS}
        self.truth = dict(ANCHORS)
        self.hops = {b: 0 for b in ANCHORS}
        self.rounds: list[int] = []
        self.agreed: dict[str, tuple[float, float]] = {}
        self.n_designs = self.n_decided = 0

    def event(self, tick: int, agent: str, kind: str, data: dict) -> None:
        self.rows.append((keys.key(RUN, keys.EVENT, agent), tick * S,
                          make(messages.Event, sim_ns=tick * S, tick=tick, agent=agent, kind=kind, data=data)))

    def localized(self, tick, beacon, position, cov, hops, triplet, round_=0):
        self.belief[beacon], self.cov[beacon], self.hops[beacon] = np.asarray(position), np.asarray(cov), hops
        self.event(tick, beacon, "localized" if round_ == 0 else "refined", {
            "position": [float(v) for v in position], "covariance": np.asarray(cov, dtype=float).ravel().tolist(),
            "hops": hops, "triplet": triplet, "anchor": not triplet, "round": round_})

    def design(self, tick, me, task, attempt, separation=SEPARATION):
        a, b, c = task.split("|")
        partner = b if me == a else a
        ids = [me, partner, c]
        triplet = np.array([self.belief[i] for i in ids])
        covs = np.array([self.cov[i] for i in ids])
        taken = np.array(list(self.belief.values()))
        d = design_candidate(triplet, covs, taken, MISSION, D_MAX, BEARING_VAR, separation, 5)
        candidate = None if d.position is None else d.position.tolist()
        recorded = candidate
        if self.tamper == "candidate" and me == "b2" and task == "b1|b2|b3":
            recorded = [ulp(candidate[0]), candidate[1]]
        self.event(tick, me, "design", {
            "task": task, "attempt": attempt, "partner": partner, "third": c, "triplet": triplet.tolist(),
            "covariances": covs.reshape(3, 4).tolist(), "taken": taken.tolist(), "separation": separation,
            "algorithm": 5, "d_max": D_MAX, "bearing_var": BEARING_VAR, "candidate": recorded,
            "objective": None if d.position is None else d.objective})
        self.n_designs += 1
        return candidate

    def agree(self, tick, task, attempt, rounds=(3, 5)):
        """Both designers design, then both decide (with these consensus rounds)."""
        a, b, _c = task.split("|")
        own = {a: self.design(tick, a, task, attempt), b: self.design(tick, b, task, attempt)}
        for (me, peer), n in zip(((a, b), (b, a)), rounds):
            value = list(agreed_value(me, peer, own[me], own[peer]))
            if self.tamper == "decided" and me == b and task == "b1|b2|b3":
                value = [value[0], ulp(value[1])]
            self.event(tick + n, me, "decided", {"task": task, "attempt": attempt, "partner": peer, "value": value,
                                                 "own": own[me], "peer": own[peer], "rounds": n})
            self.rounds.append(n)
            self.n_decided += 1
        # the canonical average, computed independently of the section's helper
        lo, hi = own[a], own[b]
        self.agreed[f"{task}#{attempt}"] = ((lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5)
        return self.agreed[f"{task}#{attempt}"]

    def place(self, tick, task, attempt, beacon, hops):
        a, b, c = task.split("|")
        key = f"{task}#{attempt}"
        point = self.agreed[key]
        radius = 10.0 if self.tamper == "radius" and beacon == "b2.1" else SEPARATION
        self.event(tick, a, "claim", {"key": key, "task": task, "attempt": attempt, "position": list(point),
                                      "separation": radius, "voters": [b, c]})
        robot = "r1" if self.placement == "carried" else ""
        self.event(tick + 2, a, "placed", {"key": key, "task": task, "attempt": attempt, "position": list(point),
                                           "beacon": beacon, "designers": [a, b], "placement": self.placement,
                                           "robot": robot})
        true = point
        if self.placement == "carried":
            true = (point[0] + CARRY_OFFSETS[beacon][0], point[1] + CARRY_OFFSETS[beacon][1])
        if self.tamper == "join" and beacon == "b1.1":
            true = (ulp(true[0]), true[1])
        self.truth[beacon] = true
        self.rows.append((keys.key(RUN, keys.JOIN, beacon), (tick + 3) * S, make(
            messages.Join, sim_ns=(tick + 3) * S, tick=tick + 3, id=beacon, kind="beacon", behaviour="designer",
            parent=robot or a, spec={}, pose=(true[0], true[1], 0.0))))
        # a first fix, then (for b1.1) a refined one: the final belief is the last
        dx, dy = BELIEF_OFFSETS[beacon]
        self.localized(tick + 4, beacon, (true[0] + 0.01, true[1]), np.diag([3e-4, 4e-4]), hops, [a, b, c])
        if beacon == "b1.1":
            self.localized(tick + 6, beacon, (true[0] + dx, true[1] + dy), np.array([[2e-4, 1e-5], [1e-5, 3e-4]]),
                           hops, [a, b, c], round_=1)
        else:
            self.localized(tick + 4, beacon, (true[0] + dx, true[1] + dy), np.diag([5e-4, 5e-4]), hops, [a, b, c])

    def radio(self, tick, src, dst, seq, body: dict):
        key = keys.radio(RUN, src, dst)
        raw = msgspec.Raw(msgspec.json.encode(body))
        self.rows.append((key, tick * S, make(messages.Radio, sim_ns=tick * S, src=src, seq=seq, tick=tick, dst=dst,
                                              body=raw)))

    def report(self, tick, receiver, delivered=(), dropped=()):
        self.rows.append((keys.key(RUN, keys.CHANNEL, receiver), tick * S, make(
            messages.ChannelReport, sim_ns=tick * S, tick=tick, receiver=receiver, delivered=list(delivered),
            dropped=list(dropped))))

    def build(self):
        for beacon_id, p in ANCHORS.items():
            self.localized(0, beacon_id, p, ANCHOR_VAR * np.eye(2), 0, [])
        offer = {"type": "offer", "task": "b1|b2|b3", "attempt": 0, "separation": SEPARATION, "value": [0.5, 0.3],
                 "have_yours": False, "know_you_have_mine": False}
        # delivered before its transmission is in the file: order must not matter
        self.report(1, "b1", delivered=[("b2", 20, 1, 2)])
        for seq in (10, 11, 12):
            self.radio(1, "b1", "b2", seq, offer)
        for seq in (20, 21):
            self.radio(1, "b2", "b1", seq, offer)
        self.radio(1, "b1", "*", 13, {"type": "announce", "position": [0.1, 0.2], "covariance": None, "hops": 0})
        self.radio(1, "b3", "b1", 0, {"type": "vote", "key": "x", "ok": True})
        self.report(2, "b2", delivered=[("b1", 10, 1, 2), ("b1", 11, 2, 2), ("b1", 13, 1, 2)], dropped=[("b1", 12, "loss")])
        self.report(2, "b3", delivered=[("b1", 13, 1, 2), ("b1", 11, 1, 3)])
        self.report(2, "b1", delivered=[("b3", 0, 1, 2)], dropped=[("b2", 21, "loss")])
        self.offers_sent, self.offers_delivered = 5, 3  # b1/10, b1/11, b2/20
        # task 1: agreed and placed
        self.agree(1, "b1|b2|b3", 0, rounds=(3, 5))
        self.place(10, "b1|b2|b3", 0, "b1.1", hops=1)
        # task 2: the first attempt's claim is withdrawn, the second one placed
        self.agree(20, "b2|b3|b1", 0, rounds=(2, 2))
        self.event(25, "b2", "claim", {"key": "b2|b3|b1#0", "task": "b2|b3|b1", "attempt": 0,
                                       "position": list(self.agreed["b2|b3|b1#0"]), "separation": SEPARATION,
                                       "voters": ["b1"]})
        self.event(27, "b2", "withdrawn", {"key": "b2|b3|b1#0", "task": "b2|b3|b1", "attempt": 0, "reason": "vote"})
        self.agree(30, "b2|b3|b1", 1, rounds=(4, 7))
        self.place(40, "b2|b3|b1", 1, "b2.1", hops=2)
        # task 3: no candidate at all (an exclusion radius that leaves nothing): failed, dropped
        assert self.design(50, "b1", "b1|b3|b2", 0, separation=10.0) is None
        self.event(50, "b1", "failed", {"task": "b1|b3|b2", "attempt": 0, "reason": "no candidate"})
        self.event(51, "b1", "dropped", {"task": "b1|b3|b2", "reason": "no candidate"})
        # what is not an event of the section: a robot's state
        self.rows.append((keys.key(RUN, keys.STATE, "b1"), 0, make(messages.State, sim_ns=0, tick=0, id="b1",
                                                                   kind="beacon", pose=[0.0, 0.0])))
        return self

    def write(self, path, scenario: bytes | None):
        with RecordingWriter(path, chunk_size=4000) as writer:
            writer.add_metadata("run", {"scenario": "deploy", "seed": "1"})
            if scenario is not None:
                writer.add_attachment("scenario.toml", scenario, media_type="application/toml")
            for i, (key, sim, data) in enumerate(self.rows):
                writer.add(key, sim, 10**9 + i, data)
        return path


def recording(tmp_path, placement="direct", tamper=None, explicit_behaviour=False, name="run.mcap"):
    run = Run(placement, tamper).build()
    run.write(tmp_path / name, scenario_toml(placement, explicit_behaviour=explicit_behaviour))
    return tmp_path / name, run


def expected_quality(run: Run) -> dict:
    ids = list(run.truth)
    v = point_variance(polygon.sample(MISSION, PER_SIDE), np.array([run.truth[i] for i in ids]),
                       np.array([run.cov[i] for i in ids]), BEARING_VAR, D_MAX)
    return {
        "U": float(v.max()) if np.isfinite(v).all() else None,
        "mean_variance": float(np.minimum(v, VARIANCE_CAP).mean()),
        "fraction_below_threshold": float(np.count_nonzero(v < THRESHOLD) / len(v)),
        "covered": float(np.count_nonzero(np.isfinite(v)) / len(v)),
    }


@pytest.mark.parametrize("explicit_behaviour", [False, True])
def test_every_number_of_a_direct_deployment(tmp_path, explicit_behaviour):
    path, run = recording(tmp_path, explicit_behaviour=explicit_behaviour)
    s = section(path)
    assert s is not None
    json.dumps(s, allow_nan=False)
    assert (s["anchors"], s["placed"], s["beacons"]) == (3, 2, 5)
    q = expected_quality(run)
    assert 0 < q["covered"] < 1  # a few beacons: a meaningful, partly covered map
    for name, value in q.items():
        assert s[name] == (None if value is None else pytest.approx(value, rel=1e-12)), name
    assert s["threshold"] == THRESHOLD
    assert s["max_hops"] == 2
    assert (s["agreements"], s["disagreements"]) == (3, 0)
    assert s["rounds_mean"] == pytest.approx(sum(run.rounds) / len(run.rounds))
    assert s["rounds_max"] == max(run.rounds) == 7
    assert (s["offers_sent"], s["offers_delivered"]) == (run.offers_sent, run.offers_delivered)
    assert (s["claims"], s["withdrawn"], s["failed"], s["tasks_dropped"]) == (3, 1, 1, 1)
    errors = [math.hypot(*BELIEF_OFFSETS[b]) for b in ("b1.1", "b2.1")]
    assert s["beacon_rms_error"] == pytest.approx(math.sqrt(sum(e * e for e in errors) / 2), rel=1e-9)
    assert s["placement_error"] == {"mean": 0.0, "max": 0.0, "rms": 0.0}
    points = list(run.truth.values())
    nearest = min(math.dist(p, q) for i, p in enumerate(points) for q in points[i + 1:])
    assert s["min_distance"] == pytest.approx(nearest, rel=1e-12)
    assert s["verified"] == {"designs": run.n_designs, "designs_mismatched": 0, "decisions": run.n_decided,
                             "decisions_mismatched": 0, "placements": 2, "placements_mismatched": 0, "separations_violated": 0,
                             "mismatches": []}
    assert run.n_designs == 7 and run.n_decided == 6


def test_carried_placement_errors(tmp_path):
    path, run = recording(tmp_path, placement="carried")
    s = section(path)
    errors = [math.hypot(*CARRY_OFFSETS[b]) for b in ("b1.1", "b2.1")]  # 0.005, 0.002
    assert s["placement_error"]["mean"] == pytest.approx(sum(errors) / 2, rel=1e-9)
    assert s["placement_error"]["max"] == pytest.approx(max(errors), rel=1e-9)
    assert s["placement_error"]["rms"] == pytest.approx(math.sqrt(sum(e * e for e in errors) / 2), rel=1e-9)
    assert s["verified"]["placements_mismatched"] == 0 and s["verified"]["mismatches"] == []
    # the quality map is the beacons' TRUE positions (where the robot dropped them)
    for name, value in expected_quality(run).items():
        assert s[name] == (None if value is None else pytest.approx(value, rel=1e-12)), name


def test_tampered_candidate_is_caught(tmp_path):
    path, _run = recording(tmp_path, tamper="candidate")
    v = section(path)["verified"]
    assert v["designs_mismatched"] == 1
    assert v["decisions_mismatched"] == 2  # b2's own and b1's peer are no longer b2's recorded candidate
    assert v["placements_mismatched"] == 0
    assert any(m.startswith("design b2 b1|b2|b3#0") and "re-run" in m for m in v["mismatches"])


def test_tampered_decided_value_is_caught_and_a_disagreement(tmp_path):
    path, _run = recording(tmp_path, tamper="decided")
    s = section(path)
    v = s["verified"]
    assert (v["designs_mismatched"], v["decisions_mismatched"], v["placements_mismatched"]) == (0, 1, 0)
    assert s["disagreements"] == 1 and s["agreements"] == 3
    assert any(m.startswith("decided b2 b1|b2|b3#0") and "agreed value" in m for m in v["mismatches"])
    assert any(m.startswith("agreement b1|b2|b3#0") for m in v["mismatches"])


def test_join_off_the_placed_point_is_caught(tmp_path):
    path, _run = recording(tmp_path, tamper="join")
    s = section(path)
    v = s["verified"]
    assert (v["designs_mismatched"], v["decisions_mismatched"], v["placements_mismatched"]) == (0, 0, 1)
    assert any(m.startswith("placed b1 b1|b2|b3#0 -> b1.1") and "direct placement" in m for m in v["mismatches"])
    assert 0 < s["placement_error"]["max"] < 1e-15


def test_a_placement_inside_its_claims_radius_is_caught(tmp_path):
    """A claim that kept 10 m around its point, placed 0.2-0.4 m from the three anchors."""
    path, _run = recording(tmp_path, tamper="radius")
    v = section(path)["verified"]
    assert v["separations_violated"] == 3
    assert sum("inside the radius 10.0000 m" in m for m in v["mismatches"]) == 3
    clean, _ = recording(tmp_path, name="clean.mcap")
    assert section(clean)["verified"]["separations_violated"] == 0


def test_summarize_carries_the_section(tmp_path):
    path, _run = recording(tmp_path)
    s = summarize(path)
    assert s["deployment"] == section(path)
    assert s["digest"] == digest(path)
    json.dumps(s, allow_nan=False)
    text = format_summary(s)
    assert "deployment     5 beacons (3 anchors, 2 placed)" in text
    assert "designs 7/7, decisions 6/6, placements 2/2" in text and "MISMATCH" not in text
    assert text.splitlines()[-1].startswith("digest")
    tampered, _ = recording(tmp_path, tamper="join", name="tampered.mcap")
    assert "MISMATCH" in format_summary(summarize(tampered))


def test_no_deployment_table_or_no_scenario_gives_none(tmp_path):
    run = Run().build()
    plain = run.write(tmp_path / "plain.mcap", scenario_toml(deployment=False))
    bare = run.write(tmp_path / "bare.mcap", None)
    for path in (plain, bare):
        assert section(path) is None
        s = summarize(path)
        assert s["deployment"] is None and "deployment " not in format_summary(s)
