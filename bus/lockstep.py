"""Lockstep simulated time: seeds, the radio inbox, the step contract and the agent side of the tick protocol.

The protocol (design notes, "Time and determinism"): every agent's ``Done(k-1)`` lists what
it transmitted (seq, dst); the world announces tick k after sending each receiver with
something to decide its ``links`` row: the transmissions ``(src, seq)`` addressed to it or
broadcast, and the links to their senders. An agent handles tick k only once it holds its
sense, its row and every message the row names. It then takes the channel decision for each
in canonical order (src, seq), holds delivered copies until their deliver tick, processes what
is due in canonical order (deliver tick, src, seq, copy), and answers ``Done(k)``. A unicast
travels on ``radio/<src>/<dst>`` and reaches only its addressee (and the recorder).
Arrival order on the wire never reaches a computation, and neither does the wall clock (it only
bounds how long a process waits before it gives up).

:class:`AgentCore` is that protocol as a state machine over a transport (:class:`bus.transport.Transport`):
``take`` files an inbound message, ``poll`` runs every step that is ready. :func:`run_agent`
drives it from a Zenoh session's inbox (one process per agent); :mod:`bus.inproc` drives many in
one process. Both give the same messages, hence the same recording.
"""

from __future__ import annotations

import hashlib
import os
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import msgspec
import numpy as np

from beaconswarm.agents.scenario.ids import spawned_id
from beaconswarm.bus import channel, keys, radio
from beaconswarm.bus.channel import Decision, Link
from beaconswarm.bus.transport import reject_counted
from beaconswarm.bus.messages import (
    ChannelReport,
    Done,
    Event,
    Hello,
    Links,
    Radio,
    Sense,
    Spawn,
    State,
    Stats,
    decode_body,
)

def stable_hash(name: str) -> int:
    """A 64-bit hash of ``name`` that is the same in every process and run (unlike ``hash``)."""
    return int.from_bytes(hashlib.blake2b(name.encode(), digest_size=8).digest(), "little")


def seed_sequence(run_seed: int, name: str) -> np.random.SeedSequence:
    """The seed of process ``name`` (``"world"`` or an agent id) in a run seeded ``run_seed``."""
    return np.random.SeedSequence([int(run_seed), stable_hash(name)])


def rng(run_seed: int, name: str) -> np.random.Generator:
    """The random generator of process ``name``: a function of (run seed, name) only."""
    return np.random.default_rng(seed_sequence(run_seed, name))


