"""Replaying a recording: its messages republished onto Zenoh in log-time order.

:func:`select` is the pure part: which records a replay publishes, in which order (by
``sim_ns``, file order among equal times) and under which key (``--remap``). :class:`Player`
publishes them through one publisher per key (reliable, congestion BLOCK), paced on simulated
time × ``rate`` or as fast as possible (``max_speed``), optionally looping; before each new
simulated time it publishes ``swarm/<run>/replay/clock`` (a :class:`ReplayClock`).

While it runs, a queryable on ``swarm/<run>/replay/control`` takes a JSON query payload
``{"verb": "pause" | "resume" | "seek" | "rate" | "status", "value": ...}`` (``seek``: simulated
seconds on the recording's time axis; ``rate``: a positive finite factor) and replies with the
player's :class:`Status` as JSON (a bad query is answered with ``reply_err``).

The wall clock (``time.monotonic``) only paces the publishing and bounds waits; nothing
published or computed depends on it.
"""

from __future__ import annotations

import bisect
import contextlib
import math
import re
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import msgspec
import zenoh

from beaconswarm.bus import codec, keys
from beaconswarm.bus.messages import ReplayClock
from beaconswarm.recordings.errors import RecordingError
from beaconswarm.recordings.reader import Record, records

#: Wall seconds the player waits, in all, for its publishers to learn of matching subscribers
#: before the first put (a client's put before that is dropped: see ``bus.session._await_matching``).
MATCHING_S = 1.0
#: Wall seconds the end-of-replay flush query may take.
FLUSH_S = 2.0
#: Longest single wait of the pacing loop, in wall seconds (a control query wakes it anyway).
_TICK_S = 0.25
VERBS = ("pause", "resume", "seek", "rate", "status")


class Status(msgspec.Struct):
    """What a control query is answered with."""

    paused: bool
    sim_ns: int
    rate: float
    sent: int
    max: bool = False
    loop: bool = False
    finished: bool = False
    total: int = 0


class Control(msgspec.Struct, forbid_unknown_fields=True):
    """A control query's payload."""

    verb: str
    value: float | None = None


class Planned(NamedTuple):
    """One record to publish: its key under the replay's run and the original record."""

    key: str
    record: Record


def relative(key: str) -> str:
    """The key below the run prefix: ``swarm/demo-s7/truth/r1`` -> ``truth/r1``."""
    try:
        _run, kind, name = keys.split(key)
    except ValueError as exc:
        raise RecordingError(f"recorded {exc}") from None
    return kind if name is None else f"{kind}/{name}"


def remapped(key: str, run: str | None) -> str:
    """``key`` under ``swarm/<run>/`` instead of its recorded run (unchanged for ``None``)."""
    if run is None:
        return key
    return f"{keys.prefix(run)}/{relative(key)}"


def compile_patterns(patterns: Iterable[str], option: str) -> list[re.Pattern[str]]:
    """Each pattern compiled; ``ValueError`` naming ``option`` and the pattern if one is invalid."""
    compiled = []
    for pattern in patterns:
        try:
            compiled.append(re.compile(pattern))
        except re.error as exc:
            raise ValueError(f"{option}: invalid regular expression {pattern!r}: {exc}") from None
    return compiled


