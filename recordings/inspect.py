"""``swarm inspect FILE [--json] [--digest] [--check]``: what a recording holds, in one pass over it.

The semantic parts read the message kinds of :mod:`bus.messages`: agents from ``Hello``, ticks
from ``Tick``, the radio from ``Radio`` (transmissions) and ``ChannelReport`` (every receiver's
delivery and drop decisions), the control plane from ``Stats`` (published) against the file's
own counts (recorded; a verbatim repeat of the world's resent row or reading counts once, as in its
``Stats`` and the digest), localization from each robot's state (in its ``done``) against the ``truths`` at equal
``sim_ns``; a ``[deployment]`` or ``[coverage]`` scenario adds its section
(:mod:`recordings.deployment`, :mod:`recordings.coverage`), fed in the same pass.

``--check`` is the doctor, :mod:`recordings.check`.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import msgspec

from beaconswarm.bus import channel, keys, messages
from beaconswarm.bus.codec import decoder
from beaconswarm.recordings import coverage, deployment, reader
from beaconswarm.recordings.digest import RESENT, digest_of

NS_PER_S = 1e9

#: The kinds whose messages :func:`summarize` decodes (everything else is only counted).
_READ = {kind: messages.message_type(kind) for kind in
         (keys.HELLO, keys.CLOCK, keys.DONE, keys.RADIO, keys.CHANNEL, keys.STATS, keys.STATE, keys.TRUTH, keys.TRUTHS, keys.JOIN, keys.LEAVE,
          keys.EVENT, keys.CONTROL)}
#: Control verbs that tell a process ended before the run did (by a fault or on its own).
ENDED_VERBS = ("killed", "crashed", "stalled", "exited")


def _position_errors(states: dict[tuple[str, int], list[float]], truths: dict[tuple[str, int], tuple]) -> list[float]:
    """Euclidean error of every estimated robot position that has a truth at the same sim_ns."""
    return [math.hypot(pose[0] - truths[k][0], pose[1] - truths[k][1]) for k, pose in states.items() if k in truths]


def _per_robot(states: dict[tuple[str, int], list[float]], truths: dict[tuple[str, int], tuple],
               updates: Counter[str], known: dict[str, int]) -> dict[str, dict[str, Any]]:
    """Per robot: RMSE and max error of its estimate against truth, fixes fused, beacons known."""
    out = {}
    for robot in sorted({agent for agent, _ in states}):
        mine = {k: v for k, v in states.items() if k[0] == robot}
        errors = _position_errors(mine, truths)
        out[robot] = {"samples": len(errors), "rmse": math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None,
                      "max_error": max(errors) if errors else None, "updates": updates[robot], "beacons_known": known.get(robot, 0)}
    return out


class LinkTally:
    """One directed link's record: the transmissions decided on it, delivered or dropped (by
    reason), their bits, and the latency of the delivered ones (deliver tick - tick sent)."""

    def __init__(self) -> None:
        self.decided = self.delivered = self.bits = 0
        self.latency = 0
        self.dropped: Counter[str] = Counter()

    def _count(self, sent: tuple[int, int] | None) -> None:
        self.decided += 1
        if sent is not None:
            self.bits += sent[1]

    def deliver(self, sent: tuple[int, int] | None, deliver_tick: int) -> None:
        self._count(sent)
        self.delivered += 1
        if sent is not None:
            self.latency += deliver_tick - sent[0]

    def drop(self, sent: tuple[int, int] | None, reason: str) -> None:
        self._count(sent)
        self.dropped[reason] += 1

    def result(self) -> dict[str, Any]:
        return {"sent": self.decided, "delivered": self.delivered, "dropped": dict(sorted(self.dropped.items())),
                "mean_latency": self.latency / self.delivered if self.delivered else None, "bits": self.bits}


def energy_section(ledger: dict[str, Any] | None) -> dict[str, Any] | None:
    """The ``energy`` section from the world's ledger (``Stats.energy``): per agent, and totals."""
    if ledger is None:
        return None
    return {"agents": ledger, "tx": sum(a["tx"] for a in ledger.values()), "rx": sum(a["rx"] for a in ledger.values()),
            "depleted": sorted(a for a, e in ledger.items() if e.get("depleted") is not None)}


