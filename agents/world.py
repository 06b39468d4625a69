"""The world process: ground truth and simulated time.

:class:`World` is the pure part (numpy in, numpy out, its own seeded RNG): unicycle
integration of the robots' commanded wheel speeds, noisy odometry and bearings, the
Gilbert-Elliott state and the per-tick link rows. :func:`main` is the process around it: it
runs the lockstep clock (publish sense, links, truth, then ``Tick(k)``; wait for every live
agent's ``Done(k)``; a vanished liveliness token or a missed deadline removes an agent).
"""

from __future__ import annotations

import math
import os
import queue
import sys
import threading
import time
from collections.abc import Mapping, Sequence

import numpy as np

from agents.localization.geometry import bearings_to, wrap_angle
from bus import channel, keys, lockstep
from bus.messages import Bearing, Control, Done, Hello, Links, Sense, Stats, Tick, Truth
from launcher import scenario as scn

#: Wall seconds the world waits for one tick's ``Done`` messages before declaring the laggards stalled.
STALL_S = 60.0
#: Wall seconds the world waits for every agent's ``Hello`` before it starts without the missing ones.
HELLO_S = 120.0


def _localization():
    """The localization library's motion model (imported late: it may still be landing)."""
    from agents import localization

    return localization


def unicycle_step(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Poses (R, 3) after one tick of (v, omega) (R,) — the library's unicycle (Eq. 27/29)."""
    loc = _localization()
    if hasattr(loc, "unicycle"):
        return np.asarray(loc.unicycle(pose, v, omega, dt), dtype=float)
    # Until the library lands: exact arc integration.
    x, y, theta = pose[:, 0], pose[:, 1], pose[:, 2]
    turn = omega * dt
    straight = np.abs(turn) < 1e-9
    safe = np.where(straight, 1.0, omega)
    nx = np.where(straight, x + v * dt * np.cos(theta), x + v / safe * (np.sin(theta + turn) - np.sin(theta)))
    ny = np.where(straight, y + v * dt * np.sin(theta), y - v / safe * (np.cos(theta + turn) - np.cos(theta)))
    return np.stack([nx, ny, wrap_angle(theta + turn)], axis=-1)


def wheels_to_unicycle(w_right: float, w_left: float, wheel_radius: float, axle: float) -> tuple[float, float]:
    """(v, omega) of a differential drive from its wheel speeds (rad/s)."""
    loc = _localization()
    if hasattr(loc, "wheel_speeds_to_unicycle"):
        v, omega = loc.wheel_speeds_to_unicycle(w_right, w_left, wheel_radius, axle)
        return float(v), float(omega)
    return wheel_radius * (w_right + w_left) / 2.0, wheel_radius * (w_right - w_left) / axle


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
                v[i], omega[i] = wheels_to_unicycle(command[0], command[1], robot.wheel_radius, robot.axle)
        # Fixed draw order (robots in file order) keeps the run a function of the seed.
        motion_noise = self.rng.standard_normal((len(self.robots), 2))
        v = v + motion_noise[:, 0] * np.sqrt([r.motion_speed_noise for r in self.robots])
        omega = omega + motion_noise[:, 1] * np.sqrt([r.motion_turn_noise for r in self.robots])
        if len(self.robots):
            self.poses = unicycle_step(self.poses, v, omega, self.scenario.dt)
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
        """Each robot's odometry of the last step and bearings to the beacons it sees, with noise."""
        sensors = self.scenario.sensors
        out = []
        bearings = bearings_to(self.poses, np.broadcast_to(self.beacons, (len(self.robots), *self.beacons.shape)))
        distances = np.hypot(
            self.beacons[None, :, 0] - self.poses[:, None, 0], self.beacons[None, :, 1] - self.poses[:, None, 1]
        )
        for i, robot in enumerate(self.robots):
            odometry = None
            noise = self.rng.standard_normal(2)
            if self.tick > 0:
                v, omega = self.executed[i]
                odometry = (
                    float(v + noise[0] * math.sqrt(robot.speed_noise)),
                    float(omega + noise[1] * math.sqrt(robot.turn_noise)),
                )
            visible = (distances[i] <= sensors.range) & (np.abs(bearings[i]) <= sensors.fov / 2.0 + 1e-12)
            angle_noise = self.rng.standard_normal(len(self.beacon_ids)) * math.sqrt(sensors.bearing_var)
            readings = [
                Bearing(beacon=b, angle=float(wrap_angle(bearings[i, j] + angle_noise[j])))
                for j, b in enumerate(self.beacon_ids)
                if visible[j]
            ]
            readings.sort(key=lambda r: r.beacon)
            out.append(Sense(sim_ns=sim_ns, tick=self.tick, agent=robot.id, odometry=odometry, bearings=readings))
        return out

    # ------------------------------------------------------------------ radio links

    def link_rows(self, senders: Mapping[str, Sequence[str]], sim_ns: int) -> dict[str, Links]:
        """``links/<receiver>`` rows of this tick: for each receiver, those of the wanted senders
        that are in radio range (the others are out of range by omission)."""
        out: dict[str, Links] = {}
        for receiver, wanted in senders.items():
            row = self.table[receiver]
            entries = {src: row[src] for src in wanted if src in row}
            out[receiver] = Links(sim_ns=sim_ns, tick=self.tick, agent=receiver, links=entries)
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

    last = scn.n_ticks(s)
    high_water: dict[str, int] = {}
    previous: dict[str, int] = {}
    commands: dict[str, tuple[float, float] | None] = {}
    started = time.monotonic()
    sim_ns = 0
    try:
        while not stop.is_set():
            if tick > 0:
                world.advance(commands)
            sim_ns = scn.tick_time_ns(s, tick)
            for message in world.sense(sim_ns):
                if message.agent in live:
                    bus.publish(keys.SENSE, message.agent, message)
            for message in world.truth(sim_ns):
                bus.publish(keys.TRUTH, message.id, message)
            wanted = {r: new for r in live if (new := lockstep.new_senders(high_water, previous, r))}
            if wanted:
                for receiver, row in world.link_rows(wanted, sim_ns).items():
                    bus.publish(keys.LINKS, receiver, row)
            final = tick >= last
            bus.publish(keys.CLOCK, None, Tick(sim_ns=sim_ns, tick=tick, high_water=dict(high_water), live=list(live), final=final))
            # Wait for every live agent's Done(tick).
            done.clear()
            waiting_since = time.monotonic()
            while not stop.is_set():
                with gone_lock:
                    dead = [a for a in live if a in gone and a not in done]
                for agent in dead:
                    live.remove(agent)
                    bus.publish(keys.CONTROL, "crashed", Control(sim_ns=sim_ns, verb="crashed", process=agent, detail=f"liveliness lost at tick {tick}"))
                if all(a in done for a in live):
                    break
                if time.monotonic() - waiting_since > stall_s:
                    for agent in [a for a in live if a not in done]:
                        live.remove(agent)
                        bus.publish(keys.CONTROL, "stalled", Control(sim_ns=sim_ns, verb="stalled", process=agent, detail=f"no done for tick {tick} within {stall_s} s"))
                    break
                pump(0.05)
            if stop.is_set():
                break
            previous = high_water
            high_water = dict(previous)
            for agent, message in done.items():
                if message.high_water >= 0:
                    high_water[agent] = message.high_water
            commands = {agent: message.command for agent, message in done.items()}
            if final:
                break
            tick += 1
            if realtime:
                ahead = started + tick * s.dt - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
    finally:
        bus.publish(keys.STATS, "world", Stats(sim_ns=sim_ns, process="world", published=bus.published(), malformed=bus.malformed))
    if stop.is_set():
        print(f"[world] stopped at tick {tick}", file=sys.stderr, flush=True)