class RadioInbox:
    """A receiver's radio messages: waiting for a decision, then held until their deliver tick.

    ``model``: the receiver's radio models (:class:`bus.channel.ReceiverModel`; None: the range
    disk's rules only). With an ordered jitter a link never reorders: a message is held at
    least until the one before it from the same sender; with a receive capacity the messages
    let through queue for it in canonical order (one full -> dropped, reason ``queue``).
    """

    def __init__(self, me: str, model: channel.ReceiverModel | None = None) -> None:
        self.me = me
        self.model = model if model is not None and model.active else None
        self._waiting: dict[tuple[str, int], Radio] = {}
        self._held: list[tuple[int, str, int, int, Radio]] = []
        self._last_at: dict[str, int] = {}  # per sender, the latest deliver tick so far (ordered jitter)
        receive = self.model.receive_bits if self.model is not None else None
        self._receive = radio.SenderQueue(receive, self.model.queue) if receive is not None else None

    def add(self, message: Radio) -> None:
        """File one transmission as it comes off the wire (any order; own ones are ignored)."""
        if message.src != self.me and message.dst in ("*", self.me):
            self._waiting[(message.src, message.seq)] = message

    def forget_before(self, tick: int) -> None:
        """Drop waiting transmissions sent before ``tick`` that no row named (a broadcast this
        receiver was out of range of: the world never asks it to decide those)."""
        if self._waiting:
            self._waiting = {k: m for k, m in self._waiting.items() if m.tick >= tick}

    def missing(self, wanted: Sequence[tuple[str, int]]) -> int:
        """How many of the ``wanted`` transmissions ``(src, seq)`` have not arrived yet."""
        return sum(1 for w in wanted if tuple(w) not in self._waiting)

    def decide(
        self,
        tick: int,
        wanted: Sequence[tuple[str, int]],
        row: Mapping[str, Link],
        decide: Callable[..., Decision],
        damage: Callable[[Radio], Radio] | None = None,
    ) -> tuple[list[tuple[str, int, int, int]], list[tuple[str, int, str]]]:
        """Take the channel decision for each ``wanted`` transmission, in (src, seq) order.

        ``decide(src, dst, seq, link[, bits, model, queued])`` is the channel model
        (:func:`bus.channel.decide`'s arguments after the run seed; the last three only with
        radio models, :attr:`model`); ``row`` the receiver's
        links (a sender not in it is out of range; a link's ``queue`` holds the sender's
        verdicts on its messages in seq order). ``damage(message)``: what a corrupting link
        delivers instead. Returns ``(delivered, dropped)`` as in
        :class:`bus.messages.ChannelReport`. Requires :meth:`missing` to be 0.
        """
        delivered: list[tuple[str, int, int, int]] = []
        dropped: list[tuple[str, int, str]] = []
        model = self.model
        nth: dict[str, int] = {}
        ordered = model is not None and model.jitter is not None and model.jitter.ordered
        for src, seq in sorted(tuple(w) for w in wanted):
            message = self._waiting.pop((src, seq))
            link = row.get(src, channel.OUT_OF_RANGE)
            k = nth[src] = nth.get(src, -1) + 1
            queued = link.queue[k] if k < len(link.queue) else 0
            bits = channel.message_bits(message.body) if model is not None else 0
            decision = decide(src, self.me, seq, link) if model is None else decide(src, self.me, seq, link, bits, model, queued)
            if decision.delivered:
                at = tick + decision.deliver_tick_offset
                if self._receive is not None:
                    wait = self._receive.offer(tick, [bits * decision.copies or 8])[0]
                    if wait < 0:
                        dropped.append((src, seq, channel.QUEUE_REASON))
                        continue
                    at += wait
                if ordered:
                    at = max(at, self._last_at.get(src, at))
                    self._last_at[src] = at
                if decision.corrupt and damage is not None:
                    message = damage(message)
                delivered.append((src, seq, decision.copies, at))
                for copy in range(decision.copies):
                    self._held.append((at, src, seq, copy, message))
            else:
                dropped.append((src, seq, decision.reason or "loss"))
        return delivered, dropped

    def next_due(self, tick: int) -> int | None:
        """The earliest deliver tick after ``tick`` among the held messages (None if none)."""
        later = [h[0] for h in self._held if h[0] > tick]
        return min(later) if later else None

    def due(self, tick: int) -> list[Radio]:
        """Pop the held messages whose deliver tick is ``<= tick``, in (deliver tick, src, seq, copy) order."""
        ready = sorted((h for h in self._held if h[0] <= tick), key=lambda h: h[:4])
        if ready:
            self._held = [h for h in self._held if h[0] > tick]
        return [h[4] for h in ready]


class SpawnRequest(msgspec.Struct, frozen=True):
    """A new agent a step asks for: its ``kind`` (``"beacon"`` | ``"robot"``), its scenario
    table ``spec`` (as in ``[[beacons]]`` / ``[[robots]]``, without ``id``: the runtime names it
    ``<me>.<n>``), and ``here``: placed at this agent's TRUE position (a robot dropping a
    beacon where it really is) instead of the position in ``spec``."""

    kind: str
    spec: dict[str, Any]
    here: bool = False


class StepResult(msgspec.Struct):
    """What a behaviour returns for one tick (the open step contract).

    ``actuation``: interpreted by the agent's body model (:mod:`agents.world.bodies`) until the
    next tick — wheel speeds ``(w_right, w_left)`` for a unicycle, ``(vx, vy)`` for a holonomic
    point, ignored by a static body; None stands still. ``transmit``: radio messages
    ``(dst, body)``, ``dst`` ``"*"`` (broadcast) or an agent id. ``state``: sent in this
    tick's ``Done``. ``wake``: a later tick at which to be woken even if nothing arrives (a
    timer; ignored unless > the current tick). ``spawn``: agents to start (they join at the
    next tick). ``leave``: this agent is finished and leaves after this tick. ``events``:
    ``(kind, data)`` pairs published on ``event/<me>`` (:class:`bus.messages.Event`), the
    record of what the behaviour decided and from what. ``idle``: an agent woken every tick has
    nothing to do until a message arrives (a run that ends when quiet may end).
    """

    actuation: tuple[float, ...] | None = None
    transmit: list[tuple[str, Any]] = []
    state: State | None = None
    wake: int | None = None
    spawn: list[SpawnRequest] = []
    leave: bool = False
    events: list[tuple[str, dict[str, Any]]] = []
    idle: bool = False