def summarize(path: Path) -> dict[str, Any]:
    """The summary of the recording at ``path`` (see the module docstring); JSON-ready."""
    topics: Counter[str] = Counter()
    # Verbatim repeats for want of an answer (the world's resends, agents.world.clock.RESEND_S, and an
    # agent's Done again): the publishers' Stats count them once.
    resent: Counter[str] = Counter()
    # a resend repeats the newest message on its key, so the last one per key is all to keep
    last: dict[str, tuple[int, bytes]] = {}
    agents: dict[str, dict[str, Any]] = {}
    ticks: set[int] = set()
    sent = malformed = 0
    transmissions: dict[tuple[str, int], tuple[int, int]] = {}  # (src, seq) -> (tick sent, bits)
    links: dict[tuple[str, str], LinkTally] = {}
    energy: dict[str, Any] | None = None
    due: Counter[int] = Counter()  # delivered copies by the tick they fall due at
    dropped: Counter[str] = Counter()
    published: Counter[str] = Counter()
    states: dict[tuple[str, int], list[float]] = {}
    updates: Counter[str] = Counter()  # ToTal fixes fused, per robot
    known: dict[str, int] = {}  # most beacon positions a robot held
    truths: dict[tuple[str, int], tuple] = {}
    triples: list[tuple[int, str, bytes]] = []
    joined: list[dict[str, Any]] = []
    left: list[dict[str, Any]] = []
    faults: list[dict[str, Any]] = []
    ended: list[dict[str, Any]] = []
    sim_end = 0
    wall_start: int | None = None
    wall_end = 0
    attachments = reader.attachments(path)
    # the [deployment] section (recordings.deployment), fed in this same pass
    deploy = deployment.Accumulator.from_attachments(attachments, f"{path}: {deployment.SCENARIO}")
    # the [coverage] section (recordings.coverage), fed in this same pass
    cover = coverage.Accumulator.from_attachments(attachments, f"{path}: {coverage.SCENARIO}")
    for record in reader.records(path):
        topics[record.key] += 1
        parts = record.key.split("/", 3)
        if len(parts) > 2 and parts[2] in RESENT:
            copy = (record.sim_ns, bytes(record.data))
            if last.get(record.key) == copy:
                resent[record.key] += 1
            last[record.key] = copy
        triples.append((record.sim_ns, record.key, record.data))
        sim_end = max(sim_end, record.sim_ns)
        wall_start = record.publish_ns if wall_start is None else min(wall_start, record.publish_ns)
        wall_end = max(wall_end, record.publish_ns)
        try:
            kind = keys.split(record.key)[1]
        except ValueError:
            continue
        struct = _READ.get(kind)
        if struct is None:
            continue
        try:
            message = decoder(struct).decode(record.data)
        except (msgspec.DecodeError, msgspec.ValidationError):
            malformed += 1
            continue
        if deploy is not None:
            deploy.add(message)
        if cover is not None:
            cover.add(message)
        if isinstance(message, messages.Join):
            joined.append({"id": message.id, "tick": message.tick, "parent": message.parent, "kind": message.kind})
        elif isinstance(message, messages.Leave):
            left.append({"id": message.id, "tick": message.tick, "reason": message.reason})
        elif isinstance(message, messages.Hello):
            agents[message.id] = {"id": message.id, "kind": message.kind, "behaviour": message.behaviour, "pid": message.pid}
        elif isinstance(message, messages.Tick):
            ticks.add(message.tick)
        elif isinstance(message, messages.Radio):
            sent += 1
            transmissions[(message.src, message.seq)] = (message.tick, channel.message_bits(message.body))
        elif isinstance(message, messages.ChannelReport):
            due.update(deliver_tick for _src, _seq, _copies, deliver_tick in message.delivered)
            dropped.update(reason for _src, _seq, reason in message.dropped)
            for src, seq, _copies, deliver_tick in message.delivered:
                links.setdefault((src, message.receiver), LinkTally()).deliver(transmissions.get((src, seq)), deliver_tick)
            for src, seq, reason in message.dropped:
                links.setdefault((src, message.receiver), LinkTally()).drop(transmissions.get((src, seq)), reason)
        elif isinstance(message, messages.Stats):
            published.update(message.published)
            if message.energy is not msgspec.UNSET:
                energy = message.energy
        elif (state := messages.carried_state(message)) is not None:
            if state.kind == "robot":
                states[(state.id, state.sim_ns)] = state.pose
                updates[state.id] += bool(state.updated)
                known[state.id] = max(known.get(state.id, 0), state.known_beacons)
        elif isinstance(message, messages.Truth):
            truths[(message.id, message.sim_ns)] = message.pose
        elif isinstance(message, messages.Truths):
            truths.update(((agent, message.sim_ns), pose) for agent, pose in message.poses.items())
        elif isinstance(message, messages.Control) and message.verb in ("fault", *ENDED_VERBS):
            row = {"t": record.sim_ns / NS_PER_S, "process": message.process, "detail": message.detail}
            (faults if message.verb == "fault" else ended).append(row if message.verb == "fault" else {**row, "verb": message.verb})
    # A message that falls due after the run's last tick never reached its receiver's behaviour:
    # the channel let it through, the run ended first.
    last = max(ticks, default=0)
    delivered = sum(n for tick, n in due.items() if tick <= last)
    if sum(due.values()) > delivered:
        dropped["after_end"] += sum(due.values()) - delivered
    meta = reader.metadata(path)
    errors = _position_errors(states, truths)
    sim_seconds = sim_end / NS_PER_S
    wall_seconds = (wall_end - wall_start) / NS_PER_S if wall_start is not None else 0.0
    recorded = {k: topics.get(k, 0) - resent.get(k, 0) for k in published}
    return {
        "file": str(path),
        "run": meta.get("run", {}),
        "agents": sorted(agents.values(), key=lambda a: a["id"]),
        "lifecycle": {"joined": sorted(joined, key=lambda j: (j["tick"], j["id"])), "left": sorted(left, key=lambda j: (j["tick"], j["id"]))},
        "topics": dict(sorted(topics.items())),
        "messages": sum(topics.values()),
        "malformed": malformed,
        "ticks": len(ticks),
        "last_tick": max(ticks, default=0),
        "sim_seconds": sim_seconds,
        "wall_seconds": wall_seconds,
        "rtf": sim_seconds / wall_seconds if wall_seconds > 0 else None,
        "radio": {"sent": sent, "delivered": delivered, "dropped": dict(sorted(dropped.items()))},
        "links": [{"src": src, "dst": dst, **tally.result()} for (src, dst), tally in sorted(links.items())],
        "energy": energy_section(energy),
        "control_plane": {
            "published": sum(published.values()),
            "recorded": sum(recorded.values()),
            "missing": {k: n - recorded[k] for k, n in sorted(published.items()) if recorded[k] < n},
            "resent": sum(resent.values()),
        },
        "localization": {
            "samples": len(errors),
            "rmse": math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None,
            "max_error": max(errors) if errors else None,
            "robots": _per_robot(states, truths, updates, known),
        },
        "faults": {
            "applied": sorted(faults, key=lambda f: f["t"]),
            "by_kind": dict(sorted(Counter(f["detail"].split(":", 1)[0] for f in faults).items())),
            "ended": sorted(ended, key=lambda e: (e["t"], e["process"])),
        },
        "deployment": deploy.result() if deploy is not None else None,
        "coverage": cover.result() if cover is not None else None,
        "recorder": meta.get("recorder", {}),
        "digest": digest_of(triples, meta.get("run", {}), attachments),
    }