def select(
    recs: Sequence[Record],
    *,
    topics: Sequence[str] = (),
    exclude: Sequence[str] = (),
    start_offset_ns: int = 0,
    duration_ns: int | None = None,
    remap: str | None = None,
) -> list[Planned]:
    """What a replay of ``recs`` (in file order) publishes, in log-time order.

    ``topics`` / ``exclude``: regexes that must match the whole key below the run prefix
    (``truth/.*``); a key is kept if it matches some ``topics`` pattern (every key when there is
    none) and no ``exclude`` pattern. Each pattern must be valid and match some key of the
    recording: else ``ValueError`` naming it. The time window is
    ``[t0 + start_offset_ns, t0 + start_offset_ns + duration_ns)`` with ``t0`` the recording's
    first log time. ``remap``: publish under ``swarm/<remap>/`` (checked as a key chunk).
    """
    if start_offset_ns < 0:
        raise ValueError(f"--start-offset must be >= 0, got {start_offset_ns / 1e9} s")
    if duration_ns is not None and duration_ns <= 0:
        raise ValueError(f"--duration must be > 0, got {duration_ns / 1e9} s")
    if remap is not None:
        keys.check_name(remap, "--remap run id")
    wanted = compile_patterns(topics, "--topics")
    unwanted = compile_patterns(exclude, "--exclude")
    names = {key: relative(key) for key in {r.key for r in recs}}
    for option, group in (("--topics", wanted), ("--exclude", unwanted)):
        for pattern in group:
            if not any(pattern.fullmatch(name) for name in names.values()):
                raise ValueError(f"{option}: regular expression {pattern.pattern!r} matches no key of the "
                                 f"recording (keys are matched below swarm/<run>/, e.g. {min(names.values(), default='truth/r1')!r})")
    kept = {key for key, name in names.items()
            if (not wanted or any(p.fullmatch(name) for p in wanted))
            and not any(p.fullmatch(name) for p in unwanted)}
    t0 = min((r.sim_ns for r in recs), default=0)
    low = t0 + start_offset_ns
    high = None if duration_ns is None else low + duration_ns
    ordered = sorted(recs, key=lambda r: r.sim_ns)  # stable: file order among equal times
    return [Planned(remapped(r.key, remap), r) for r in ordered
            if r.key in kept and r.sim_ns >= low and (high is None or r.sim_ns < high)]


def recorded_run(recs: Sequence[Record]) -> str:
    """The run id of the recording (the run of its first key); ``RecordingError`` if it has none."""
    for r in recs:
        return keys.split(r.key)[0]
    raise RecordingError("the recording holds no message")