class Behaviour(Protocol):
    """The science side of an agent: one call per tick it is woken for, no I/O.

    ``sense`` is its sensor reading (None for an agent without sensors), ``received`` the radio
    messages delivered to it at this tick, in canonical order, bodies decoded.
    """

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> StepResult: ...


class AgentCore:
    """The agent side of the lockstep protocol, as a state machine (no threads, no waiting).

    ``me`` is woken by its sense reading if ``sensed`` (it has sensors), else by its ``links``
    row. Feed every inbound sample to :meth:`take`; :meth:`poll` then runs each tick that is
    complete. ``finished`` is set once the world released the agent (``control/end`` after the
    final tick, or ``leave/<me>``). Nothing here looks at a clock.
    """

    def __init__(self, transport: Any, me: str, behaviour: Behaviour, run_seed: int, *, sensed: bool,
                 kind: str, behaviour_name: str = "", join_ns: int = 0,
                 raise_at: Mapping[int, str] | None = None, slow: Mapping[int, float] | None = None,
                 radio_model: channel.ReceiverModel | None = None) -> None:
        self.transport = transport
        self.me = me
        self.behaviour = behaviour
        self.run_seed = int(run_seed)
        self.sensed = sensed
        self.kind = kind
        self.behaviour_name = behaviour_name
        self.inbox = RadioInbox(me, radio_model)
        #: Whether this agent's Done lists the size of each transmission (the world's queue or energy models).
        self.sizes = radio_model is not None and radio_model.sizes
        self.senses: dict[int, Sense] = {}
        self.rows: dict[int, Links] = {}
        self.seq = -1
        self.tick = 0
        self.last_ns = join_ns
        self.spawned = 0
        self.final_done = False  # answered the final tick or said it leaves: waiting for release
        self.finished = False
        self.undecodable = 0  # delivered radio bodies no registered body type matches
        self.answer: Done | None = None  # the Done of the last tick this agent played
        self.answered_again = 0  # times it published that Done again (see _answer_again)
        #: Scripted faults of this agent (agents.world.faults): tick -> the message a ``raise``
        #: throws at its first step at or after it; tick -> wall seconds a ``slow`` answer waits.
        self.raise_at = dict(raise_at or {})
        self.slow = dict(slow or {})
        self._sense_key = transport.key(keys.SENSE, me)
        self._links_key = transport.key(keys.LINKS, me)
        self._end_key = transport.key(keys.CONTROL, "end")
        self._leave_key = transport.key(keys.LEAVE, me)

    def subscriptions(self) -> list[str]:
        """Key expressions this agent listens on (radio: every broadcast and its unicasts)."""
        wanted = [self._end_key, self._leave_key, self._links_key]
        if self.sensed:
            wanted.append(self._sense_key)
        return wanted + keys.radio_to(self.transport.run, self.me)

    def start(self) -> None:
        """Subscribe, say ``hello`` (the world starts ticking for this agent only after it)."""
        for expression in self.subscriptions():
            self.transport.subscribe(expression)
        self.transport.publish(
            keys.HELLO, self.me,
            Hello(sim_ns=self.last_ns, id=self.me, kind=self.kind, pid=os.getpid(), behaviour=self.behaviour_name),  # type: ignore[arg-type]
        )
        self.transport.declare_alive(self.me)

    # ------------------------------------------------------------------ inbound

    def take(self, key: str, payload: bytes) -> None:
        """File one inbound sample (any order); malformed ones are counted by the transport."""
        t = self.transport
        if key == self._sense_key:
            s = t.decode(payload, Sense, key)
            if s is not None and s.agent != self.me:
                self._reject(key, f"a reading for {s.agent!r}")
            elif s is not None and s.tick >= self.tick and self._first(self.senses, s.tick, s, key):
                self.senses[s.tick] = s
            elif s is not None:
                self._answer_again(s.tick)
        elif key == self._links_key:
            row = t.decode(payload, Links, key)
            if row is not None and row.tick >= self.tick and self._first(self.rows, row.tick, row, key):
                self.rows[row.tick] = row
                for k, p in t.fetch_radio(row.messages):
                    self.take(k, p)
            elif row is not None and not self.sensed:
                self._answer_again(row.tick)
        elif key == self._end_key or key == self._leave_key:
            # The release: only once this agent answered its last tick (a release before that
            # would not be the world's, which sends it only after taking that Done).
            self.finished = self.final_done
        else:
            message = t.decode(payload, Radio, key)
            if message is not None and key != _radio_key(t.run, message):
                self._reject(key, f"a transmission of {message.src!r} to {message.dst!r}")
            elif message is not None:
                self.inbox.add(message)

    def _first(self, held: dict[int, Any], tick: int, message: Any, key: str) -> bool:
        """Whether ``message`` for ``tick`` is new: a verbatim repeat (the world's resend) is
        dropped quietly, a different second one rejected (one tick has one reading, one row)."""
        if tick not in held:
            return True
        if held[tick] != message:
            self._reject(key, f"a second, different message for tick {tick}")
        return False

    def _reject(self, key: str, why: str) -> None:
        reject_counted(self.transport, self.me, key, why)

    def _answer_again(self, tick: int) -> None:
        """The message that woke this agent for ``tick`` came again after it answered: the world
        resent it (agents.world.clock.RESEND_S) for want of that answer, lost when a session to
        the router dropped and reconnected. Publish the same Done again (the world takes one, a
        verbatim repeat counts once in the digest and in :meth:`stats`)."""
        if self.answer is not None and self.answer.tick == tick:
            self.transport.publish(keys.DONE, self.me, self.answer)
            self.answered_again += 1

    # ------------------------------------------------------------------ ticks

    def _wake(self) -> tuple[int, Sense | None, bool, int, bool] | None:
        """The earliest complete tick: ``(tick, sense, with_row, sim_ns, final)``, or None."""
        if self.sensed:
            if not self.senses:
                return None
            tick = min(self.senses)
            sense = self.senses[tick]
            with_row, sim_ns, final = sense.row, sense.sim_ns, sense.final
        else:
            if not self.rows:
                return None
            tick = min(self.rows)
            sense, with_row, sim_ns, final = None, True, self.rows[tick].sim_ns, self.rows[tick].final
        if with_row and (tick not in self.rows or self.inbox.missing(self.rows[tick].messages)):
            return None
        return tick, sense, with_row, sim_ns, final

    def poll(self) -> bool:
        """Run every tick that is complete; True if one ran."""
        ran = False
        while not self.final_done:
            wake = self._wake()
            if wake is None:
                break
            self._step(*wake)
            ran = True
        return ran

    def _decide(self, src: str, dst: str, seq: int, link: Link, bits: int = 0,
                model: channel.ReceiverModel | None = None, queued: int = 0) -> Decision:
        return channel.decide(self.run_seed, src, dst, seq, link, bits, model, queued)

    def _damage(self, message: Radio) -> Radio:
        data = channel.corrupted(bytes(message.body), self.run_seed, message.src, self.me, message.seq)
        return msgspec.structs.replace(message, body=msgspec.Raw(data))

    def _received(self, tick: int) -> list[Radio]:
        out = []
        for message in self.inbox.due(tick):
            try:
                body = decode_body(message.body)
            except (msgspec.DecodeError, msgspec.ValidationError) as exc:
                self.undecodable += 1
                self.transport.malformed += 1
                print(f"[{self.me}] undecodable radio body from {message.src}: {exc}", file=sys.stderr, flush=True)
                continue
            out.append(msgspec.structs.replace(message, body=body))
        return out

    def _step(self, tick: int, sense: Sense | None, with_row: bool, sim_ns: int, final: bool) -> None:
        t, me = self.transport, self.me
        self.senses.pop(tick, None)
        self.tick = tick
        row = self.rows.pop(tick, None) if with_row else None
        if row is not None:
            delivered, dropped = self.inbox.decide(tick, row.messages, row.links, self._decide, self._damage)
            if delivered or dropped:
                t.publish(keys.CHANNEL, me, ChannelReport(sim_ns=sim_ns, tick=tick, receiver=me, delivered=delivered, dropped=dropped))
        self.inbox.forget_before(tick)
        received = self._received(tick)
        try:
            due = [k for k in self.raise_at if k <= tick]
            if due:
                raise InjectedFault(self.raise_at.pop(min(due)))
            result = self.behaviour.step(tick, sim_ns, sense, received)
        except Exception as exc:
            # Recorded before the process ends (the world then records it crashed).
            t.publish(keys.EVENT, me, Event(sim_ns=sim_ns, tick=tick, agent=me, kind="exception", data=exception_record(exc)))
            raise AgentCrashed(f"{me}: {type(exc).__name__} at tick {tick}: {exc}") from exc
        sent: list[tuple[int, str]] = []
        bits: list[int] = []
        for dst, body in result.transmit:
            self.seq += 1
            t.publish_key(keys.radio(t.run, me, dst), Radio(sim_ns=sim_ns, src=me, seq=self.seq, tick=tick, dst=dst, body=body))
            sent.append((self.seq, dst))
            if self.sizes:
                bits.append(channel.message_bits(body))
        for kind, data in result.events:
            t.publish(keys.EVENT, me, Event(sim_ns=sim_ns, tick=tick, agent=me, kind=kind, data=data))
        spawn = []
        for request in result.spawn:
            self.spawned += 1
            spawn.append(Spawn(id=spawned_id(me, self.spawned), kind=request.kind, spec=dict(request.spec), here=request.here))  # type: ignore[arg-type]
        due = self.inbox.next_due(tick)
        timer = result.wake if result.wake is not None and result.wake > tick else None
        wake = min((w for w in (due, timer) if w is not None), default=None)
        actuation = None if result.actuation is None else tuple(float(a) for a in result.actuation)
        if tick in self.slow:
            time.sleep(self.slow[tick])  # a ``slow`` fault: late by the wall clock, nothing else
        self.answer = Done(sim_ns=sim_ns, tick=tick, agent=me, actuation=actuation, sent=sent, wake=wake, spawn=spawn,
                           leave=bool(result.leave) and not final, idle=bool(result.idle), state=result.state,
                           bits=bits if self.sizes else msgspec.UNSET)
        t.publish(keys.DONE, me, self.answer)
        self.last_ns = sim_ns
        self.tick = tick + 1
        if final or result.leave:
            # Stay until the world releases us (``control/end`` / ``leave/<me>``): leaving at once
            # ends this agent's liveliness token, and that end can reach the world before its
            # Done does (seen with 1000 agents) — recorded as a crash.
            self.final_done = True

    def stats(self) -> Stats:
        """Publish counters; a Done published again counts once (as the world's resends do)."""
        published = self.transport.published()
        if self.answered_again:
            published[self.transport.key(keys.DONE, self.me)] -= self.answered_again
        return Stats(sim_ns=self.last_ns, process=self.me, published=published, malformed=self.transport.malformed)


