"""Launch one run: router, recorder, world and one process per agent; supervise; stop in order.

Order of a run (design notes, "Processes"): a Zenoh router on a free loopback port (or
``--connect``), optionally more router processes linked to it with the agents spread over
them (``execute(routers=n)``); the recorder, waited for until its ``alive/recorder`` token is up; the world,
waited for likewise; the agents, started in batches whose tokens are waited for (a burst of
hundreds of connections overflows the router's accept queue); then the world runs the lockstep
clock while the launcher prints progress and watches for crashed children. At the end, or on
SIGINT/SIGTERM: agents and world stop, the launcher publishes its ``Stats`` and
``control/stop``, the recorder finishes the MCAP file, every child is joined.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgspec

from bus import keys
from agents import scenario as scn

#: Agents connecting at once (started, liveliness token not yet seen): the router's accept
#: queue overflows when hundreds connect in one burst.
BATCH = 48
#: Wall seconds to wait for a batch of processes to declare their liveliness tokens.
START_TIMEOUT_S = 60.0
#: Wall seconds the recorder gets to finish the file after ``control/stop``.
RECORDER_FINISH_S = 60.0
#: Wall seconds the launcher waits, after the world exited, for the final Tick it published.
FINAL_TICK_S = 10.0
#: Routers the launcher runs by default: one. With shared memory off (``bus.session.config``)
#: one router took 1040 clients. At 1000 agents on 2 cores, four routers (~250 agents each)
#: were not clearly faster (RTF 0.13-0.23 over three runs, against 0.13-0.23 through one; noisy
#: under other load), and one of those three runs left 16 of 416541 control messages unrecorded
#: (not seen again). The world process (~67 % of a core), not the router (launcher ~35 %),
#: limits here. So extra routers, the way to span hosts, are opt-in (``execute(routers=n)``).
DEFAULT_ROUTERS = 1
#: The bodies of the world's and of every agent's process.
WORLD_TARGET = "agents.world.process.main"
AGENT_TARGET = "agents.agent.main"


class RunResult(msgspec.Struct):
    """What a finished run reports (the CLI prints it; tests and the benchmark read it)."""

    path: str
    run: str
    agents: int
    ticks: int
    completed_ticks: int
    alive_s: float
    wall_s: float
    sim_s: float
    rtf: float
    stopped: str  # "completed", "signal", "world failed"
    failures: list[tuple[str, int]]
    pids: dict[str, int]
    #: Wall seconds of each start-up phase: routers, recorder, world, agents (their sum is ``alive_s``).
    startup: dict[str, float] = {}
    #: Routers of the run (1 with ``--connect``: the external one).
    routers: int = 1
    #: Agents that joined at run time (spawned), included in ``agents``.
    joined: int = 0
    #: ``"processes"`` (one OS process per agent) or ``"inproc"`` (one process for the run).
    transport: str = "processes"


def run_id(s: scn.Scenario) -> str:
    """The run's key chunk: a function of the scenario and seed only (it is part of the digest)."""
    return keys.check_name(f"{s.name}-s{s.seed}", "run id")


def default_out(s: scn.Scenario) -> Path:
    """``./out/<scenario>-seed<N>.mcap``."""
    return Path("out") / f"{s.name}-seed{s.seed}.mcap"


def _recorder_target() -> str | None:
    try:
        from recordings import recorder
    except ImportError:
        return None
    return "recordings.recorder.record" if hasattr(recorder, "record") else None


@contextlib.contextmanager
def _router(connect: str | None) -> Iterator[str]:
    from bus import session

    if connect is not None:
        yield connect
    else:
        with session.router() as endpoint:
            yield endpoint


def metadata(s: scn.Scenario, run: str) -> dict[str, str]:
    """The run's ``run`` metadata record: scenario facts, run id, package versions."""
    from importlib import metadata as dist_metadata

    meta = dict(scn.describe(s))
    meta["run"] = run
    for dist in ("beaconswarm", "eclipse-zenoh", "numpy", "msgspec", "mcap"):
        with contextlib.suppress(dist_metadata.PackageNotFoundError):
            meta[f"version.{dist}"] = dist_metadata.version(dist)
    return meta


def publish_stop(transport: Any, s: scn.Scenario, completed: int) -> None:
    """End a run: the launcher's ``Stats``, then ``control/stop`` (the recorder finishes once it
    holds every process's Stats and every message they count), at the last completed tick's time."""
    from bus import messages

    end_ns = scn.tick_time_ns(s, max(completed, 0))
    transport.publish(keys.STATS, "launcher", messages.Stats(sim_ns=end_ns, process="launcher", published=transport.published(), malformed=transport.malformed))
    transport.publish(keys.CONTROL, "stop", messages.Control(sim_ns=end_ns, verb="stop"))


