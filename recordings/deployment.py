"""The ``deployment`` section of ``swarm inspect``: a self-configuring deployment, from its recording alone.

What the designer beacons did is in their ``event/<beacon>`` messages (:class:`bus.messages.Event`,
kinds ``localized`` / ``refined`` / ``design`` / ``decided`` / ``claim`` / ``withdrawn`` /
``placed`` / ``failed`` / ``dropped``, see :mod:`agents.behaviours.designer`); where the beacons
really are is the scenario's beacons (the anchors, from the ``scenario.toml`` attachment) and the
``join/<beacon>`` of every added one; the consensus traffic is the ``Radio`` bodies of type
``"offer"`` and the receivers' ``ChannelReport`` deliveries. From these the section gives

- the network: anchors, placed, beacons (anchors + joined beacons), max hops, smallest distance
  between two beacons' true positions, the beacons' final beliefs against their true positions
  (``beacon_rms_error``) and the placements against the agreed points (``placement_error``);
- the placement quality with the library's definitions (:func:`agents.deployment.growth.measure`):
  the predicted variance (:func:`~agents.deployment.quality.point_variance` on the TRUE
  positions with the beacons' final covariances) at :func:`agents.polygon.sample` points;
- the agreements: attempts both designers decided, disagreements (decided values that differ:
  must be 0), consensus rounds, offers sent and delivered, withdrawn claims;
- ``verified``: an offline re-run of every design (:func:`~agents.deployment.design.design_candidate`
  on the recorded inputs must give the recorded candidate bit for bit), every decision (the
  canonical average of the two recorded candidates, lower id first) and every placement (at the
  agreed point; a direct placement's beacon joins exactly there).

:class:`Accumulator` is fed message by message (``recordings.inspect.summarize`` does so in its
single pass); :func:`section` reads a recording on its own. A beacon that never localized has no
covariance and is left out of the quality numbers (an anchor without a ``localized`` event keeps
its scenario variance).
"""

from __future__ import annotations

import math
import tomllib
from collections import Counter
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT
from beaconswarm.bus import keys, messages
from beaconswarm.agents.deployment.consensus import agreed_value
from beaconswarm.recordings import reader

#: The attachment that holds the run's scenario.
SCENARIO = SCENARIO_ATTACHMENT
#: How many mismatch descriptions ``verified.mismatches`` keeps.
MAX_MISMATCHES = 10
#: The kinds whose messages the section reads.
KINDS = (keys.EVENT, keys.RADIO, keys.CHANNEL, keys.JOIN)


class _Tagged(msgspec.Struct):
    """Just the tag of a radio body (everything else is skipped)."""

    type: str = ""


_TAG = msgspec.json.Decoder(_Tagged)