class _Stop(Exception):
    pass


class InjectedFault(RuntimeError):
    """What a scripted ``raise`` fault throws inside an agent's step."""


class AgentCrashed(RuntimeError):
    """An exception escaped the agent's behaviour: recorded (``event/<agent>``, kind
    ``exception``), then the agent's process ends."""


def exception_record(exc: BaseException) -> dict[str, Any]:
    """An escaped exception as recorded: its type, message and the frames from the agent's step
    down, each ``package/module.py:line in function`` (paths below the installation, so that the
    record is the same on every machine and in one process or many)."""
    frames = traceback.extract_tb(exc.__traceback__)
    first = next((i for i, f in enumerate(frames) if f.name == "_step" and f.filename.endswith("lockstep.py")), 0)
    return {
        "type": type(exc).__name__,
        "message": str(exc),
        "frames": [f"{_relative(f.filename)}:{f.lineno} in {f.name}" for f in frames[first:]],
    }


def _relative(filename: str) -> str:
    """``filename`` from the project's package it is in (the innermost), else its base name."""
    parts = filename.replace(os.sep, "/").split("/")
    roots = [i for i, part in enumerate(parts[:-1]) if part in ("agents", "bus", "launcher", "recordings")]
    return "/".join(parts[roots[-1]:]) if roots else parts[-1]


