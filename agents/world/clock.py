"""The world's side of the lockstep protocol, as a state machine over a transport.

:class:`Clock` owns simulated time. Tick k: apply the actuations of tick k-1 (the body models),
let the agents that asked to leave go (``leave/<agent>``), add the agents spawned at k-1
(``join/<agent>``; the launcher starts their processes), wait for their ``hello``, then send
each expected agent its ``links`` row and its sense reading, the truth, and ``Tick(k)``; wait for
the ``Done(k)`` of every expected agent. Expected at k: agents woken every tick, agents with
radio messages to decide, agents whose timer or delayed message falls due, agents at their first
tick, and everyone at the last tick. A broadcast is to be decided only by the agents in radio
range of its sender (the link table of the tick it is decided at).

Nothing here reads a clock itself: the driver hands the clock a wall-time function ``now`` (none
in-process: no process can stall there), and it only bounds how long the clock waits for a ``hello`` or a ``Done`` before it records the
agent as ``stalled``, or for a vanished agent's ``Done`` before it records it as ``crashed``.
Those are the only wall-clock decisions, and each is recorded on ``control/*``.

Scripted faults (:mod:`agents.world.faults`) take effect at the start of their tick, before
anything of it is published; each is recorded on ``control/fault``.

A scenario whose ``[deployment]`` stops when ``"covered"`` ends early once nothing can happen
any more (``control/quiet``): no transmission in flight, no timer set, every agent woken every
tick ``idle``. Beacon spawns beyond the deployment budget are refused (``control/refused``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import msgspec

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.world import World
from beaconswarm.agents.world.medium import Medium
from beaconswarm.agents.world import faults as world_faults
from beaconswarm.bus import keys
from beaconswarm.bus.transport import reject_counted
from beaconswarm.bus.messages import Control, Done, Hello, Join, Leave, Spawn, Stats, Tick

#: Wall seconds the world waits for one tick's ``Done`` messages before declaring the laggards stalled.
STALL_S = 60.0
#: Wall seconds without a new ``Hello`` after which the world starts without the missing agents.
HELLO_S = 120.0
#: Wall seconds a vanished liveliness token waits for that agent's ``Done`` before the agent is
#: called crashed. An agent that finishes the last tick publishes ``Done`` and exits; its token's
#: end reaches the world on another path than the ``Done`` sample and can overtake it (seen under
#: CPU load), so a vanished token alone is not yet a crash.
VANISH_GRACE_S = 5.0
#: Wall seconds an expected agent may stay silent before the world publishes its row and its
#: reading of the tick again (the same bytes: the agent takes a tick once, the digest counts a
#: verbatim repeat once). A put on a key new to the world can be lost: seen once in CI, a joined
#: beacon's first ``links`` row reached no one, not even the recorder, and the run stalled.
RESEND_S = 5.0


class Clock:
    """Lockstep time over ``transport`` for the world of scenario ``s``.

    Call :meth:`start` once, feed every inbound sample to :meth:`take` and call :meth:`poll`
    until :attr:`over`; ``now`` is the driver's wall clock (seconds). ``vanished(agent)`` reports a lost liveliness token.
    ``pace(tick)`` is called before a tick is announced (``--realtime`` sleeps there).
    """

    def __init__(self, s: scn.Scenario, transport: Any, *, stall_s: float = STALL_S, hello_s: float = HELLO_S,
                 pace: Callable[[int], None] | None = None, now: Callable[[], float] = lambda: 0.0,
                 vanish_grace_s: float = VANISH_GRACE_S) -> None:
        self.s = s
        self.t = transport
        self.world = World(s)
        self.stall_s = stall_s
        self.hello_s = hello_s
        self.pace = pace
        self.now = now
        self.last = scn.n_ticks(s)
        self.tick = 0
        self.sim_ns = 0
        self.live: list[str] = list(self.world.ids)
        self.ever: set[str] = set(self.live)  # every id ever used: a spawn may not reuse one
        self.hello: set[str] = set()
        self.awaiting: set[str] = set(self.live)  # hello needed before the next announcement
        self.joined: set[str] = set(self.live)  # agents at their first tick
        self.done: dict[str, Done] = {}
        self.seq_of: dict[str, int] = {}  # each agent's last transmission's sequence number
        self.rejected = 0  # messages impossible for the protocol (dropped)
        self.expected: list[str] = []
        self.outstanding: set[str] = set()
        self.outbox: list[tuple[str, int, str]] = []  # (src, seq, dst) sent at the previous tick
        #: The senders' queues, energy and contention (agents.world.medium); None: the radio has none.
        medium = Medium(s.radio)
        self.medium = medium if medium.active else None
        self.bits: dict[tuple[str, int], int] = {}  # (src, seq) -> size, for the medium
        self.wake: dict[str, int] = {}
        self.gone: set[str] = set()
        self.departed: list[str] = []  # left after the previous tick; removed from the world now
        self.vanished_at: dict[str, float] = {}
        self.vanish_grace_s = vanish_grace_s
        self.killed: set[str] = set()  # out of the run by a kill or restart fault (may rejoin)
        self.moved: set[str] = set()  # static agents a fault moved: their truth goes out this tick
        self.phase = "hello"  # "hello" -> "done" -> ("hello" | "over")
        self.since = 0.0  # wall time the current wait began
        self.resent_at = 0.0  # wall time the rows and readings of this tick were last (re)published
        self.resent: dict[str, int] = {}  # key -> resends (see stats)
        self.announced: dict[str, list[tuple[str, msgspec.Struct]]] = {}  # agent -> what it got this tick
        self.over = False
        # [deployment]: beacons that may still join, and whether the run ends once nothing can happen
        self.budget = s.deployment.budget if s.deployment is not None else None
        self.added = 0
        self.quiet = scn.ends_when_quiet(s)
        # a partition that ends later can still unblock agents: quiet counts only after the last
        self.radio_settled = max((math.ceil(p.end / s.dt - 1e-9) for p in s.radio.partitions), default=0)

    # ------------------------------------------------------------------ wiring

    def start(self) -> None:
        self.t.subscribe(keys.wildcard(self.t.run, keys.DONE))
        self.t.subscribe(keys.wildcard(self.t.run, keys.HELLO))
        self.t.publish(keys.HELLO, "world", Hello(sim_ns=0, id="world", kind="world", pid=_pid()))
        self.t.declare_alive("world")
        self.since = self.now()  # the wait for every hello begins

    def take(self, key: str, payload: bytes) -> None:
        try:
            _, kind, name = keys.split(key)
        except ValueError:
            return
        if kind == keys.HELLO:
            if name in self.world.agents:
                hello = self.t.decode(payload, Hello, key)
                if hello is None:
                    return  # counted as malformed
                if hello.id != name:
                    self._reject(name, key, f"a hello of {hello.id!r}")
                    return
                self.hello.add(name)
                if name in self.awaiting:
                    self.awaiting.discard(name)
                    # The hello wait times out only when none arrives for hello_s: starting
                    # thousands of processes takes longer than any fixed bound (160 s for 2000).
                    self.since = self.now()
        elif kind == keys.DONE:
            message = self.t.decode(payload, Done, key)
            if message is None:
                return
            why = self._impossible(name or "", message)
            if why is not None:
                self._reject(name or "", key, why)
            elif message.tick == self.tick and self.phase == "done" and name in self.outstanding:
                self.done[name] = message
                self.outstanding.discard(name)
                self.seq_of[name] = max((seq for seq, _ in message.sent), default=self.seq_of.get(name, -1))

    def _impossible(self, name: str, message: Done) -> str | None:
        """Why ``message`` (on ``done/<name>``) cannot be the agent's own Done, or None.

        An agent's Done is for the tick being played (or a repeat of one already taken), names
        the agent of its key, and lists its transmissions with consecutive sequence numbers
        following its last ones: anything else would steer the run, or stall its receivers waiting
        for a transmission never made. (A unicast to an agent not in the run reaches no one.)
        """
        if message.agent != name:
            return f"a Done for {message.agent!r} on the key of {name!r}"
        if name not in self.world.agents:
            return "a Done from an agent that is not in the run"
        if message.tick > self.tick or (message.tick == self.tick and self.phase != "done"):
            return f"a Done for tick {message.tick}, not yet announced (tick {self.tick})"
        if message.tick < self.tick or name not in self.outstanding:
            taken = self.done.get(name) if message.tick == self.tick else None
            if taken is not None and taken != message:
                return f"a second, different Done for tick {message.tick}"
            return None  # a late repeat: nothing to take
        first = self.seq_of.get(name, -1) + 1
        if [seq for seq, _ in message.sent] != list(range(first, first + len(message.sent))):
            return f"transmissions {[seq for seq, _ in message.sent][:5]} do not follow its last sequence number {first - 1}"
        if self.medium is not None and self.medium.sizes and (message.bits is msgspec.UNSET or len(message.bits) != len(message.sent)
                                        or any(b < 1 for b in message.bits)):
            return "transmissions without their sizes (bits), which this run's radio queues or meters"
        return None

    def _reject(self, agent: str, key: str, why: str) -> None:
        """Drop a message impossible for the protocol: counted, logged, recorded (``control/rejected``)."""
        self.rejected += 1
        reject_counted(self.t, "world", key, why)
        self._control("rejected", agent, f"{key}: {why}")

    def vanished(self, agent: str) -> None:
        """The liveliness token of ``agent`` is gone (the driver's watcher)."""
        if agent in self.live:
            self.gone.add(agent)

    def _control(self, verb: str, agent: str, detail: str) -> None:
        self.t.publish(keys.CONTROL, verb, Control(sim_ns=self.sim_ns, verb=verb, process=agent, detail=detail))

    def _drop(self, agent: str) -> None:
        """``agent`` no longer takes part (crashed or stalled); its body stays where it is."""
        if agent in self.live:
            self.live.remove(agent)
        self.world.actuate({agent: None})
        self.awaiting.discard(agent)
        self.outstanding.discard(agent)

    # ------------------------------------------------------------------ the state machine

    def poll(self) -> bool:
        """Make every step of progress possible now; True if anything happened."""
        progressed = False
        now = self.now()
        while not self.over:
            if self.phase == "hello":
                missing = set(self.awaiting)
                if missing and now - self.since <= self.hello_s:
                    break
                for agent in sorted(missing):
                    self._drop(agent)
                    self._control("stalled", agent, "no hello")
                self.awaiting.clear()
                self._announce()
                # The wait for Dones starts once the tick is out: publishing thousands of rows
                # under congestion control BLOCK can itself take seconds.
                now = self.now()
                self.phase, self.since, self.resent_at = "done", now, now
            else:
                if self.gone:
                    self._crashes(now)
                if self.outstanding and now - self.since > self.stall_s:
                    for agent in sorted(self.outstanding):
                        self._drop(agent)
                        self._control("stalled", agent, f"no done for tick {self.tick} within {self.stall_s} s")
                if self.outstanding and now - self.resent_at > RESEND_S:
                    self._resend()
                    self.resent_at = now
                if self.outstanding:
                    break
                self._finish()
                now = self.now()
                self.since = now
            progressed = True
        return progressed

    def _resend(self) -> None:
        """Publish again the row and reading of every agent whose Done is still missing (see :data:`RESEND_S`)."""
        for agent in sorted(self.outstanding):
            for kind, message in self.announced.get(agent, ()):
                self.t.publish(kind, agent, message)
                key = keys.key(self.t.run, kind, agent)
                self.resent[key] = self.resent.get(key, 0) + 1

    def _crashes(self, now: float) -> None:
        for agent in sorted(self.gone):
            if agent not in self.live:
                self.gone.discard(agent)
                continue
            self.vanished_at.setdefault(agent, now)
            if agent not in self.done and now - self.vanished_at[agent] >= self.vanish_grace_s:
                self._drop(agent)
                self.gone.discard(agent)
                self.vanished_at.pop(agent, None)
                self._control("crashed", agent, f"liveliness lost at tick {self.tick}")

    def _announce(self) -> None:
        """Publish tick ``self.tick``: rows, readings, truth, then the Tick itself."""
        w, tick = self.world, self.tick
        if self.pace is not None and tick > 0:
            self.pace(tick)
        self.sim_ns = sim_ns = scn.tick_time_ns(self.s, tick)
        final = tick >= self.last
        live = set(self.live)
        # What each receiver decides now: unicasts to their addressee, broadcasts to the agents in
        # range of the sender now; an agent that joined at this tick was not there to hear them.
        pending: dict[str, list[tuple[str, int]]] = {}
        hearers: dict[str, list[str]] = {}
        heard: dict[tuple[str, int], list[str]] = {}  # who must decide each message (the medium's)
        for src, seq, dst in self.outbox:
            if dst == "*":
                if src not in hearers:
                    hearers[src] = [a for a in w.hearers(src) if a in live and a not in self.joined]
                receivers = hearers[src]
            else:
                receivers = [dst] if dst in live and dst != src and dst not in self.joined else []
            for receiver in receivers:
                pending.setdefault(receiver, []).append((src, seq))
            if self.medium is not None:
                heard[(src, seq)] = receivers
        verdicts: dict[tuple[str, int], int] = {}
        contenders: dict[str, int] = {}
        if self.medium is not None:
            sent = [(src, seq, dst, self.bits.pop((src, seq), 8)) for src, seq, dst in self.outbox]
            verdicts, contenders, depleted = self.medium.transmit(tick, sent, heard, w.table)
            for agent, tx, rx in depleted:
                e = self.s.radio.energy
                self._control("energy", agent, f"spent its radio budget of {e.budget:g} J at tick {tick} "
                              f"(sending {tx:.6g} J, hearing {rx:.6g} J): it transmits no more")
        self.outbox = []
        if tick == 0 or final:
            expected = list(self.live)
        else:
            expected = [
                a for a in self.live
                if w.agents[a].behaviour.every_tick or a in pending or a in self.joined or self.wake.get(a, tick + 1) <= tick
            ]
        sensed = [a for a in expected if w.agents[a].sensors]
        sensed_set = set(sensed)
        # An agent without sensors is woken by its row, so it gets one even with nothing to decide.
        wanted = {a: pending.get(a, []) for a in expected if a not in sensed_set or pending.get(a)}
        rows = w.link_rows(wanted, sim_ns, final, verdicts, contenders)
        self.announced = {}
        for receiver, row in rows.items():
            self.t.publish(keys.LINKS, receiver, row)
            self.announced.setdefault(receiver, []).append((keys.LINKS, row))
        for message in w.sense(sim_ns, sensed):
            message = msgspec.structs.replace(message, row=message.agent in rows, final=final)
            self.t.publish(keys.SENSE, message.agent, message)
            self.announced.setdefault(message.agent, []).append((keys.SENSE, message))
        truths = w.truth(sim_ns, self.joined | self.moved)
        if truths.poses:
            self.t.publish(keys.TRUTHS, None, truths)
        self.joined = set()
        self.moved = set()
        self.expected = sorted(expected)
        self.outstanding = set(expected)  # expected, live, no Done yet
        self.done = {}
        self.t.publish(keys.CLOCK, None, Tick(sim_ns=sim_ns, tick=tick, expected=self.expected, rows=list(rows), final=final))

    def _finish(self) -> None:
        """Every expected Done of this tick is in: take them, then start the next tick (or end)."""
        w, tick = self.world, self.tick
        final = tick >= self.last
        spawns: list[tuple[str, Spawn]] = []
        leaving: list[str] = []
        idle = True
        for agent, message in sorted(self.done.items()):
            idle = idle and (message.idle or not w.agents[agent].behaviour.every_tick) and not message.sent
            self.outbox.extend((agent, seq, dst) for seq, dst in message.sent)
            if self.medium is not None and self.medium.sizes:
                self.bits.update(((agent, seq), bits) for (seq, _), bits in zip(message.sent, message.bits))
            if message.wake is not None:
                self.wake[agent] = message.wake
            else:
                self.wake.pop(agent, None)
            w.actuate({agent: message.actuation})
            spawns.extend((agent, spawn) for spawn in message.spawn)
            if message.leave:
                leaving.append(agent)
        if final:
            # Release the agents only now: one that left before its Done was taken could be
            # recorded as crashed (its token's end overtaking its Done).
            self.t.publish(keys.CONTROL, "end", Control(sim_ns=self.sim_ns, verb="end", process="world"))
            self.over = True
            return
        if (self.quiet and idle and not (spawns or leaving or self.outbox or self.wake) and tick + 1 < self.last
                and tick >= self.radio_settled):
            # Nothing can happen any more: no message in flight, no timer, every agent idle.
            # The next tick is the last (everyone is woken for it, as at any final tick).
            self.last = tick + 1
            self._control("quiet", "world", f"nothing left to happen after tick {tick}: the run ends at tick {self.last}")
        for agent in leaving:
            self.t.publish(keys.LEAVE, agent, Leave(sim_ns=self.sim_ns, tick=tick, id=agent))
        w.advance()
        self.tick = tick + 1
        self.sim_ns = scn.tick_time_ns(self.s, self.tick)
        # A leaver's body stays one more tick, so that what it sent at its last tick is decided
        # over the links of the tick it is decided at, like every other transmission.
        for agent in self.departed:
            w.remove(agent)
        self.departed = leaving
        for agent in leaving:
            self._drop(agent)
            self.wake.pop(agent, None)
        for parent, spawn in spawns:
            self._join(parent, spawn)
        self._faults()
        w.update_links()
        self.phase = "hello"

    def _faults(self) -> None:
        """Apply and record the faults due at this (new) tick; bring restarted agents back."""
        w, tick = self.world, self.tick
        for f in w.faults.due(tick):
            what = world_faults.describe(f)
            agent = getattr(f, "agent", None)
            if agent is not None and (agent not in w.agents or (agent not in self.live and agent not in self.killed)):
                self._control("fault", agent, f"{what}; not applied: {agent} is not in the run at tick {tick}")
                continue
            if isinstance(f, (scn.KillFault, scn.RestartFault)):
                if agent in self.killed:
                    self._control("fault", agent, f"{what}; not applied: {agent} is down already")
                    continue
                self._control("fault", agent, f"{what} at tick {tick}")
                self._drop(agent)
                self.wake.pop(agent, None)
                self.killed.add(agent)
                self._control("killed", agent, f"{type(f).__struct_config__.tag} fault at tick {tick}")
            elif isinstance(f, (scn.DisplaceFault, scn.KidnapFault)):
                before = [round(float(c), 6) for c in w.poses[w.index[agent]]]
                if isinstance(f, scn.KidnapFault):
                    w.place(agent, f.pose)
                else:
                    w.place(agent, f.to if f.to is not None else (before[0] + f.by[0], before[1] + f.by[1]))
                after = [round(float(c), 6) for c in w.poses[w.index[agent]]]
                if w.agents[agent].body == "static":
                    self.moved.add(agent)
                self._control("fault", agent, f"{what}: true pose {before} -> {after}; its belief is unchanged")
            else:
                self._control("fault", agent or "world", f"{what} from tick {tick}")
        for agent in w.faults.rejoins(tick):
            if agent in self.killed:
                self._rejoin(agent)

    def _rejoin(self, agent: str) -> None:
        """A restarted agent's fresh process joins at this tick, cold: its scenario entry."""
        w = self.world
        self.killed.discard(agent)
        a = w.agents[agent]
        a.joined = self.tick  # no odometry at its first tick, like any joiner
        self.live.append(agent)
        self.gone.discard(agent)
        self.vanished_at.pop(agent, None)
        self.hello.discard(agent)
        self.awaiting.add(agent)
        self.joined.add(agent)
        self.seq_of.pop(agent, None)  # a fresh process numbers its transmissions from 0
        pose = tuple(float(c) for c in w.poses[w.index[agent]])
        self._control("fault", agent, f"restart: {agent} rejoins at tick {self.tick} as a fresh process")
        self.t.publish(keys.JOIN, agent, Join(
            sim_ns=self.sim_ns, tick=self.tick, id=agent, kind=a.kind, behaviour=a.behaviour.name,  # type: ignore[arg-type]
            parent="", spec=msgspec.to_builtins(a.spec), pose=pose,  # type: ignore[arg-type]
        ))

    def _join(self, parent: str, spawn: Spawn) -> None:
        """Add ``parent``'s spawned agent at this tick, or refuse it (recorded, the run goes on)."""
        w = self.world
        spec = dict(spawn.spec)
        spec["id"] = spawn.id
        if spawn.here and parent in w.index:
            x, y, theta = (float(c) for c in w.poses[w.index[parent]])
            if spawn.kind == "beacon":
                spec["position"] = [x, y]
            else:
                spec["pose"] = [x, y, theta]
        try:
            if spawn.kind == "beacon" and self.budget is not None and self.added >= self.budget:
                raise scn.ScenarioError(f"{spawn.id}: the deployment budget of {self.budget} beacons is spent")
            if len(self.ever) >= scn.MAX_AGENTS:
                raise scn.ScenarioError(f"{spawn.id}: a run holds at most {scn.MAX_AGENTS} agents over its life")
            if spawn.id in self.ever:
                raise scn.ScenarioError(f"{spawn.id}: id: agent id {spawn.id!r} is taken")
            keys.check_name(spawn.id, "agent id")
            agent = scn.agent(spawn.kind, spec, source=spawn.id)
            where = agent.position if spawn.kind == "beacon" else agent.pose[:2]
            if not bool(scn.mission_contains(self.s, where)):
                raise scn.ScenarioError(f"{spawn.id}: position: {list(where)} is outside the mission polygon")
        except (scn.ScenarioError, ValueError) as exc:
            self._control("refused", parent, str(exc))
            return
        self.ever.add(agent.id)
        self.added += spawn.kind == "beacon"
        added = w.add(agent, spawn.kind)
        self.live.append(agent.id)
        if agent.id not in self.hello:
            self.awaiting.add(agent.id)
        self.joined.add(agent.id)
        pose = tuple(float(c) for c in w.poses[w.index[agent.id]])
        self.t.publish(keys.JOIN, agent.id, Join(
            sim_ns=self.sim_ns, tick=self.tick, id=agent.id, kind=spawn.kind, behaviour=added.behaviour.name,  # type: ignore[arg-type]
            parent=parent, spec=msgspec.to_builtins(agent), pose=pose,  # type: ignore[arg-type]
        ))

    def stats(self) -> Stats:
        """The world's Stats: a resend counts once (it is the same message, by the wall clock:
        the digest counts it once too, recordings.digest)."""
        published = self.t.published()
        for key, n in self.resent.items():
            published[key] -= n
        energy = self.medium.ledger() if self.medium is not None and self.medium.energy is not None else msgspec.UNSET
        return Stats(sim_ns=self.sim_ns, process="world", published=published, malformed=self.t.malformed, energy=energy)


def _pid() -> int:
    import os

    return os.getpid()