def _num(x: Any) -> float | None:
    """A JSON-ready float: ``None`` for inf / NaN / None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _same(a: Any, b: Any) -> bool:
    """Bit-for-bit equal points (``None`` equals only ``None``)."""
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.array_equal(a, b))


def _task_ids(task: str) -> tuple[str, str, str]:
    """``(A, B, C)`` of ``"A|B|C"``; raises ``ValueError`` for anything else."""
    parts = str(task).split("|")
    if len(parts) != 3:
        raise ValueError(f"task {task!r} is not 'A|B|C'")
    return parts[0], parts[1], parts[2]


def _mission(vertices) -> np.ndarray:
    """The mission polygon as the designers hand it to ``design_candidate``: validated
    (counter-clockwise, :func:`agents.polygon.validate_polygon`); as given if it does not validate."""
    from beaconswarm.agents import polygon

    mission = np.asarray(vertices, dtype=float)
    try:
        return polygon.validate_polygon(mission, "mission")
    except ValueError:
        return mission


def load_scenario(data: bytes, source: str = SCENARIO):
    """The scenario of ``data`` (TOML), or ``None`` if it has no ``[deployment]`` table (or is no TOML).

    :func:`agents.scenario.loads` first; when that refuses it (a plugin or behaviour not
    importable offline), the schema alone (``msgspec.convert``: behaviours unresolved, which
    nothing here needs). Raises ``ValueError`` when a ``[deployment]`` scenario fits neither.
    """
    from beaconswarm.agents import scenario as scn

    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    if not isinstance(raw.get("deployment"), dict):
        return None
    try:
        return scn.loads(data, source=source)
    except scn.ScenarioError as first:
        try:
            return msgspec.convert(raw, scn.Scenario)
        except msgspec.ValidationError:
            raise ValueError(str(first)) from None


class Accumulator:
    """The deployment section, built message by message: :meth:`add` every decoded message, then :meth:`result`.

    Messages of other kinds are ignored, so a caller may hand it everything it decodes.
    """

    def __init__(self, scenario: Any) -> None:
        self.scenario = scenario
        self.deployment = scenario.deployment
        self.mission = _mission(scenario.mission)
        self.anchors = {b.id: (float(b.position[0]), float(b.position[1])) for b in scenario.beacons}
        self.anchor_var = {b.id: float(b.variance) for b in scenario.beacons}
        self.joins: dict[str, messages.Join] = {}
        self.beliefs: dict[str, tuple[tuple[int, int], dict[str, Any]]] = {}  # agent -> ((sim_ns, n), data)
        self.designs: list[tuple[str, dict[str, Any]]] = []
        self.decided: list[tuple[str, dict[str, Any]]] = []
        self.placed: list[tuple[str, dict[str, Any]]] = []
        self.claim_radius: dict[str, float | None] = {}  # claim key -> its exclusion radius, m
        self.counts: Counter[str] = Counter()
        self.offers: set[tuple[str, int]] = set()
        self.delivered: dict[str, bytearray] = {}  # src -> bitmap of delivered seqs
        self._n = 0

    @classmethod
    def from_attachments(cls, attachments: dict[str, bytes], source: str = SCENARIO) -> Accumulator | None:
        """An accumulator for the recording with these attachments; ``None`` without a ``[deployment]``
        (or without a scenario). Raises ``ValueError`` for a scenario that cannot be read."""
        data = attachments.get(SCENARIO)
        if data is None:
            return None
        scenario = load_scenario(data, source)
        return None if scenario is None else cls(scenario)

    # ----------------------------------------------------------------- feeding

    def add(self, message: Any) -> None:
        """Take one decoded message (:mod:`bus.messages`; ``Radio.body`` raw)."""
        if isinstance(message, messages.Event):
            self._event(message)
        elif isinstance(message, messages.Radio):
            try:
                tag = _TAG.decode(bytes(message.body)).type
            except (msgspec.DecodeError, msgspec.ValidationError, TypeError):
                return
            if tag == "offer":
                self.offers.add((message.src, message.seq))
        elif isinstance(message, messages.ChannelReport):
            for src, seq, _copies, _tick in message.delivered:
                if seq < 0:
                    continue
                bits = self.delivered.setdefault(src, bytearray())
                byte = seq >> 3
                if byte >= len(bits):
                    bits.extend(bytes(byte + 1 - len(bits) + len(bits) // 2))
                bits[byte] |= 1 << (seq & 7)
        elif isinstance(message, messages.Join):
            if message.kind == "beacon":
                self.joins[message.id] = message

    def _event(self, event: messages.Event) -> None:
        self._n += 1
        kind, data = event.kind, event.data
        self.counts[kind] += 1
        if kind in ("localized", "refined"):
            order = (event.sim_ns, self._n)
            known = self.beliefs.get(event.agent)
            if known is None or order >= known[0]:
                self.beliefs[event.agent] = (order, data)
        elif kind == "design":
            self.designs.append((event.agent, data))
        elif kind == "decided":
            self.decided.append((event.agent, data))
        elif kind == "placed":
            self.placed.append((event.agent, data))
        elif kind == "claim" and isinstance(data.get("key"), str):
            self.claim_radius[data["key"]] = _num(data.get("separation"))

    def _was_delivered(self, src: str, seq: int) -> bool:
        bits = self.delivered.get(src)
        return bits is not None and 0 <= seq and (seq >> 3) < len(bits) and bool(bits[seq >> 3] & (1 << (seq & 7)))

    # ----------------------------------------------------------------- the section

    def result(self) -> dict[str, Any]:
        """The section (JSON-ready: no inf / NaN, ``None`` instead)."""
        mismatches: list[str] = []
        truth = dict(self.anchors)
        for beacon_id, join in self.joins.items():
            truth.setdefault(beacon_id, (float(join.pose[0]), float(join.pose[1])))
        designs, designs_bad, candidates = self._verify_designs(mismatches)
        decisions_bad, agreements, disagreements, values = self._verify_decisions(candidates, mismatches)
        placements_bad, placement_errors = self._verify_placements(values, mismatches)
        crowded = self._verify_separations(mismatches)
        rounds = [int(d["rounds"]) for _a, d in self.decided if isinstance(d.get("rounds"), (int, float))]
        hops = [int(d["hops"]) for _o, d in self.beliefs.values() if isinstance(d.get("hops"), (int, float))]
        return {
            "anchors": len(self.anchors),
            "placed": len(self.placed),
            "beacons": len(truth),
            **self._quality(truth),
            "max_hops": max(hops) if hops else None,
            "agreements": agreements,
            "disagreements": disagreements,
            "rounds_mean": sum(rounds) / len(rounds) if rounds else None,
            "rounds_max": max(rounds) if rounds else None,
            "offers_sent": len(self.offers),
            "offers_delivered": sum(self._was_delivered(src, seq) for src, seq in self.offers),
            "claims": self.counts["claim"],
            "withdrawn": self.counts["withdrawn"],
            "failed": self.counts["failed"],
            "tasks_dropped": self.counts["dropped"],
            "beacon_rms_error": self._belief_rms(truth),
            "placement_error": _stats(placement_errors),
            "min_distance": _min_distance(list(truth.values())),
            "verified": {
                "designs": designs,
                "designs_mismatched": designs_bad,
                "decisions": len(self.decided),
                "decisions_mismatched": decisions_bad,
                "placements": len(self.placed),
                "placements_mismatched": placements_bad,
                "separations_violated": crowded,
                "mismatches": mismatches[:MAX_MISMATCHES],
            },
        }

    def _quality(self, truth: dict[str, tuple[float, float]]) -> dict[str, Any]:
        from beaconswarm.agents import polygon
        from beaconswarm.agents.deployment.params import VARIANCE_CAP
        from beaconswarm.agents.deployment.quality import placement_quality, point_variance

        positions, covariances = [], []
        for beacon_id, position in truth.items():
            belief = self.beliefs.get(beacon_id)
            if belief is not None and belief[1].get("covariance") is not None:
                cov = np.asarray(belief[1]["covariance"], dtype=float).reshape(2, 2)
            elif beacon_id in self.anchors:
                cov = self.anchor_var[beacon_id] * np.eye(2)
            else:
                continue  # never localized: it tells nobody where it is
            positions.append(position)
            covariances.append(cov)
        d = self.deployment
        points = polygon.sample(self.mission, d.per_side)
        variance = point_variance(
            points, np.asarray(positions, dtype=float).reshape(-1, 2), np.asarray(covariances, dtype=float).reshape(-1, 2, 2),
            self.scenario.sensors.bearing_var, d.d_max,
        )
        inside = int(np.count_nonzero(polygon.contains(self.mission, np.asarray(positions).reshape(-1, 2), 1e-9)))
        q = placement_quality(variance, inside, polygon.area(self.mission), d.threshold, VARIANCE_CAP)
        return {
            "U": _num(q.U),
            "mean_variance": _num(q.mean_variance),
            "threshold": float(d.threshold),
            "fraction_below_threshold": _num(q.fraction_below),
            "covered": _num(q.covered),
        }

    def _belief_rms(self, truth: dict[str, tuple[float, float]]) -> float | None:
        errors = []
        for beacon_id, (_order, data) in self.beliefs.items():
            if beacon_id in self.anchors or beacon_id not in truth or data.get("position") is None:
                continue
            x, y = data["position"]
            tx, ty = truth[beacon_id]
            errors.append(math.hypot(float(x) - tx, float(y) - ty))
        return math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None

    def _verify_designs(self, mismatches: list[str]):
        """Re-run every design; returns (count, mismatched, candidate by (agent, task, attempt))."""
        from beaconswarm.agents.deployment.design import design_candidate

        d = self.deployment
        bad = 0
        candidates: dict[tuple[str, str, int], Any] = {}
        for agent, data in self.designs:
            where = f"design {agent} {data.get('task')}#{data.get('attempt')}"
            try:
                a, b, c = _task_ids(data["task"])
                candidate = data["candidate"]
                candidates[(agent, data["task"], int(data["attempt"]))] = candidate
                problem = None
                if agent not in (a, b) or data["partner"] != (b if agent == a else a) or data["third"] != c:
                    problem = f"designer/partner/third {agent}/{data['partner']}/{data['third']} do not match the task"
                elif int(data["algorithm"]) != d.algorithm or float(data["d_max"]) != d.d_max:
                    problem = f"algorithm {data['algorithm']} / d_max {data['d_max']} are not the scenario's ({d.algorithm} / {d.d_max})"
                else:
                    redo = design_candidate(
                        np.array(data["triplet"], dtype=float),
                        np.array(data["covariances"], dtype=float).reshape(3, 2, 2),
                        np.array(data["taken"], dtype=float).reshape(-1, 2),
                        self.mission,
                        float(data["d_max"]),
                        float(data["bearing_var"]),
                        float(data["separation"]),
                        int(data["algorithm"]),
                    ).position
                    if not _same(candidate, redo):
                        shown = None if redo is None else [float(v) for v in redo]
                        problem = f"recorded candidate {candidate} but the re-run gives {shown}"
            except (KeyError, TypeError, ValueError) as exc:
                problem = f"malformed ({type(exc).__name__}: {exc})"
            if problem is not None:
                bad += 1
                mismatches.append(f"{where}: {problem}")
        return len(self.designs), bad, candidates

    def _verify_decisions(self, candidates, mismatches: list[str]):
        """Check every decision; returns (mismatched, agreements, disagreements, value by (agent, task, attempt))."""
        bad = 0
        values: dict[tuple[str, str, int], Any] = {}
        for agent, data in self.decided:
            where = f"decided {agent} {data.get('task')}#{data.get('attempt')}"
            try:
                a, b, _c = _task_ids(data["task"])
                attempt = int(data["attempt"])
                partner, own, peer, value = data["partner"], data["own"], data["peer"], data["value"]
                values[(agent, data["task"], attempt)] = value
                mine = candidates.get((agent, data["task"], attempt), False)
                theirs = candidates.get((partner, data["task"], attempt), False)
                if {agent, partner} != {a, b}:
                    problem = f"designer/partner {agent}/{partner} do not match the task"
                elif own is None or peer is None or value is None:
                    problem = f"own {own}, peer {peer}, value {value}: decided without two candidates"
                elif not _same(value, agreed_value(agent, partner, own, peer, data.get("rule", "average"))):
                    problem = (f"value {value} is not the agreed value ({data.get('rule', 'average')}) "
                               f"{list(agreed_value(agent, partner, own, peer, data.get('rule', 'average')))}")
                elif mine is False or not _same(own, mine):
                    problem = f"own {own} is not its design's candidate {'(no design event)' if mine is False else mine}"
                elif theirs is False or not _same(peer, theirs):
                    problem = f"peer {peer} is not {partner}'s candidate {'(no design event)' if theirs is False else theirs}"
                else:
                    problem = None
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                problem = f"malformed ({type(exc).__name__}: {exc})"
            if problem is not None:
                bad += 1
                mismatches.append(f"{where}: {problem}")
        agreements = disagreements = 0
        for (agent, task, attempt), value in values.items():
            try:
                a, b, _c = _task_ids(task)
            except ValueError:
                continue
            if agent != a or (b, task, attempt) not in values:
                continue
            agreements += 1
            if not _same(value, values[(b, task, attempt)]):
                disagreements += 1
                mismatches.append(f"agreement {task}#{attempt}: {a} decided {value}, {b} decided {values[(b, task, attempt)]}")
        return bad, agreements, disagreements, values

    def _verify_separations(self, mismatches: list[str]) -> int:
        """Pairs of agreed points (placed claims; anchors) closer than the smaller radius their
        claims kept — what the claim protocol guarantees (truth differs by carried drop errors)."""
        points = [(f"anchor {a}", np.asarray(p, dtype=float), math.inf) for a, p in sorted(self.anchors.items())]
        for _agent, data in self.placed:
            radius = self.claim_radius.get(data.get("key"))
            position = data.get("position")
            if radius is not None and isinstance(position, list) and len(position) == 2:
                points.append((str(data.get("key")), np.asarray(position, dtype=float), radius))
        bad = 0
        for i in range(len(points)):
            for j in range(i):
                (ki, pi, ri), (kj, pj, rj) = points[i], points[j]
                need = min(ri, rj)
                gap = float(np.linalg.norm(pi - pj))
                if need < math.inf and gap < need * (1 - 1e-9):
                    bad += 1
                    mismatches.append(f"placed {ki} is {gap:.4f} m from {kj}, inside the radius {need:.4f} m its claim kept")
        return bad

    def _verify_placements(self, values, mismatches: list[str]):
        """Check every placement; returns (mismatched, placement errors (m) of the joined ones)."""
        mode = self.deployment.placement
        bad = 0
        errors: list[float] = []
        for agent, data in self.placed:
            where = f"placed {agent} {data.get('key')} -> {data.get('beacon')}"
            try:
                a, b, _c = _task_ids(data["task"])
                position = data["position"]
                agreed = values.get((agent, data["task"], int(data["attempt"])))
                join = self.joins.get(data["beacon"])
                problem = None
                if agent != a or list(data["designers"]) != [a, b]:
                    problem = f"leader {agent} / designers {data['designers']} do not match the task"
                elif agreed is None:
                    problem = "no decision of the leader for this attempt"
                elif not _same(position, agreed):
                    problem = f"position {position} is not the agreed point {agreed}"
                elif data["placement"] != mode:
                    problem = f"placement {data['placement']!r} but the scenario says {mode!r}"
                if join is None:
                    problem = problem or f"no join/{data['beacon']} in the recording"
                else:
                    errors.append(math.hypot(float(join.pose[0]) - float(position[0]), float(join.pose[1]) - float(position[1])))
                    if problem is None and data["placement"] == "direct" and not _same(join.pose[:2], position):
                        problem = f"direct placement joined at {list(join.pose[:2])}, not at {position}"
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                problem = f"malformed ({type(exc).__name__}: {exc})"
            if problem is not None:
                bad += 1
                mismatches.append(f"{where}: {problem}")
        return bad, errors


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "max": None, "rms": None}
    return {
        "mean": sum(values) / len(values),
        "max": max(values),
        "rms": math.sqrt(sum(v * v for v in values) / len(values)),
    }


def _min_distance(points: list[tuple[float, float]]) -> float | None:
    if len(points) < 2:
        return None
    p = np.asarray(points, dtype=float)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    d[np.diag_indices(len(p))] = np.inf
    return _num(d.min())


def section(path: Path) -> dict[str, Any] | None:
    """The deployment section of the recording at ``path`` (its own pass over the file); ``None``
    when its scenario has no ``[deployment]``."""
    return reader.section(path, Accumulator.from_attachments, KINDS)


def _f(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_lines(s: dict[str, Any]) -> list[str]:
    """The section as a few lines of ``swarm inspect``'s report."""
    v, pe = s["verified"], s["placement_error"]
    checked = [(v["designs"], v["designs_mismatched"]), (v["decisions"], v["decisions_mismatched"]),
               (v["placements"], v["placements_mismatched"])]
    ok = all(bad == 0 for _n, bad in checked) and s["disagreements"] == 0 and v["separations_violated"] == 0
    lines = [
        f"deployment     {s['beacons']} beacons ({s['anchors']} anchors, {s['placed']} placed), max hops {_f(s['max_hops'], 'd')}, "
        f"min distance {_f(s['min_distance'], '.3f')} m",
        f"  quality      U {_f(s['U'], '.3g')} m^2, mean {_f(s['mean_variance'], '.3g')} m^2, "
        f"below {s['threshold']:g}: {_f(s['fraction_below_threshold'], '.1%')}, covered {_f(s['covered'], '.1%')}",
        f"  agreement    {s['agreements']} agreements, {s['disagreements']} disagreements, rounds mean "
        f"{_f(s['rounds_mean'], '.1f')} max {_f(s['rounds_max'], 'd')}; offers {s['offers_sent']} sent, "
        f"{s['offers_delivered']} delivered; {s['withdrawn']} withdrawn",
        f"  errors       beacons rms {_f(s['beacon_rms_error'], '.4f')} m; placement mean {_f(pe['mean'], '.4f')} "
        f"max {_f(pe['max'], '.4f')} rms {_f(pe['rms'], '.4f')} m",
        f"  verified     designs {v['designs'] - v['designs_mismatched']}/{v['designs']}, decisions "
        f"{v['decisions'] - v['decisions_mismatched']}/{v['decisions']}, placements "
        f"{v['placements'] - v['placements_mismatched']}/{v['placements']}, separations violated "
        f"{v['separations_violated']}" + ("" if ok else "  MISMATCH"),
    ]
    lines += [f"    ! {m}" for m in v["mismatches"]]
    return lines