def _radio_key(run: str, message: Radio) -> str | None:
    """The key ``message`` must arrive on (None when its ids are not key chunks at all)."""
    try:
        return keys.radio(run, message.src, message.dst)
    except ValueError:
        return None


def install_stop_signals(flag: threading.Event, wake: Callable[[], None] | None = None) -> None:
    """SIGTERM sets ``flag`` (orderly stop) and calls ``wake`` (to end a blocking wait at once);
    SIGINT is ignored (the launcher orchestrates)."""

    def on_term(*_: object) -> None:
        flag.set()
        if wake is not None:
            wake()

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, on_term)


#: What :func:`run_agent`'s inbox yields to end a wait (world gone, SIGTERM): no key is empty.
_WAKE = ("", b"")
#: Wall seconds an agent blocks on its inbox before it looks at its flags again. Only a safety
#: net: the world's end and SIGTERM wake it at once. A short poll costs: 0.2 s took 0.6 ms of CPU
#: per idle process per second here (0.1 ms at 5 s), 0.4 s/s over 667 sleeping beacons.
IDLE_WAIT_S = 5.0


#: Wall seconds the world's liveliness token may stay away before a waiting agent takes the world
#: for gone. A token can vanish and come back while the world lives on: its session to the
#: router dropped and reconnected (seen once with 1000 agents at tick 1 on 2 cores, when every
#: agent ended "world gone" and the world then called them all crashed). A world that really
#: ended also ends the run: the launcher stops the agents (SIGTERM) before this runs out.
WORLD_GRACE_S = 10.0


