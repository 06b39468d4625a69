"""The world: ground truth and simulated time.

:class:`World` is the pure part (numpy in, numpy out, its own seeded RNG): the agents and their
true poses, moved by their body models (:mod:`agents.world.bodies`), read by sensor models
(:mod:`agents.world.sensors`), and the link table of each tick (:class:`bus.channel.LinkModel`).
The agent set may grow (spawned agents join) and shrink (agents leave) between ticks; every
array is keyed by the agents' ids in join order. With a ``[coverage]`` table the obstacles and
the mission's boundary block motion: a move stops where it would cross one
(:meth:`agents.coverage.space.MissionSpace.travel`) and :attr:`World.blocked` records it.
:mod:`agents.world.clock` runs the lockstep protocol over it; :mod:`agents.world.process` is
the world's OS process.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from beaconswarm.agents import behaviours
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.localization import occlusion
from beaconswarm.agents.world import bodies, medium, sensors
from beaconswarm.agents.world.faults import WorldFaults
from beaconswarm.bus import channel, lockstep
from beaconswarm.bus.messages import Links, Sense, Truths


@dataclass
class WorldAgent:
    """What the world knows of one agent: its scenario Struct, kind, behaviour, body, sensors."""

    id: str
    kind: str
    spec: Any
    behaviour: behaviours.BehaviourSpec
    body: str
    joined: int  # the tick it joined (0 for the scenario's agents)
    sensors: tuple[str, ...] = ()  # what the world reads for it (``BehaviourSpec.sensors_of``)


class World:
    """Ground truth of one run, advanced one tick at a time; all randomness from the world's RNG."""

    def __init__(self, s: scn.Scenario) -> None:
        s = scn.with_behaviours(s)
        self.scenario = s
        self.rng = lockstep.rng(s.seed, "world")
        self.ids: list[str] = []
        self.index: dict[str, int] = {}
        self.agents: dict[str, WorldAgent] = {}
        self.poses = np.zeros((0, 3))
        self.executed = np.zeros((0, bodies.ACTUATION_WIDTH))
        self.actuations = np.zeros((0, bodies.ACTUATION_WIDTH))
        #: Per agent (ids order): the velocity (m/s) of the bodies that keep one (``quadrotor``).
        self.velocity = np.zeros((0, 2))
        #: Per agent (ids order): whether its last move was stopped by an obstacle or the
        #: boundary of a ``[coverage]`` mission (the world's truth; never set without one).
        self.blocked = np.zeros(0, dtype=bool)
        self._space: Any = None  # the [coverage] mission space, built at the first move
        #: The edges of ``sensors.occluders``, built once (None: nothing blocks a bearing).
        self.occluders = occlusion.occluders(s.sensors.occluders) if s.sensors.occluders else None
        self.tick = 0
        for b in s.beacons:
            self.add(b, "beacon")
        for r in s.robots:
            self.add(r, "robot")
        #: The scenario's faults (agents.world.faults): what holds on readings and links by tick.
        self.faults = WorldFaults(s)
        walls = None
        if self.occluders is not None:
            occluders = self.occluders
            walls = lambda a, b: occlusion.obstacles_crossed(a, b, occluders)  # noqa: E731
        self.link_model = channel.LinkModel(s.radio, s.dt, self.rng, seed=s.seed, walls=walls)
        self.update_links()

    # ------------------------------------------------------------------ the agent set

    def add(self, spec: Any, kind: str, pose: Sequence[float] | None = None) -> WorldAgent:
        """Add agent ``spec`` (a ``Beacon`` / ``Robot`` with its behaviour resolved) at the
        current tick; ``pose`` (3,) overrides the spec's position/pose."""
        if spec.id in self.agents:
            raise ValueError(f"agent {spec.id!r} is already in the world")
        behaviour = behaviours.get(spec.behaviour.__struct_config__.tag)
        body = "static" if kind == "beacon" else spec.body
        if pose is None:
            pose = (*spec.position, 0.0) if kind == "beacon" else spec.pose
        agent = WorldAgent(spec.id, kind, spec, behaviour, body, self.tick, behaviour.sensors_of(spec, self.scenario))
        self.agents[spec.id] = agent
        self.index[spec.id] = len(self.ids)
        self.ids.append(spec.id)
        self.poses = np.concatenate([self.poses, np.asarray(pose, dtype=float).reshape(1, 3)])
        self.executed = np.concatenate([self.executed, np.zeros((1, bodies.ACTUATION_WIDTH))])
        self.actuations = np.concatenate([self.actuations, np.zeros((1, bodies.ACTUATION_WIDTH))])
        self.velocity = np.concatenate([self.velocity, np.zeros((1, 2))])
        self.blocked = np.concatenate([self.blocked, np.zeros(1, dtype=bool)])
        return agent

    def remove(self, agent_id: str) -> None:
        """Take ``agent_id`` out of the world (it left)."""
        i = self.index.pop(agent_id)
        del self.agents[agent_id]
        self.ids.pop(i)
        self.poses = np.delete(self.poses, i, axis=0)
        self.executed = np.delete(self.executed, i, axis=0)
        self.actuations = np.delete(self.actuations, i, axis=0)
        self.velocity = np.delete(self.velocity, i, axis=0)
        self.blocked = np.delete(self.blocked, i)
        self.index = {a: k for k, a in enumerate(self.ids)}

    def update_links(self) -> None:
        """The link table of the current tick for the current agent set (once per tick)."""
        self.table = self.link_model.step(self.tick, self.ids, self.positions())
        self.faults.links(self.tick, self.table, self.positions())

    def landmarks(self) -> list[int]:
        """Indices of the beacons (what bearing sensors see)."""
        return [i for i, a in enumerate(self.ids) if self.agents[a].kind == "beacon"]

    # ------------------------------------------------------------------ truth

    def actuate(self, actuations: Mapping[str, Sequence[float] | None]) -> None:
        """Set what each agent in ``actuations`` executes from now on (None: stand still)."""
        for agent, value in actuations.items():
            i = self.index.get(agent)
            if i is not None:
                a = np.zeros(2) if value is None else np.asarray(value, dtype=float)[:bodies.ACTUATION_WIDTH]
                self.actuations[i, : len(a)] = a
                self.actuations[i, len(a):] = 0.0

    def advance(self) -> None:
        """Tick k -> k+1: every body model moves its agents (the link table is
        :meth:`update_links`'s, once joins and leaves are applied). With a ``[coverage]`` table
        each moving agent's move is then cut where it would cross an obstacle or the boundary
        (heading and executed motion as the body model gave them; :attr:`blocked`)."""
        dt = self.scenario.dt
        before = self.poses[:, :2].copy() if self.scenario.coverage is not None else None
        for name, advance in bodies.MODELS.items():
            group = [i for i, a in enumerate(self.ids) if self.agents[a].body == name]
            if name == "static" or not group:
                continue
            specs = [self.agents[self.ids[i]].spec for i in group]
            actuations = self.actuations[group][:, :getattr(advance, "actuation_width", 2)]
            if getattr(advance, "velocity", False):
                poses, executed, self.velocity[group] = advance(self.poses[group], actuations, specs, dt, self.rng,
                                                                self.velocity[group])
            else:
                poses, executed = advance(self.poses[group], actuations, specs, dt, self.rng)
            self.poses[group] = poses
            self.executed[group] = 0.0
            self.executed[np.ix_(group, range(executed.shape[1]))] = executed
        if before is not None:
            self._stop_at_obstacles(before)
        self.tick += 1

    def _stop_at_obstacles(self, before: np.ndarray) -> None:
        """Cut every moving agent's move from ``before`` (N, 2) at the ``[coverage]`` mission's
        obstacles and boundary; set :attr:`blocked`."""
        if self._space is None:
            from beaconswarm.agents.scenario.coverage import space_of

            self._space = space_of(self.scenario)
        for i, a in enumerate(self.ids):
            if self.agents[a].body == "static":
                continue
            moved = self.poses[i, :2]
            if np.array_equal(moved, before[i]):
                self.blocked[i] = False  # standing still crosses nothing
                continue
            stopped = self._space.travel(before[i], moved)
            self.blocked[i] = not np.array_equal(stopped, moved)
            self.poses[i, :2] = stopped

    def place(self, agent_id: str, pose: Sequence[float]) -> None:
        """Move ``agent_id``'s TRUE pose (a ``displace`` or ``kidnap`` fault): x, y and, if given, theta."""
        i = self.index[agent_id]
        self.poses[i, : len(pose)] = np.asarray(pose, dtype=float)

    def positions(self) -> np.ndarray:
        """Positions (N, 2) of every agent, in :attr:`ids` order."""
        return self.poses[:, :2]

    def truth(self, sim_ns: int, first: set[str] | frozenset[str] = frozenset()) -> Truths:
        """Ground truth of every moving agent, and of the static ones in ``first`` (their first
        tick), in id order."""
        poses = self.poses.tolist()
        return Truths(sim_ns=sim_ns, tick=self.tick, poses={
            a: tuple(poses[self.index[a]])  # type: ignore[misc]
            for a in sorted(self.ids) if self.agents[a].body != "static" or a in first
        })

    # ------------------------------------------------------------------ sensing

    def sense(self, sim_ns: int, readers: Sequence[str]) -> list[Sense]:
        """The readings of ``readers`` (agents with sensors), each sensor model in turn."""
        fields: dict[str, dict[str, Any]] = {a: {} for a in readers}
        for name, read in sensors.MODELS.items():
            group = [self.index[a] for a in readers if name in self.agents[a].sensors]
            if not group:
                continue
            for i, values in zip(group, read(self, group)):
                into = fields[self.ids[i]]
                readings = values.pop("readings", None)
                into.update(values)
                if readings:
                    into.setdefault("readings", {}).update(readings)
        self.faults.sense(self.tick, fields)
        return [Sense(sim_ns=sim_ns, tick=self.tick, agent=a, **fields[a]) for a in readers]

    # ------------------------------------------------------------------ radio links

    def hearers(self, sender: str) -> list[str]:
        """The agents in radio range of ``sender`` at this tick."""
        return self.table.hearers(sender) if sender in self.index else []

    def link_rows(
        self, pending: Mapping[str, Sequence[tuple[str, int]]], sim_ns: int, final: bool = False,
        verdicts: Mapping[tuple[str, int], int] | None = None, contenders: Mapping[str, int] | None = None,
    ) -> dict[str, Links]:
        """``links/<receiver>`` rows of this tick: for each receiver in ``pending`` (receiver ->
        transmissions ``[(src, seq), ...]`` to decide, possibly none), those transmissions in
        canonical order and the links to their senders in radio range (the others are out of
        range), with the medium's ``verdicts`` on messages and the ``contenders`` each receiver
        heard (:mod:`agents.world.medium`)."""
        out: dict[str, Links] = {}
        for receiver in sorted(pending):
            messages = sorted(set(pending[receiver]))
            if not messages:
                out[receiver] = Links(sim_ns=sim_ns, tick=self.tick, agent=receiver, messages=[], links={}, final=final)
                continue
            row = self.table[receiver]
            links = {src: row[src] for src in sorted({src for src, _ in messages}) if src in row}
            if verdicts or contenders:
                links = medium.rows_with(links, messages, verdicts or {}, (contenders or {}).get(receiver, 0))
            out[receiver] = Links(sim_ns=sim_ns, tick=self.tick, agent=receiver, messages=messages, links=links, final=final)
        return out
