"""``swarm run --inproc``: one run with every process inside this one, on :mod:`bus.inproc`.

The same protocol cores as the multi-process run — the world's :class:`agents.world.clock.Clock`
and one :class:`bus.lockstep.AgentCore` per agent, built by :func:`agents.agent.core` — on the
in-process hub instead of Zenoh, recorded by the recorder's own :class:`recordings.recorder.Sink`.
Same scenario and seed give the same recording digest as the multi-process run (tested): the
protocol never lets arrival order or the wall clock into a computation. Agents spawned at run
time are built as they join. Use it for fast protocol tests, for sweeps and for thousands of
agents on one core; use the multi-process run for what only processes show (crashes, load).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from beaconswarm.agents import agent as agent_entry
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.world.clock import Clock
from beaconswarm.bus import cpu, keys, messages
from beaconswarm.bus.inproc import Hub
from beaconswarm.bus.lockstep import AgentCrashed
from beaconswarm.launcher.faults import expected_crashes
from beaconswarm.launcher.runner import RunResult, exited, metadata, publish_stop, run_id
from beaconswarm.recordings.recorder import Sink
from beaconswarm.recordings.writer import RecordingWriter


class _AgentOwner:
    """An agent's core as a hub owner: an exception that escapes its behaviour ends it as it
    ends a process (recorded by the core, then its Stats, the launcher's ``control/exited`` and
    the world's ``control/crashed``), and the run goes on."""

    def __init__(self, core: Any, crashed: Callable[[Any], None]) -> None:
        self.core = core
        self._crashed = crashed

    def take(self, key: str, payload: bytes) -> None:
        self.core.take(key, payload)

    def poll(self) -> bool:
        try:
            return self.core.poll()
        except AgentCrashed:
            self._crashed(self)
            return True


class _ClockOwner:
    """The clock as a hub owner: no wall clock in-process (no process can stall or vanish)."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.take = clock.take

    def poll(self) -> bool:
        return self.clock.poll()


def execute_inproc(
    s: scn.Scenario,
    out: Path,
    *,
    realtime: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> RunResult:
    """Run scenario ``s`` in this process, recording to ``out`` (see the module docstring).
    Raises :class:`bus.cpu.KernelsNotPinned` where this interpreter's numpy would give other bits."""
    cpu.require_pinned(f"an in-process run of {s.name!r}")
    s = scn.with_behaviours(s)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_file():
        out.unlink()
    run = run_id(s)
    t0 = time.monotonic()
    writer = RecordingWriter(out)
    writer.add_metadata("run", {"run": run, **metadata(s, run, in_process=True)})
    for name, data in scn.attachments(s).items():
        writer.add_attachment(name, data, media_type="application/toml" if name.endswith(".toml") else "application/octet-stream")
    sink = Sink(writer, run)
    hub = Hub(run, record=lambda key, payload: sink.write(key, payload, None))
    launcher = hub.endpoint("launcher")
    last = scn.n_ticks(s)
    completed = -1
    cores: dict[str, Any] = {}

    def on_tick(_key: str, payload: bytes) -> None:
        nonlocal completed
        tick = launcher.decode(payload, messages.Tick, "clock")
        if tick is not None:
            completed = max(completed, tick.tick)
            if progress is not None:
                progress(tick.tick, last)

    started: set[str] = set()  # every agent id that ran (a restarted one once)
    owners: dict[str, _AgentOwner] = {}

    def start(agent: Any, kind: str, join_ns: int = 0) -> None:
        endpoint = hub.endpoint(agent.id)
        core = agent_entry.core(endpoint, s, agent, kind, join_ns)
        endpoint.owner = owners[agent.id] = _AgentOwner(core, crashed)
        cores[agent.id] = core
        started.add(agent.id)
        core.start()

    def crashed(owner: _AgentOwner) -> None:
        core = owner.core
        hub.detach(owner)
        # As its process would: its Stats on the way out, then the launcher sees exit code 1.
        core.transport.publish(keys.STATS, core.me, core.stats())
        del cores[core.me]
        launcher.publish(keys.CONTROL, "exited", exited(core.me, 1))
        clock.vanished(core.me)

    def on_killed(key: str, payload: bytes) -> None:
        # A killed core goes as a killed process does: at once, without its Stats.
        control = launcher.decode(payload, messages.Control, key)
        if control is not None and control.process in cores:
            hub.detach(owners[control.process])
            del cores[control.process]

    def on_join(key: str, payload: bytes) -> None:
        join = launcher.decode(payload, messages.Join, key)
        if join is not None and join.id not in cores:
            agent, kind = agent_entry.from_join(join, s)
            start(agent, kind, join.sim_ns)

    launcher.subscribe(keys.key(run, keys.CLOCK), on_tick)
    launcher.subscribe(keys.wildcard(run, keys.JOIN), on_join)
    launcher.subscribe(keys.key(run, keys.CONTROL, "killed"), on_killed)
    launcher.publish(keys.HELLO, "launcher", messages.Hello(sim_ns=0, id="launcher", kind="launcher", pid=os.getpid()))

    run_t0 = time.monotonic()

    def pace(tick: int) -> None:
        ahead = run_t0 + tick * s.dt - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)

    world = hub.endpoint("world")
    # No wall clock: a crashed core is known at once, not after a liveliness grace.
    clock = Clock(s, world, pace=pace if realtime else None, vanish_grace_s=0.0)
    world.owner = _ClockOwner(clock)
    clock.start()
    for agent_id in scn.agent_ids(s):
        start(*agent_entry.find(s, agent_id))
    alive_s = time.monotonic() - t0
    stopped = "completed"
    try:
        clock.poll()
        while not clock.over:
            if hub.deliver() == 0 and not clock.poll():
                waiting = sorted(clock.outstanding or clock.awaiting)
                raise RuntimeError(f"in-process run stuck at tick {clock.tick} ({clock.phase}): waiting for {waiting[:5]}")
        hub.deliver()  # the agents take control/end
    except KeyboardInterrupt:
        stopped = "signal"
    finally:
        wall_s = time.monotonic() - run_t0
        if stopped == "completed":
            completed = clock.last  # the scenario's last tick, or earlier when the run went quiet
        for core in cores.values():
            core.transport.publish(keys.STATS, core.me, core.stats())
        world.publish(keys.STATS, "world", clock.stats())
        publish_stop(launcher, s, completed)
        with contextlib.suppress(Exception):
            writer.add_metadata("recorder", sink.summary("control/stop" if stopped == "completed" else "SIGINT"))
        writer.close()

    sim_s = max(completed, 0) * s.dt
    return RunResult(
        path=str(out),
        run=run,
        agents=len(started),
        ticks=last,
        completed_ticks=completed,
        alive_s=alive_s,
        wall_s=wall_s,
        sim_s=sim_s,
        rtf=sim_s / wall_s if wall_s > 0 else float("nan"),
        stopped=stopped,
        failures=[],
        pids={name: os.getpid() for name in ["world", *cores]},
        startup={"agents": alive_s},
        routers=0,
        joined=len(started) - len(scn.agent_ids(s)),
        transport="inproc",
        expected_crashes=sorted(expected_crashes(s)),
    )