def run_agent(bus: Any, core: AgentCore, stop: threading.Event | None = None,
              world_grace_s: float = WORLD_GRACE_S) -> str:
    """Drive ``core`` from ``bus`` (a :class:`bus.session.Bus`) until the world releases it.

    Returns why it ended: ``"final"`` (released), ``"stopped"`` (SIGTERM / ``stop``) or
    ``"world gone"`` (the world's token away for ``world_grace_s`` while this agent waits for a
    tick; at once if it has answered its last one). Publishes ``stats/<me>`` and waits for the
    recorder's flush barrier before returning in every case.
    """
    stop = stop or threading.Event()
    lost: list[float | None] = [None]  # when the world's token vanished, while it stays away

    def on_alive(process: str, alive: bool) -> None:
        if process == "world":
            lost[0] = None if alive else time.monotonic()  # one store: the main thread reads it whole
            bus.inbox.put(_WAKE)

    def take(item: tuple[str, bytes]) -> None:
        if item is not _WAKE:
            core.take(*item)

    bus.watch_alive(on_alive, "world")
    core.start()
    reason = "final"
    try:
        # A beacon may sleep for the whole run: only the world's liveliness (and SIGTERM) end a
        # wait, never a wall-clock timeout.
        while not core.finished:
            if stop.is_set():
                raise _Stop("stopped")
            wait = 0.1 if core.final_done else IDLE_WAIT_S
            since = lost[0]
            if since is not None and core.final_done:
                break  # answered its last tick: only the release was still to come
            if since is not None and not (core.senses or core.rows):
                away = time.monotonic() - since
                if away >= world_grace_s:
                    raise _Stop("world gone")
                wait = min(wait, world_grace_s - away)
            try:
                take(bus.inbox.get(timeout=wait))
            except queue.Empty:
                continue
            while True:  # drain without blocking before stepping
                try:
                    take(bus.inbox.get_nowait())
                except queue.Empty:
                    break
            core.poll()
    except _Stop as exc:
        reason = str(exc)
    finally:
        bus.publish(keys.STATS, core.me, core.stats())
        bus.flush_to_recorder()
    if reason != "final":
        print(f"[{core.me}] ended at tick {core.tick}: {reason}", file=sys.stderr, flush=True)
    return reason


def serve(connect: str, run: str, core_factory: Callable[[Any], AgentCore]) -> str:
    """Body of one agent process: open a session to ``connect``, build the agent's core on it
    (``core_factory(bus)``), run it until released (or SIGTERM), close everything."""
    from beaconswarm.bus import session

    stop = threading.Event()
    install_stop_signals(stop)
    with session.client(connect) as zs:
        bus = session.Bus(zs, run, "agent")
        install_stop_signals(stop, lambda: bus.inbox.put(_WAKE))
        try:
            core = core_factory(bus)
            bus.process = core.me
            return run_agent(bus, core, stop)
        finally:
            bus.close()
