"""The world process: ground truth and simulated time.

:class:`World` is the pure part (numpy in, numpy out, its own seeded RNG): unicycle
integration of the robots' commanded wheel speeds, noisy odometry and bearings, the
Gilbert-Elliott state and the per-tick link rows. :func:`main` is the process around it: it
runs the lockstep clock (publish the ``links`` rows, sense readings and truth of tick k, then
``Tick(k)``; wait for the ``Done(k)`` of every agent expected at k — robots always, beacons when
the radio needs them; a vanished liveliness token or a missed deadline removes an agent, and
that is recorded on ``control/crashed`` / ``control/stalled``).
"""

from __future__ import annotations

import math
import os
import queue
import sys
import threading
import time
from collections.abc import Mapping, Sequence

import msgspec
import numpy as np

from agents.localization import bearings_to, unicycle, wheel_speeds_to_unicycle, wrap_angle
from bus import channel, keys, lockstep
from bus.messages import Bearing, Control, Done, Hello, Links, Sense, Stats, Tick, Truth
from agents import scenario as scn

#: Wall seconds the world waits for one tick's ``Done`` messages before declaring the laggards stalled.
STALL_S = 60.0
#: Wall seconds the world waits for every agent's ``Hello`` before it starts without the missing ones.
HELLO_S = 120.0
#: Wall seconds a vanished liveliness token waits for that agent's ``Done`` before the agent is
#: called crashed. An agent that finishes the last tick publishes ``Done`` and exits; its token's
#: end reaches the world on another path than the ``Done`` sample and can overtake it (seen under
#: CPU load), so a vanished token alone is not yet a crash.
VANISH_GRACE_S = 5.0


class World:
    """Ground truth of one run, advanced one tick at a time; all randomness from the world's RNG."""

    def __init__(self, s: scn.Scenario) -> None:
        self.scenario = s
        self.rng = lockstep.rng(s.seed, "world")
        self.ids = scn.agent_ids(s)
        self.index = {agent: i for i, agent in enumerate(self.ids)}
        self.beacon_ids = [b.id for b in s.beacons]
        self.beacons = np.array([b.position for b in s.beacons], dtype=float).reshape(-1, 2)
        self.robots = list(s.robots)
        self.poses = np.array([r.pose for r in s.robots], dtype=float).reshape(-1, 3)
        self.executed = np.zeros((len(self.robots), 2))
        self.tick = 0
        self.link_model = channel.LinkModel(s.radio, self.ids, s.dt, self.rng)
        self.table = self.link_model.step(0, self.positions())

    # ------------------------------------------------------------------ truth

    def advance(self, commands: Mapping[str, tuple[float, float] | None]) -> None:
        """Tick k -> k+1: execute each robot's commanded wheel speeds (with motion noise)."""
        v = np.zeros(len(self.robots))
        omega = np.zeros(len(self.robots))
        for i, robot in enumerate(self.robots):
            command = commands.get(robot.id)
            if command is not None:
                v[i], omega[i] = wheel_speeds_to_unicycle(command[0], command[1], robot.wheel_radius, robot.axle)
        # Fixed draw order (robots in file order) keeps the run a function of the seed.
        motion_noise = self.rng.standard_normal((len(self.robots), 2))
        v = v + motion_noise[:, 0] * np.sqrt([r.motion_speed_noise for r in self.robots])
        omega = omega + motion_noise[:, 1] * np.sqrt([r.motion_turn_noise for r in self.robots])
        if len(self.robots):
            self.poses = unicycle(self.poses, v, omega, self.scenario.dt)
        self.executed = np.stack([v, omega], axis=-1)
        self.tick += 1
        self.table = self.link_model.step(self.tick, self.positions())

    def positions(self) -> np.ndarray:
        """Positions (N, 2) of every agent, in :func:`launcher.scenario.agent_ids` order."""
        return np.concatenate([self.beacons, self.poses[:, :2]], axis=0)

    def truth(self, sim_ns: int) -> list[Truth]:
        return [
            Truth(sim_ns=sim_ns, tick=self.tick, id=r.id, pose=tuple(float(c) for c in self.poses[i]))  # type: ignore[arg-type]
            for i, r in enumerate(self.robots)
        ]

    # ------------------------------------------------------------------ sensing

    def sense(self, sim_ns: int) -> list[Sense]:
        """Each robot's odometry of the last step and bearings to the beacons it sees, with noise.

        Odometry: executed (v, omega) + N(0, speed_noise), N(0, turn_noise); bearings: true
        bearing + N(0, bearing_var), for beacons within sensor range and |bearing| <= fov / 2.
        """
        sensors = self.scenario.sensors
        n_robots, n_beacons = len(self.robots), len(self.beacon_ids)
        true = bearings_to(self.poses, np.broadcast_to(self.beacons, (n_robots, n_beacons, 2)))
        distances = np.hypot(
            self.beacons[None, :, 0] - self.poses[:, None, 0], self.beacons[None, :, 1] - self.poses[:, None, 1]
        )
        visible = (distances <= sensors.range) & (np.abs(true) <= sensors.fov / 2.0 + 1e-12)
        # One fixed-shape draw per tick keeps the stream a function of the seed alone.
        odometry_noise = self.rng.standard_normal((n_robots, 2))
        angle_noise = self.rng.standard_normal((n_robots, n_beacons)) * math.sqrt(sensors.bearing_var)
        measured = wrap_angle(true + angle_noise).tolist()
        order = sorted(range(n_beacons), key=lambda j: self.beacon_ids[j])
        out = []
        for i, robot in enumerate(self.robots):
            odometry = None
            if self.tick > 0:
                v, omega = self.executed[i]
                odometry = (
                    float(v + odometry_noise[i, 0] * math.sqrt(robot.speed_noise)),
                    float(omega + odometry_noise[i, 1] * math.sqrt(robot.turn_noise)),
                )
            row, seen = measured[i], visible[i]
            readings = [Bearing(beacon=self.beacon_ids[j], angle=row[j]) for j in order if seen[j]]
            out.append(Sense(sim_ns=sim_ns, tick=self.tick, agent=robot.id, odometry=odometry, bearings=readings))
        return out

    # ------------------------------------------------------------------ radio links

    def link_rows(
        self, pending: Mapping[str, Sequence[tuple[str, int]]], sim_ns: int, final: bool = False
    ) -> dict[str, Links]:
        """``links/<receiver>`` rows of this tick: for each receiver in ``pending`` (receiver ->
        transmissions ``[(src, seq), ...]`` to decide, possibly none), those transmissions in
        canonical order and the links to their senders in radio range (the others are out of range)."""
        out: dict[str, Links] = {}
        for receiver in sorted(pending):
            messages = sorted(set(pending[receiver]))
            if not messages:
                out[receiver] = Links(sim_ns=sim_ns, tick=self.tick, agent=receiver, messages=[], links={}, final=final)
                continue
            row = self.table[receiver]
            links = {src: row[src] for src in sorted({src for src, _ in messages}) if src in row}
            out[receiver] = Links(sim_ns=sim_ns, tick=self.tick, agent=receiver, messages=messages, links=links, final=final)
        return out