class Player:
    """Publishes ``plan`` (from :func:`select`) on ``session``; controlled from any thread.

    ``run_id``: the run the player's own keys (``replay/clock``, ``replay/control``) live under.
    """

    def __init__(self, session: zenoh.Session, plan: Sequence[Planned], run_id: str, *, rate: float = 1.0,
                 max_speed: bool = False, loop: bool = False, paused: bool = False,
                 matching_s: float = MATCHING_S) -> None:
        _check_rate(rate)
        self.session = session
        self.plan = list(plan)
        self.run_id = keys.check_name(run_id, "run id")
        self.max_speed, self.loop, self.matching_s = max_speed, loop, matching_s
        self._times = [p.record.sim_ns for p in self.plan]
        self._cond = threading.Condition()
        self._paused = paused
        self._rate = rate
        self._next = 0
        self._sim_ns = self._times[0] if self._times else 0
        self._sent = 0
        self._finished = False
        self._stopped = False
        self._anchor: tuple[float, int] | None = None  # (wall, sim_ns) the pacing counts from
        self._clock_key = keys.key(run_id, keys.REPLAY, "clock")
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._queryable: Any = None
        #: Wall seconds of the last :meth:`run` once its publishers were declared and matched, to the
        #: end of its flush (any paused time included).
        self.play_s = 0.0

    # -- control (any thread) ------------------------------------------------------------
    def pause(self) -> None:
        with self._cond:
            self._paused = True
            self._anchor = None
            self._cond.notify_all()

    def resume(self) -> None:
        with self._cond:
            self._paused = False
            self._anchor = None
            self._cond.notify_all()

    def seek(self, sim_ns: int) -> None:
        """Continue with the first record at or after ``sim_ns`` (backwards too: they are re-sent)."""
        with self._cond:
            self._next = bisect.bisect_left(self._times, int(sim_ns))
            self._sim_ns = int(sim_ns)
            self._anchor = None
            self._finished = False
            self._cond.notify_all()

    def set_rate(self, rate: float) -> None:
        _check_rate(rate)
        with self._cond:
            self._rate = float(rate)
            self._anchor = None
            self._cond.notify_all()

    def stop(self) -> None:
        """Make :meth:`run` return after the put in progress."""
        with self._cond:
            self._stopped = True
            self._cond.notify_all()

    def status(self) -> Status:
        with self._cond:
            return Status(paused=self._paused, sim_ns=self._sim_ns, rate=self._rate, sent=self._sent,
                          max=self.max_speed, loop=self.loop, finished=self._finished, total=len(self.plan))

    def handle(self, payload: bytes | None) -> Status:
        """Apply one control query's JSON payload (none: ``status``); ``ValueError`` if it is bad."""
        try:
            control = msgspec.json.decode(payload or b'{"verb": "status"}', type=Control)
        except msgspec.DecodeError as exc:
            raise ValueError(f"bad control query (expected {{\"verb\": ..., \"value\": ...}}): {exc}") from None
        if control.verb not in VERBS:
            raise ValueError(f"unknown control verb {control.verb!r} (one of {', '.join(VERBS)})")
        if control.verb in ("seek", "rate") and control.value is None:
            raise ValueError(f"control verb {control.verb!r} needs a value")
        if control.verb == "pause":
            self.pause()
        elif control.verb == "resume":
            self.resume()
        elif control.verb == "seek":
            if not math.isfinite(control.value) or control.value < 0:  # type: ignore[arg-type]
                raise ValueError(f"seek: expected simulated seconds >= 0, got {control.value}")
            self.seek(round(control.value * 1e9))  # type: ignore[operator]
        elif control.verb == "rate":
            self.set_rate(control.value)  # type: ignore[arg-type]
        return self.status()

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            payload = None if query.payload is None else query.payload.to_bytes()
            status = self.handle(payload)
        except ValueError as exc:
            with contextlib.suppress(Exception):
                query.reply_err(str(exc).encode())
            return
        with contextlib.suppress(Exception):
            query.reply(query.key_expr, codec.encode(status))

    # -- publishing (the calling thread) -------------------------------------------------
    def run(self) -> int:
        """Publish until the plan is done (never with ``loop``) or :meth:`stop`; the number sent."""
        self._queryable = self.session.declare_queryable(keys.key(self.run_id, keys.REPLAY, "control"), self._on_query)
        try:
            self._declare()
            started = time.monotonic()
            self._play()
            self._flush()
            self.play_s = time.monotonic() - started
        finally:
            self._close()
        return self._sent

    def _declare(self) -> None:
        for key in [self._clock_key, *dict.fromkeys(p.key for p in self.plan)]:
            self._publishers[key] = self.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
        # One shared bound: a key no one subscribes to would otherwise cost a wait each.
        deadline = time.monotonic() + self.matching_s
        waiting = list(self._publishers.values())
        while waiting and time.monotonic() < deadline:
            waiting = [p for p in waiting if not p.matching_status.matching]
            if waiting:
                time.sleep(0.001)

    def _play(self) -> None:
        clock = self._publishers[self._clock_key]
        last_clock: int | None = None
        while True:
            with self._cond:
                item = self._wait_turn()
                if item is None:
                    return
                index, planned = item
                sim_ns = planned.record.sim_ns
                self._next = index + 1
                self._sim_ns = sim_ns
            if sim_ns != last_clock:
                clock.put(codec.encode(ReplayClock(sim_ns)))
                last_clock = sim_ns
            self._publishers[planned.key].put(planned.record.data)
            with self._cond:
                self._sent += 1

    def _wait_turn(self) -> tuple[int, Planned] | None:
        """Under the lock: the next record once its time has come; ``None`` when done or stopped."""
        while not self._stopped:
            if self._next >= len(self.plan):
                if not self.loop or not self.plan:
                    self._finished = True
                    return None
                self._next, self._anchor, self._sim_ns = 0, None, self._times[0]
                continue
            if self._paused:
                self._cond.wait(_TICK_S)
                continue
            index = self._next
            planned = self.plan[index]
            if self.max_speed:
                return index, planned
            now = time.monotonic()
            if self._anchor is None:
                self._anchor = (now, min(self._sim_ns, planned.record.sim_ns))
            wall0, sim0 = self._anchor
            due = wall0 + (planned.record.sim_ns - sim0) / 1e9 / self._rate
            if due <= now:
                return index, planned
            self._cond.wait(min(due - now, _TICK_S))
        return None

    def _flush(self) -> None:
        """Return once the router has everything published (a query travels behind the samples;
        a recorder on the run answers it too, which proves it got them): closing the session
        with samples still queued can lose them."""
        with contextlib.suppress(Exception):
            for _ in self.session.get(keys.key(self.run_id, keys.ACK, "recorder"), timeout=FLUSH_S):
                pass

    def _close(self) -> None:
        for publisher in self._publishers.values():
            with contextlib.suppress(Exception):
                publisher.undeclare()
        self._publishers.clear()
        if self._queryable is not None:
            with contextlib.suppress(Exception):
                self._queryable.undeclare()
            self._queryable = None


