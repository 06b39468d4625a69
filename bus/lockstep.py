"""Lockstep simulated time: seeds, the radio inbox and the agent side of the tick protocol.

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
"""

from __future__ import annotations

import hashlib
import queue
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import msgspec
import numpy as np

from bus import channel, keys
from bus.channel import Decision, Link
from bus.messages import (
    ChannelReport,
    Done,
    Hello,
    Links,
    Radio,
    RadioBody,
    Sense,
    State,
    Stats,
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
    """A receiver's radio messages: waiting for a decision, then held until their deliver tick."""

    def __init__(self, me: str) -> None:
        self.me = me
        self._waiting: dict[tuple[str, int], Radio] = {}
        self._held: list[tuple[int, str, int, int, Radio]] = []

    def add(self, message: Radio) -> None:
        """File one transmission as it comes off the wire (any order; own ones are ignored)."""
        if message.src != self.me and message.dst in ("*", self.me):
            self._waiting[(message.src, message.seq)] = message

    def missing(self, wanted: Sequence[tuple[str, int]]) -> int:
        """How many of the ``wanted`` transmissions ``(src, seq)`` have not arrived yet."""
        return sum(1 for w in wanted if tuple(w) not in self._waiting)

    def decide(
        self,
        tick: int,
        wanted: Sequence[tuple[str, int]],
        row: Mapping[str, Link],
        decide: Callable[[str, str, int, Link], Decision],
    ) -> tuple[list[tuple[str, int, int, int]], list[tuple[str, int, str]]]:
        """Take the channel decision for each ``wanted`` transmission, in (src, seq) order.

        ``decide(src, dst, seq, link)`` is the channel model; ``row`` the receiver's links (a
        sender not in it is out of range). Returns ``(delivered, dropped)`` as in
        :class:`bus.messages.ChannelReport`. Requires :meth:`missing` to be 0.
        """
        delivered: list[tuple[str, int, int, int]] = []
        dropped: list[tuple[str, int, str]] = []
        for src, seq in sorted(tuple(w) for w in wanted):
            message = self._waiting.pop((src, seq))
            decision = decide(src, self.me, seq, row.get(src, channel.OUT_OF_RANGE))
            if decision.delivered:
                at = tick + decision.deliver_tick_offset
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


class StepResult(msgspec.Struct):
    """What an agent's behaviour returns for one tick."""

    command: tuple[float, float] | None = None
    #: Transmissions ``(dst, body)``; ``dst`` is ``"*"`` or an agent id.
    transmit: list[tuple[str, RadioBody]] = []
    state: State | None = None


class Behaviour(Protocol):
    """The science side of an agent process: one call per tick, no I/O."""

    kind: str
    #: Robots are woken by their sense reading each tick; others by their ``links`` row.
    needs_sense: bool

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> StepResult: ...


class _Stop(Exception):
    pass


def install_stop_signals(flag: threading.Event) -> None:
    """SIGTERM sets ``flag`` (orderly stop); SIGINT is ignored (the launcher orchestrates)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: flag.set())


def run_agent(bus, me: str, behaviour: Behaviour, run_seed: int, stop: threading.Event | None = None) -> str:
    """Run agent ``me`` on ``bus`` (a :class:`bus.session.Bus`) until the final tick.

    An agent handles exactly the ticks it is woken for: a robot by its sense reading (every
    tick), a beacon by its ``links`` row (whenever it has messages to decide, a delayed one
    falls due, and at the first and last tick). Nobody but the launcher and the recorder
    follows the ``clock``. Returns why it ended: ``"final"``,
    ``"stopped"`` (SIGTERM / ``stop``) or ``"world gone"``. Publishes ``stats/<me>`` before
    returning in every case.
    """
    stop = stop or threading.Event()
    world_gone = threading.Event()
    sense_key = bus.key(keys.SENSE, me)
    links_key = bus.key(keys.LINKS, me)
    end_key = bus.key(keys.CONTROL, "end")
    released = threading.Event()
    bus.subscribe(end_key)
    bus.subscribe(links_key)
    if behaviour.needs_sense:
        bus.subscribe(sense_key)
    for expression in keys.radio_to(bus.run, me):
        bus.subscribe(expression)

    def on_alive(process: str, alive: bool) -> None:
        if process == "world" and not alive:
            world_gone.set()

    bus.watch_alive(on_alive, "world")
    import os

    bus.publish(keys.HELLO, me, Hello(sim_ns=0, id=me, kind=behaviour.kind, pid=os.getpid()))  # type: ignore[arg-type]
    bus.declare_alive(me)

    inbox = RadioInbox(me)
    senses: dict[int, Sense] = {}
    rows: dict[int, Links] = {}
    seq = -1
    tick = 0
    reason = "final"
    last_ns = 0

    def take(key: str, payload: bytes) -> None:
        _, kind, _ = keys.split(key)
        if kind == keys.RADIO:
            message = bus.decode(payload, Radio, key)
            if message is not None:
                inbox.add(message)
        elif key == sense_key:
            s = bus.decode(payload, Sense, key)
            if s is not None and s.tick >= tick:
                senses[s.tick] = s
        elif key == links_key:
            row = bus.decode(payload, Links, key)
            if row is not None and row.tick >= tick:
                rows[row.tick] = row
        elif key == end_key:
            released.set()

    def pump(until: Callable[[], bool]) -> None:
        """Take inbound messages until ``until()`` holds (raises :class:`_Stop` when told to stop)."""
        # A beacon may sleep for the whole run: only the world's liveliness (and SIGTERM) end a
        # wait, never a wall-clock timeout.
        while not until():
            if stop.is_set():
                raise _Stop("stopped")
            if world_gone.is_set() and not senses and not rows:
                raise _Stop("world gone")
            try:
                take(*bus.inbox.get(timeout=0.2))
            except queue.Empty:
                pass
            while True:  # drain without blocking before checking again
                try:
                    take(*bus.inbox.get_nowait())
                except queue.Empty:
                    break

    def decide(src: str, dst: str, q: int, link: Link) -> Decision:
        return channel.decide(run_seed, src, dst, q, link)

    try:
        while True:
            # The tick's wake-up: a robot's sense reading (every tick), a beacon's links row.
            if behaviour.needs_sense:
                pump(lambda: bool(senses))
                tick = min(senses)
                sense: Sense | None = senses.pop(tick)
                with_row, sim_ns, final = sense.row, sense.sim_ns, sense.final
            else:
                pump(lambda: bool(rows))
                tick = min(rows)
                sense, with_row, sim_ns, final = None, True, rows[tick].sim_ns, rows[tick].final
            pump(lambda: not with_row or (tick in rows and inbox.missing(rows[tick].messages) == 0))
            row = rows.pop(tick, None)
            if row is not None:
                delivered, dropped = inbox.decide(tick, row.messages, row.links, decide)
                if delivered or dropped:
                    bus.publish(
                        keys.CHANNEL,
                        me,
                        ChannelReport(sim_ns=sim_ns, tick=tick, receiver=me, delivered=delivered, dropped=dropped),
                    )
            result = behaviour.step(tick, sim_ns, sense, inbox.due(tick))
            sent: list[tuple[int, str]] = []
            for dst, body in result.transmit:
                seq += 1
                bus.publish_key(keys.radio(bus.run, me, dst), Radio(sim_ns=sim_ns, src=me, seq=seq, tick=tick, dst=dst, body=body))
                sent.append((seq, dst))
            if result.state is not None:
                bus.publish(keys.STATE, me, result.state)
            bus.publish(
                keys.DONE,
                me,
                Done(
                    sim_ns=sim_ns,
                    tick=tick,
                    agent=me,
                    high_water=seq,
                    command=result.command,
                    sent=sent,
                    wake=inbox.next_due(tick),
                ),
            )
            last_ns = sim_ns
            tick += 1
            if final:
                # Stay until the world releases us (``control/end``, or it is gone): leaving at
                # once ends this agent's liveliness token, and that end can reach the world
                # before its Done does (seen with 1000 agents) — recorded as a crash.
                while not (released.is_set() or world_gone.is_set() or stop.is_set()):
                    try:
                        take(*bus.inbox.get(timeout=0.1))
                    except queue.Empty:
                        pass
                break
    except _Stop as exc:
        reason = str(exc)
    finally:
        bus.publish(keys.STATS, me, Stats(sim_ns=last_ns, process=me, published=bus.published(), malformed=bus.malformed))
        bus.flush_to_recorder()
    if reason != "final":
        print(f"[{me}] ended at tick {tick}: {reason}", file=sys.stderr, flush=True)
    return reason


def serve(connect: str, run: str, me: str, behaviour: Behaviour, run_seed: int) -> str:
    """Body of one agent process: open a session to ``connect``, run ``behaviour`` as ``me``
    until the final tick (or SIGTERM), and close everything. Returns :func:`run_agent`'s reason."""
    from bus import session

    stop = threading.Event()
    install_stop_signals(stop)
    with session.client(connect) as zs:
        bus = session.Bus(zs, run, me)
        try:
            return run_agent(bus, me, behaviour, run_seed, stop)
        finally:
            bus.close()