def figure(value: float | None, spec: str = ".3f") -> str:
    """A summary figure as text: ``spec``-formatted, "-" when there is none."""
    return "-" if value is None else format(value, spec)


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a short human-readable report."""
    kinds = Counter(a["kind"] for a in s["agents"])
    radio, control, loc = s["radio"], s["control_plane"], s["localization"]
    dropped = ", ".join(f"{k} {n}" for k, n in radio["dropped"].items()) or "none"
    lines = [
        f"file           {s['file']}",
        # The same figures, with the same labels, as swarm run's summary: agents are beacons +
        # robots (the world, launcher and recorder are processes, not agents); ticks are the
        # ticks run, 1..last (tick 0 is the start, announced too).
        f"agents         {kinds['beacon'] + kinds['robot']} (beacons + robots: {kinds['beacon']} + {kinds['robot']}); "
        f"processes {len(s['agents'])} ({', '.join(f'{k} {n}' for k, n in sorted(kinds.items()))})",
        f"joined / left  {len(s['lifecycle']['joined'])} / {len(s['lifecycle']['left'])}",
        f"ticks          {s['last_tick']} run ({s['ticks']} announced)   sim {s['sim_seconds']:.3f} s   "
        f"wall {s['wall_seconds']:.3f} s   rtf {figure(s['rtf'], '.2f')} (over the recorded wall span)",
        f"messages       {s['messages']} on {len(s['topics'])} keys ({s['malformed']} malformed)",
        f"radio          sent {radio['sent']}, delivered {radio['delivered']}, dropped: {dropped}",
        f"control plane  published {control['published']}, recorded {control['recorded']}"
        + (f", missing {sum(control['missing'].values())}" if control["missing"] else "")
        + (f" ({control['resent']} resent rows or readings counted once)" if control.get("resent") else ""),
        f"localization   rmse {figure(loc['rmse'])} m, max error {figure(loc['max_error'])} m over {loc['samples']} states",
    ]
    for robot, r in loc.get("robots", {}).items():
        lines.append(f"  {robot:<12} rmse {figure(r['rmse'])} m, max {figure(r['max_error'])} m, {r['updates']} fixes fused, "
                     f"{r['beacons_known']} beacons known")
    faults = s.get("faults") or {}
    if faults.get("applied") or faults.get("ended"):
        by_kind = ", ".join(f"{k} {n}" for k, n in faults["by_kind"].items()) or "none"
        lines.append(f"faults         {len(faults['applied'])} records ({by_kind}); {len(faults['ended'])} processes ended early")
        lines += [f"  t={f['t']:<8g} {f['process']:<12} {f['detail']}" for f in faults["applied"]]
        lines += [f"  t={e['t']:<8g} {e['process']:<12} {e['verb']}: {e['detail']}" for e in faults["ended"]]
    if s.get("energy") is not None:
        e = s["energy"]
        lines.append(f"energy         sent {e['tx']:.6g} J, heard {e['rx']:.6g} J over {len(e['agents'])} agents; "
                     f"out of energy: {', '.join(e['depleted']) or 'none'}")
        lines += [f"  {a:<12} tx {v['tx']:.6g} J ({v['bits_tx']} bits), rx {v['rx']:.6g} J ({v['bits_rx']} bits)"
                  + (f", out at tick {v['depleted']}" if v.get("depleted") is not None else "") for a, v in e["agents"].items()]
    if s.get("deployment") is not None:
        lines += deployment.format_lines(s["deployment"])
    if s.get("coverage") is not None:
        lines += coverage.format_lines(s["coverage"])
    lines.append(f"digest         {s['digest']}")
    return "\n".join(lines)


def format_links(s: dict[str, Any]) -> str:
    """The per-link table (``swarm inspect --links``): every directed link that carried anything."""
    rows = [f"{'src':<12} {'dst':<12} {'sent':>7} {'delivered':>9} {'ratio':>6} {'latency':>7} {'bits':>10}  dropped"]
    for link in s["links"]:
        ratio = link["delivered"] / link["sent"] if link["sent"] else 0.0
        dropped = ", ".join(f"{k} {n}" for k, n in link["dropped"].items()) or "-"
        rows.append(f"{link['src']:<12} {link['dst']:<12} {link['sent']:>7} {link['delivered']:>9} {ratio:>6.3f} "
                    f"{figure(link['mean_latency'], '.2f'):>7} {link['bits']:>10}  {dropped}")
    return "\n".join(rows)