def _check_rate(rate: float) -> None:
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate <= 0:
        raise ValueError(f"rate must be a positive finite number, got {rate!r}")


def bench(path: Path | str) -> dict[str, float]:
    """``--max`` replay of ``path`` beside a bare Zenoh publisher putting the same payloads.

    Both run in this process, into one router, with one subscriber on ``swarm/**`` that must
    receive everything (each time runs until it has). ``replay_play_s``: the player's own time
    from its first put to its end-of-replay flush (without declaring its publishers). ``sim_s``: the simulated
    span of the recording; ``*_rtf``: simulated seconds per wall second.
    """
    from beaconswarm.bus import session as bus_session

    recs = list(records(Path(path)))
    run = recorded_run(recs)
    plan = select(recs)
    sim_s = (plan[-1].record.sim_ns - plan[0].record.sim_ns) / 1e9 if plan else 0.0
    counts = {"n": 0, "want": len(plan) + len({p.record.sim_ns for p in plan})}
    arrived = threading.Event()
    lock = threading.Lock()

    def count(_sample: zenoh.Sample) -> None:
        with lock:
            counts["n"] += 1
            if counts["n"] >= counts["want"]:
                arrived.set()

    def delivered() -> None:
        if not arrived.wait(10.0):
            raise RuntimeError(f"bench: the subscriber got {counts['n']} of {counts['want']} messages")

    with bus_session.router() as where, bus_session.client(where) as sub, bus_session.client(where) as pub:
        subscriber = sub.declare_subscriber(f"{keys.ROOT}/**", count)
        try:
            player = Player(pub, plan, run, max_speed=True)
            t0 = time.monotonic()
            player.run()
            delivered()
            replay_s = time.monotonic() - t0
            play_s = player.play_s
            with lock:
                arrived.clear()
                counts["want"] += len(plan)

            publishers = {k: pub.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK,
                                                   reliability=zenoh.Reliability.RELIABLE)
                          for k in dict.fromkeys(p.key for p in plan)}
            for publisher in publishers.values():
                bus_session._await_matching(publisher)
            t0 = time.monotonic()
            for planned in plan:
                publishers[planned.key].put(planned.record.data)
            delivered()
            bare_s = time.monotonic() - t0
            for publisher in publishers.values():
                publisher.undeclare()
        finally:
            subscriber.undeclare()
    return {"messages": len(plan), "sim_s": sim_s, "replay_wall_s": replay_s, "replay_play_s": play_s,
            "bare_wall_s": bare_s, "replay_play_rtf": sim_s / play_s if play_s else math.inf,
            "replay_rtf": sim_s / replay_s if replay_s else math.inf,
            "bare_rtf": sim_s / bare_s if bare_s else math.inf,
            "ratio": bare_s / replay_s if replay_s else math.inf, "received": counts["n"]}