# ---------------------------------------------------------------------- the process


def main(connect: str, run: str, s: scn.Scenario, realtime: bool = False, stall_s: float = STALL_S) -> None:
    """Body of the world process: lockstep clock until the final tick (or SIGTERM)."""
    from bus import session

    stop = threading.Event()
    lockstep.install_stop_signals(stop)
    with session.client(connect) as zs:
        bus = session.Bus(zs, run, "world")
        try:
            _serve(bus, s, realtime, stall_s, stop)
        finally:
            bus.close()


def _serve(bus, s: scn.Scenario, realtime: bool, stall_s: float, stop: threading.Event) -> None:
    world = World(s)
    ids = world.ids
    gone: set[str] = set()
    gone_lock = threading.Lock()

    def on_alive(process: str, alive: bool) -> None:
        if not alive and process in world.index:
            with gone_lock:
                gone.add(process)

    bus.subscribe(keys.wildcard(bus.run, keys.DONE))
    bus.subscribe(keys.wildcard(bus.run, keys.HELLO))
    bus.watch_alive(on_alive)
    bus.publish(keys.HELLO, "world", Hello(sim_ns=0, id="world", kind="world", pid=os.getpid()))
    bus.declare_alive("world")

    hello: set[str] = set()
    done: dict[str, Done] = {}
    tick = 0

    def take(key: str, payload: bytes) -> None:
        _, kind, name = keys.split(key)
        if kind == keys.HELLO and name in world.index:
            hello.add(name)
        elif kind == keys.DONE:
            message = bus.decode(payload, Done, key)
            if message is not None and message.tick == tick and message.agent == name:
                done[name] = message

    def pump(timeout: float) -> None:
        try:
            take(*bus.inbox.get(timeout=timeout))
        except queue.Empty:
            return
        while True:
            try:
                take(*bus.inbox.get_nowait())
            except queue.Empty:
                return

    deadline = time.monotonic() + HELLO_S
    while len(hello) < len(ids) and time.monotonic() < deadline and not stop.is_set():
        pump(0.1)
    live = [a for a in ids if a in hello]
    for agent in ids:
        if agent not in hello:
            bus.publish(keys.CONTROL, "stalled", Control(sim_ns=0, verb="stalled", process=agent, detail="no hello"))
    robots = set(scn.agent_ids(s, "robot"))

    last = scn.n_ticks(s)
    high_water: dict[str, int] = {}
    commands: dict[str, tuple[float, float] | None] = {}
    wake: dict[str, int] = {}  # passive agent -> tick a delayed message falls due for it
    pending: dict[str, list[tuple[str, int]]] = {}  # receiver -> transmissions it decides next tick
    started = time.monotonic()
    vanished_since: dict[str, float] = {}  # agent -> wall time its token was first seen gone
    sim_ns = 0
    try:
        while not stop.is_set():
            if tick > 0:
                world.advance(commands)
            sim_ns = scn.tick_time_ns(s, tick)
            final = tick >= last
            # Robots act every tick; a beacon only when the radio or its held messages need it.
            if tick == 0 or final:
                expected = list(live)
            else:
                expected = [a for a in live if a in robots or a in pending or wake.get(a, tick + 1) <= tick]
            # A beacon's row is its wake-up: every expected beacon gets one, even with no messages.
            wanted = {a: pending.get(a, []) for a in expected if a not in robots or pending.get(a)}
            rows = world.link_rows(wanted, sim_ns, final)
            pending = {}
            for receiver, row in rows.items():
                bus.publish(keys.LINKS, receiver, row)
            for message in world.sense(sim_ns):
                if message.agent in live:
                    message = msgspec.structs.replace(message, row=message.agent in rows, final=final)
                    bus.publish(keys.SENSE, message.agent, message)
            for message in world.truth(sim_ns):
                bus.publish(keys.TRUTH, message.id, message)
            row_list = list(rows)
            bus.publish(
                keys.CLOCK,
                None,
                Tick(sim_ns=sim_ns, tick=tick, high_water=dict(high_water), expected=sorted(expected), rows=row_list, final=final),
            )
            # Wait for every expected agent's Done(tick).
            done.clear()
            waiting_since = time.monotonic()
            while not stop.is_set():
                with gone_lock:
                    vanished = [a for a in live if a in gone]
                if vanished:
                    pump(0.0)
                now = time.monotonic()
                for agent in vanished:
                    vanished_since.setdefault(agent, now)
                dead = [a for a in vanished if a not in done and now - vanished_since[a] > VANISH_GRACE_S]
                for agent in dead:
                    live.remove(agent)
                    gone.discard(agent)
                    vanished_since.pop(agent, None)
                    bus.publish(keys.CONTROL, "crashed", Control(sim_ns=sim_ns, verb="crashed", process=agent, detail=f"liveliness lost at tick {tick}"))
                if all(a in done for a in expected if a in live):
                    break
                if time.monotonic() - waiting_since > stall_s:
                    for agent in [a for a in expected if a in live and a not in done]:
                        live.remove(agent)
                        bus.publish(keys.CONTROL, "stalled", Control(sim_ns=sim_ns, verb="stalled", process=agent, detail=f"no done for tick {tick} within {stall_s} s"))
                    break
                pump(0.05)
            if stop.is_set():
                break
            for agent, message in sorted(done.items()):
                if message.high_water >= 0:
                    high_water[agent] = message.high_water
                for seq, dst in message.sent:
                    for receiver in (live if dst == "*" else [dst] if dst in live else []):
                        if receiver != agent:
                            pending.setdefault(receiver, []).append((agent, seq))
                if message.wake is not None:
                    wake[agent] = message.wake
                else:
                    wake.pop(agent, None)
            commands = {agent: message.command for agent, message in done.items() if agent in robots}
            if final:
                # Release the agents only now: one that left before its Done was taken could be
                # recorded as crashed (its token's end overtaking its Done).
                bus.publish(keys.CONTROL, "end", Control(sim_ns=sim_ns, verb="end", process="world"))
                break
            tick += 1
            if realtime:
                ahead = started + tick * s.dt - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
    finally:
        bus.publish(keys.STATS, "world", Stats(sim_ns=sim_ns, process="world", published=bus.published(), malformed=bus.malformed))
        bus.flush_to_recorder()
    if stop.is_set():
        print(f"[world] stopped at tick {tick}", file=sys.stderr, flush=True)