class _Signals:
    """SIGINT/SIGTERM set a flag for the launcher's loop (restored afterwards)."""

    def __init__(self) -> None:
        self.flag = threading.Event()
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, lambda *_: self.flag.set())
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def execute(
    s: scn.Scenario,
    out: Path,
    *,
    realtime: bool = False,
    connect: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    stall_s: float | None = None,
    on_started: Callable[[dict[str, int]], None] | None = None,
    routers: int | None = None,
) -> RunResult:
    """Run scenario ``s`` to completion (or until SIGINT/SIGTERM), recording to ``out``.

    ``routers``: how many routers the launcher runs (default :data:`DEFAULT_ROUTERS`); ignored with
    ``connect`` (an external router serves everyone). Which router a process uses is only its
    ``connect`` endpoint: it never enters a computation.
    """
    from bus import messages, session
    from launcher.supervisor import Supervisor, context

    s = scn.with_behaviours(s)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_file():
        out.unlink()  # --out names the file to write; a previous recording there is replaced
    run = run_id(s)
    recorder = _recorder_target()
    if recorder is None:
        print("swarm: warning: recordings.recorder is not available; running without a recording", file=sys.stderr)
    ctx = context()  # the forkserver starts before any Zenoh session exists in this process
    supervisor = Supervisor(ctx)
    agents = scn.agent_ids(s)  # grows as agents join
    last_tick = scn.n_ticks(s)
    completed = -1
    final_tick: int | None = None
    stopped = "completed"
    t0 = time.monotonic()
    alive_s = float("nan")
    run_t0 = t0
    wall_s = float("nan")
    phases: dict[str, float] = {"routers": 0.0, "recorder": 0.0}
    n_routers = 1 if connect is not None else (routers if routers is not None else DEFAULT_ROUTERS)
    if n_routers < 1:
        raise ValueError(f"routers: {n_routers} is not a positive count")

    with _Signals() as signals, _router(connect) as endpoint, session.client(endpoint) as zs:
        bus = session.Bus(zs, run, "launcher")
        alive: set[str] = set()
        lock = threading.Lock()

        def on_alive(process: str, up: bool) -> None:
            with lock:
                (alive.add if up else alive.discard)(process)

        bus.watch_alive(on_alive)
        ticks: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        bus.subscribe(bus.key(keys.CLOCK), lambda k, p: ticks.put(p))
        joins: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        bus.subscribe(keys.wildcard(run, keys.JOIN), lambda k, p: joins.put(p))

        def await_alive(names: list[str], timeout: float = START_TIMEOUT_S) -> list[str]:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not signals.flag.is_set():
                with lock:
                    missing = [n for n in names if n not in alive]
                if not missing:
                    return []
                if any(supervisor.processes[n].exitcode is not None for n in missing if n in supervisor.processes):
                    break
                time.sleep(0.01)
            with lock:
                return [n for n in names if n not in alive]

        try:
            # More routers, each linked to the launcher's; agent i connects to endpoints[i % n].
            endpoints = [endpoint]
            extra = [f"router{k}" for k in range(1, n_routers)]
            for name in extra:
                where = session.endpoint(session.free_port())
                supervisor.start(name, "bus.session.serve_router", listen=where, connect=endpoint, run=run, process=name)
                endpoints.append(where)
            if await_alive(extra):
                raise RuntimeError(f"routers did not come up: {', '.join(await_alive(extra, 0.0))}")
            phases["routers"] = time.monotonic() - t0
            if recorder is not None:
                supervisor.start(
                    "recorder",
                    recorder,
                    death_signal=signal.SIGTERM,
                    connect=endpoint,
                    run=run,
                    path=out,
                    metadata=metadata(s, run),
                    attachments=scn.attachments(s),
                )
                if await_alive(["recorder"]):
                    raise RuntimeError("the recorder did not come up (no alive/recorder token)")
            # Announced once the recorder listens, like everything the run publishes.
            bus.publish(keys.HELLO, "launcher", messages.Hello(sim_ns=0, id="launcher", kind="launcher", pid=os.getpid()))
            world_kwargs: dict[str, Any] = dict(connect=endpoint, run=run, s=s, realtime=realtime)
            if stall_s is not None:
                world_kwargs["stall_s"] = stall_s
            phases["recorder"] = time.monotonic() - t0 - phases["routers"]
            supervisor.start("world", WORLD_TARGET, **world_kwargs)
            if await_alive(["world"]):
                raise RuntimeError("the world process did not come up")
            phases["world"] = time.monotonic() - t0 - phases["routers"] - phases["recorder"]
            # A sliding window of connecting agents: at most BATCH started but not yet alive.
            pending = list(agents)
            router_of = {agent: endpoints[i % len(endpoints)] for i, agent in enumerate(agents)}
            started: list[str] = []
            deadline = time.monotonic() + START_TIMEOUT_S + len(agents) * 0.05
            while time.monotonic() < deadline and not signals.flag.is_set():
                with lock:
                    up = sum(1 for a in started if a in alive)
                if not pending and up == len(started):
                    break
                for _ in range(min(len(pending), BATCH - (len(started) - up))):
                    agent = pending.pop(0)
                    supervisor.start(agent, AGENT_TARGET, connect=router_of[agent], run=run, s=s, agent=agent)
                    started.append(agent)
                time.sleep(0.005)
            with lock:
                missing = [a for a in agents if a not in alive]
            if missing:
                print(f"swarm: warning: {len(missing)} agents did not come up: {', '.join(missing[:5])}", file=sys.stderr)
            alive_s = time.monotonic() - t0
            phases["agents"] = alive_s - phases["world"] - phases["recorder"] - phases["routers"]
            run_t0 = time.monotonic()
            if on_started is not None:
                on_started({name: p.pid or 0 for name, p in supervisor.processes.items()})

            # The world runs the clock; follow its ticks, start the agents that join, watch the children.
            tick_type = messages.Tick
            while True:
                while True:
                    try:
                        payload = joins.get_nowait()
                    except queue.Empty:
                        break
                    join = bus.decode(payload, messages.Join, "join")
                    if join is not None and join.id not in supervisor.processes:
                        # The world waits for its hello before the tick it joins at.
                        where = endpoints[len(agents) % len(endpoints)]
                        supervisor.start(join.id, AGENT_TARGET, connect=where, run=run, s=s, agent=join.id, join=join)
                        agents.append(join.id)
                try:
                    payload = ticks.get(timeout=0.1)
                except queue.Empty:
                    payload = None
                while payload is not None:
                    t = bus.decode(payload, tick_type, "clock")
                    if t is not None:
                        completed = max(completed, t.tick)
                        if t.final:
                            final_tick = t.tick
                        if progress is not None:
                            progress(t.tick, last_tick)
                    try:
                        payload = ticks.get_nowait()
                    except queue.Empty:
                        payload = None
                for name, code in supervisor.failures():
                    _report_failure(bus, name, code)
                if signals.flag.is_set():
                    stopped = "signal"
                    break
                if supervisor.processes["world"].exitcode is not None:
                    if supervisor.processes["world"].exitcode != 0:
                        stopped = "world failed"
                    break
            wall_s = time.monotonic() - run_t0
            # Agents finish by themselves after the final tick; anything left is stopped.
            if stopped == "completed":
                # The world exits 0 only after its final tick; the last Tick samples may still be
                # in flight here, and the stop/stats times below are recorded content. The final
                # tick is the scenario's last unless the run went quiet earlier (control/quiet):
                # then wait for that Tick (it was published before the world exited).
                deadline = time.monotonic() + FINAL_TICK_S
                while final_tick is None and time.monotonic() < deadline:
                    try:
                        t = bus.decode(ticks.get(timeout=0.1), tick_type, "clock")
                    except queue.Empty:
                        continue
                    if t is not None and t.final:
                        final_tick = t.tick
                completed = final_tick if final_tick is not None else last_tick
                supervisor.wait(agents, 30.0)
            supervisor.terminate(agents + ["world"])
            for name, code in supervisor.failures():
                _report_failure(bus, name, code)
        finally:
            if "world" in supervisor.processes:
                supervisor.terminate(agents + ["world"])
            publish_stop(bus, s, completed)
            if "recorder" in supervisor.processes and supervisor.wait(["recorder"], RECORDER_FINISH_S):
                print("swarm: warning: the recorder did not finish in time; stopping it", file=sys.stderr)
            supervisor.shutdown()
            bus.close()

    sim_s = max(completed, 0) * s.dt
    return RunResult(
        path=str(out),
        run=run,
        agents=len(agents),
        joined=len(agents) - len(scn.agent_ids(s)),
        ticks=last_tick,
        completed_ticks=completed,
        alive_s=alive_s,
        wall_s=wall_s,
        sim_s=sim_s,
        rtf=sim_s / wall_s if wall_s > 0 else float("nan"),
        stopped=stopped,
        failures=sorted(supervisor.reported.items()),
        pids={name: p.pid or 0 for name, p in supervisor.processes.items()},
        startup=phases,
        routers=n_routers,
    )


def _report_failure(bus, name: str, code: int) -> None:
    from bus import messages

    how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
    print(f"swarm: {name} crashed ({how})", file=sys.stderr, flush=True)
    bus.publish(keys.CONTROL, "exited", messages.Control(sim_ns=0, verb="exited", process=name, detail=how))
