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
import platform
import queue
import secrets
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import msgspec

from beaconswarm.bus import cpu, keys, messages
from beaconswarm.bus.messages import AssignRouter, Release, StartAgents
from beaconswarm.bus.tls import Authority
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario import stored
from beaconswarm.launcher.faults import HangSchedule, expected_crashes, parented
from beaconswarm.launcher.host import Mesh, MeshError, address_towards, credentials
from beaconswarm.launcher.supervisor import AGENT_TARGET, credentials_path, run_file
from beaconswarm.launcher.netns import HOST_ROUTER_PORT, HOST_TLS_PORT, Host

#: Agents connecting at once (started, liveliness token not yet seen): the router's accept
#: queue overflows when hundreds connect in one burst.
BATCH = 48
#: Wall seconds to wait for a batch of processes to declare their liveliness tokens.
START_TIMEOUT_S = 60.0
#: Wall seconds the recorder gets to finish the file after ``control/stop``.
RECORDER_FINISH_S = 60.0
#: Wall seconds the launcher waits, after the world exited, for the final Tick it published.
FINAL_TICK_S = 10.0
#: Wall seconds a restarted agent's old process may take to be seen gone before the new one starts.
RESTART_WAIT_S = 5.0
#: Routers the launcher runs by default: one. With shared memory off (``bus.session.config``)
#: one router took 1040 clients. At 1000 agents on 2 cores, four routers (~250 agents each)
#: were not clearly faster (RTF 0.13-0.23 over three runs, against 0.13-0.23 through one; noisy
#: under other load), and one of those three runs left 16 of 416541 control messages unrecorded
#: (not seen again). The world process (~67 % of a core), not the router (launcher ~35 %),
#: limits here. So extra routers, the way to span hosts, are opt-in (``execute(routers=n)``).
DEFAULT_ROUTERS = 1
#: The body of the world's process (an agent's: supervisor.AGENT_TARGET).
WORLD_TARGET = "beaconswarm.agents.world.process.main"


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
    stopped: str  # "completed", "signal", "world failed", "recorder failed"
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
    #: Agents the world gave up on: ``(agent, "crashed: ..." / "stalled: ...")``.
    dropped: list[tuple[str, str]] = []
    #: Messages the world rejected as impossible for the protocol (dropped, the run went on).
    rejected: int = 0
    #: Whether the recorder finished a complete file (every process's Stats and every counted message).
    recording_complete: bool = True
    #: Why the recording is not complete (empty when it is).
    recording_problem: str = ""
    #: Whether the run's router authenticated every client and enforced the ACL.
    access_control: bool = False
    #: Processes a scripted ``kill``/``restart`` fault killed: ``(agent, what)`` (by design).
    faulted: list[tuple[str, str]] = []
    #: Agents whose crash a ``raise`` fault scripted: their failure and drop are by design.
    expected_crashes: list[str] = []

    def problems(self) -> list[str]:
        """Everything that went wrong, one line each (the exit code is nonzero when any);
        what a scripted fault caused is not a problem."""
        planned = set(self.expected_crashes)
        out = [f"{name} exited abnormally ({code})" for name, code in self.failures if name not in planned]
        out += [f"{agent} was dropped: {why}" for agent, why in self.dropped if agent not in planned]
        if self.stopped not in ("completed", "signal"):
            out.append(f"the run ended early: {self.stopped}")
        if not self.recording_complete:
            out.append(f"the recording is incomplete: {self.recording_problem}")
        return out


def run_id(s: scn.Scenario, nonce: str = "") -> str:
    """The run's key chunk: scenario, seed and a nonce, so that two runs of one scenario on one
    router never share a key (the digest leaves the run id out: recordings.digest)."""
    return keys.check_name(f"{s.name}-s{s.seed}" + (f"-{nonce}" if nonce else ""), "run id")


def new_nonce() -> str:
    """A fresh run nonce (8 hex digits)."""
    return secrets.token_hex(4)


def default_out(s: scn.Scenario) -> Path:
    """``./out/<scenario>-seed<N>.mcap``."""
    return Path("out") / f"{s.name}-seed{s.seed}.mcap"


def _recorder_target() -> str | None:
    try:
        from beaconswarm.recordings import recorder
    except ImportError:
        return None
    return "beaconswarm.recordings.recorder.record" if hasattr(recorder, "record") else None


@contextlib.contextmanager
def _router(connect: str | None, settings: dict | None, also: Sequence[str] = (), tls: Any = None) -> Iterator[str]:
    from beaconswarm.bus import session

    if connect is not None:
        yield connect
    else:
        with session.router(access=settings, also=also, tls=tls) as endpoint:
            yield endpoint


def _release(mesh: Any, workers: list[str], run: str) -> None:
    """Ask every worker of a mesh run to stop what is left of it (a worker that cannot answer
    releases it anyway once this launcher's token leaves the mesh)."""
    for worker in workers:
        try:
            mesh.ask(worker, "release", Release(run=run))
        except Exception as exc:  # a vanished host has nothing left to stop
            print(f"swarm: host {worker}: {exc}", file=sys.stderr, flush=True)


def key_space_in_use(zs: Any, run: str) -> list[str]:
    """Processes already alive under ``swarm/<run>/`` on this router (a run must not share its keys)."""
    replies = zs.liveliness().get(keys.wildcard(run, keys.ALIVE), timeout=1.0)
    return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)


#: How a run's routers are linked, router ``k`` (1..) to: the launcher's (``star``), router
#: ``k - 1`` (``line``: a chain, each host's traffic relayed by the hosts before it), or every
#: router before it (``mesh``: peer-to-peer, Zenoh routes over the shortest link).
TOPOLOGIES = ("star", "line", "mesh")


def uplinks(topology: str, earlier: Sequence[str]) -> list[str]:
    """The endpoints the next router links to, ``earlier[j]`` being router ``j``'s (0: the
    launcher's) as the other hosts reach it; the first is its ``connect``."""
    if topology not in TOPOLOGIES:
        raise ValueError(f"topology: {topology!r} is not one of {', '.join(TOPOLOGIES)}")
    return [earlier[0]] if topology == "star" else [earlier[-1]] if topology == "line" else list(earlier)


def placement(ids: Sequence[str], n_hosts: int, here: frozenset[str] | set[str] = frozenset()) -> dict[str, int]:
    """Agent id -> the index of the host it runs on: agent ``i`` on host ``i % n_hosts``, except
    the agents in ``here``, which run on host 0 (the launcher's)."""
    return {agent: 0 if agent in here else i % n_hosts for i, agent in enumerate(ids)}


def metadata(s: scn.Scenario, run: str, hosts: Sequence[Host] | None = None,
             here: frozenset[str] | set[str] = frozenset(), topology: str | None = None, tls: bool = False,
             in_process: bool = False) -> dict[str, str]:
    """The run's ``run`` metadata record: scenario facts, run id, package versions, numpy's kernels
    (this process's ``in_process``, else its children's: :func:`bus.cpu.kernels`), the machine's
    architecture and C library (what else the bits depend on); across
    ``hosts``, which agents each runs (JSON: host name -> agent ids, :func:`placement`); with
    several routers, how they link (``topology``, and ``tls`` ``"mutual"`` over TLS)."""
    import json
    from importlib import metadata as dist_metadata

    meta = dict(scn.describe(s))
    meta["run"] = run
    if hosts:
        on = placement(scn.agent_ids(s), len(hosts), here)
        meta["hosts"] = json.dumps({host.name: [a for a, k_a in on.items() if k_a == k] for k, host in enumerate(hosts)})
    if topology is not None:
        meta["topology"] = topology
    if tls:
        meta["tls"] = "mutual"
    for dist in ("beaconswarm", "eclipse-zenoh", "numpy", "scipy", "filterpy", "msgspec", "mcap"):
        with contextlib.suppress(dist_metadata.PackageNotFoundError):
            meta[f"version.{dist}"] = dist_metadata.version(dist)
    meta["version.numpy.kernels"] = cpu.kernels(children=not in_process)
    meta["version.machine"] = platform.machine()
    libc, libc_version = platform.libc_ver()
    if libc:
        meta["version.libc"] = f"{libc} {libc_version}"
    return meta


def publish_stop(transport: Any, s: scn.Scenario, completed: int) -> None:
    """End a run: the launcher's ``Stats``, then ``control/stop`` (the recorder finishes once it
    holds every process's Stats and every message they count), at the last completed tick's time."""
    from beaconswarm.bus import messages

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
    nonce: str | None = None,
    secure: bool = True,
    live: int | None = None,
    on_phase: Callable[[str, int, int], None] | None = None,
    hosts: Sequence[Host] | None = None,
    mesh: str | None = None,
    workers: int | str | None = None,
    topology: str = "star",
    tls: bool = False,
) -> RunResult:
    """Run scenario ``s`` to completion (or until SIGINT/SIGTERM), recording to ``out``.

    ``routers``: how many routers the launcher runs (default :data:`DEFAULT_ROUTERS`); ignored with
    ``connect`` (an external router serves everyone). Which router a process uses is only its
    ``connect`` endpoint: it never enters a computation.

    ``nonce``: the run id's nonce (default: a fresh one). ``secure``: the launcher's routers
    authenticate every process with its own credentials and enforce the run's ACL
    (:mod:`bus.access`); an external router (``connect``) applies its own rules.
    ``on_phase(name, done, total)``: start-up progress (``routers``, ``recorder``, ``world``,
    ``agents``: how many of them are up), for the eye only.
    ``hosts``: run across these hosts (a :class:`launcher.netns.Testbed`'s), one router on each,
    linked to the launcher's; host 0 is the launcher's own (no namespace). Agent ``i`` of the
    scenario runs on host ``i % len(hosts)``, recorded in the ``run`` metadata (``hosts``).
    Replaces ``routers``; not with ``connect``.
    ``mesh``, ``workers``: run across the first ``workers`` (a count, or ``"auto"``: all) hosts
    whose ``swarm host`` workers are on the mesh router at ``mesh`` (:mod:`launcher.host`),
    each running its share of the agents (agent ``i`` on host ``i % (workers + 1)``, host 0
    this one; agents that join or restart at run time run here) on a router of the run it
    starts, linked to this one's. Recorded like ``hosts``.
    ``topology``: how the extra routers link (:data:`TOPOLOGIES`; recorded as ``topology``).
    ``tls``: the links between routers are mutual TLS with certificates of an authority made for
    this run (:mod:`bus.tls`; recorded as ``tls``); agents still reach their own router over TCP.
    ``live``: serve the run to Foxglove on this port of 127.0.0.1 (:mod:`recordings.live`; 0 picks
    a free one) as the run's observer; it enters no computation and publishes nothing.
    Raises :class:`launcher.errors.UsageError` if the run's key space is already in use there.
    """
    from beaconswarm.bus import access as acl
    from beaconswarm.bus import messages, session
    from beaconswarm.launcher.errors import UsageError
    from beaconswarm.launcher.supervisor import Supervisor, context

    if hosts is not None and (connect is not None or not hosts or hosts[0].netns is not None):
        raise ValueError("hosts: a run across hosts needs the launcher's own router and host 0 to be the launcher's")
    if (mesh is None) != (workers is None) or (mesh is not None and (connect is not None or hosts is not None)):
        raise ValueError("mesh and workers go together, and neither with connect or hosts")
    uplinks(topology, ["launcher"])  # a bad topology is refused before anything starts
    s = scn.with_behaviours(s)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_file():
        out.unlink()  # --out names the file to write; a previous recording there is replaced
    run = run_id(s, new_nonce() if nonce is None else nonce)
    recorder = _recorder_target()
    if recorder is None:
        print("swarm: warning: recordings.recorder is not available; running without a recording", file=sys.stderr)
    def router_count(hosts: list[Host] | None) -> int:
        n = len(hosts) if hosts else 1 if connect is not None else (routers if routers is not None else DEFAULT_ROUTERS)
        if n < 1:
            raise ValueError(f"routers: {n} is not a positive count")
        if tls and n < 2:
            raise ValueError("tls: it secures the links between a run's routers, and this run has one router")
        return n

    if mesh is None:
        router_count(hosts)  # refused before anything starts (with a mesh, once the workers are known)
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
    offered: list[Any] = []  # the workers' Capacity, host 1 onwards
    if mesh is not None:
        with session.client(mesh) as probe:
            try:
                offered = Mesh(probe, mesh).take(workers if workers == "auto" else int(workers))  # type: ignore[arg-type]
            except MeshError as exc:
                raise UsageError(str(exc)) from None
        hosts = [Host("launcher", None, address_towards(mesh))] + [Host(c.host, None, c.address) for c in offered]
    n_routers = router_count(hosts)
    extra = [f"router{k}" for k in range(1, n_routers)]
    # A worker's agents are not this launcher's children: the ones a process fault signals run here.
    here = parented(s) if mesh is not None else set()
    on_host = placement(agents, n_routers, here)
    # Identities for agents joining at run time: enough for a [deployment] budget's beacons.
    joiners = max(acl.JOINERS, s.deployment.budget if s.deployment is not None else 0)
    access = acl.Access(run, agents, routers=extra, joiners=joiners) if secure and connect is None else None
    settings = access.router_settings() if access is not None else None

    def link(where: str, role: str) -> str | acl.Link:
        return access.link(where, role) if access is not None else where

    def agent_link(where: str, agent: str) -> str | acl.Link:
        return access.agent_link(where, agent) if access is not None else where

    def phase(name: str, done: int, total: int) -> None:
        if on_phase is not None:
            on_phase(name, done, total)

    netns_of: dict[str, str | None] = {}  # router endpoint -> the namespace of its host (across hosts)
    controls: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    dropped: list[tuple[str, str]] = []
    faulted: list[tuple[str, str]] = []  # processes a scripted fault killed (not failures)
    hangs = HangSchedule(s)
    rejected = 0
    with contextlib.ExitStack() as stack:
        signals = stack.enter_context(_Signals())
        # Across hosts the launcher's router also listens where the other hosts reach it.
        authority = Authority(run) if tls else None
        here_at = hosts[0].address if hosts else "127.0.0.1"
        bridge = (f"{'tls' if tls else 'tcp'}/{here_at}:{session.free_port(here_at)}" if hosts or tls else None)
        endpoint = stack.enter_context(_router(connect, settings, [bridge] if bridge else [],
                                               authority.issue("launcher", [here_at]) if authority else None))
        meshed = Mesh(stack.enter_context(session.client(mesh)), mesh) if mesh is not None else None
        if meshed is not None:
            stack.enter_context(meshed.running(run))
            # Released at the end, and if this launcher dies its token's end releases them.
            stack.callback(_release, meshed, [c.host for c in offered], run)
        zs = stack.enter_context(session.client(link(endpoint, acl.LAUNCHER)))
        if key_space_in_use(zs, run):
            raise UsageError(f"run id {run!r}: the key space {keys.prefix(run)}/ is in use on {endpoint} (another run is alive there)")
        # Every process reads the scenario from one file instead of its own pickled copy.
        data, sha256 = stored.encode(s)
        stored_at = acl.write_private(run_file(run, ".scenario.pickle"), data)
        stack.callback(stored_at.unlink, missing_ok=True)
        shared = stored.Stored(str(stored_at), sha256)
        if access is not None:
            creds = acl.write_private(credentials_path(run), access.observer_config(endpoint))
            stack.callback(creds.unlink, missing_ok=True)
            print(f"swarm: router {endpoint} (authentication and access control on); "
                  f"observer config: {creds}", file=sys.stderr, flush=True)
        elif connect is not None:
            print(f"swarm: router {endpoint} is not this run's: its own access rules apply", file=sys.stderr, flush=True)
        if live is not None:
            from beaconswarm.recordings.live import LiveView

            view = stack.enter_context(LiveView(link(endpoint, acl.OBSERVER), run, port=live))
            print(f"swarm: live view for Foxglove at {view.url} (Open connection > Foxglove WebSocket)",
                  file=sys.stderr, flush=True)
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
        bus.subscribe(keys.wildcard(run, keys.CONTROL), lambda k, p: controls.put(p))

        def note_controls() -> None:
            nonlocal rejected
            while True:
                try:
                    c = bus.decode(controls.get_nowait(), messages.Control, "control")
                except queue.Empty:
                    return
                if c is None:
                    continue
                if c.verb in ("crashed", "stalled"):
                    dropped.append((c.process, f"{c.verb}: {c.detail}"))
                elif c.verb == "rejected":
                    rejected += 1
                elif c.verb == "killed" and c.process in agents:
                    supervisor.kill(c.process)  # the world took it out of the run already
                    faulted.append((c.process, c.detail))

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

        def restart(join: messages.Join) -> None:
            """A fresh process for a restarted agent, once its old one is gone (reaped, and its
            liveliness token's end seen: the world must not take that end for the new one's)."""
            supervisor.kill(join.id)
            deadline = time.monotonic() + RESTART_WAIT_S
            while time.monotonic() < deadline:
                with lock:
                    if join.id not in alive:
                        break
                time.sleep(0.005)
            where = endpoints[agents.index(join.id) % len(endpoints)]
            supervisor.start(join.id, AGENT_TARGET, netns=netns_of.get(where), connect=agent_link(where, join.id), run=run,
                             s=shared, agent=join.id, join=join)

        try:
            # More routers, linked as the topology says; an agent connects to its host's router
            # (across hosts: each in its host's namespace, listening on its host's address).
            endpoints = [endpoint]
            reached = [bridge or endpoint]  # each router's endpoint as the other hosts reach it
            remote: dict[str, list[str]] = {}  # worker -> its agents (a mesh run)
            toml = scn.to_toml_bytes(s).decode() if meshed is not None else ""  # what every worker validates
            for k, name in enumerate(extra, start=1):
                # A router links to the ones before it: on a line or in a mesh they must be up
                # (listening) first, or its link waits for Zenoh's retry backoff.
                if topology != "star" and k > 1 and await_alive([extra[k - 2]]):
                    raise RuntimeError(f"routers did not come up: {extra[k - 2]}")
                up, *also = uplinks(topology, reached)
                if meshed is not None:  # the worker of host k starts the run's router there
                    at = offered[k - 1].address
                    given = meshed.ask(offered[k - 1].host, "assign", AssignRouter(
                        run=run, router=name, launcher=up, credentials=credentials(link(up, name)), scenario=toml,
                        access=settings, also=also, tls=authority.issue(name, [at]) if authority else None))
                    remote[offered[k - 1].host] = [a for a in agents if on_host[a] == k]
                    reached.append(given.router)
                    continue
                host = hosts[k] if hosts else None
                at = host.address if host else "127.0.0.1"
                where = f"tcp/{at}:{HOST_ROUTER_PORT}" if host else session.endpoint(session.free_port())
                # Over TLS the routers link on a port of their own; the host's agents stay on TCP.
                linked = f"tls/{at}:{HOST_TLS_PORT if host else session.free_port()}" if authority else where
                supervisor.start(name, "beaconswarm.bus.session.serve_router", netns=host.netns if host else None,
                                 listen=[where, linked] if authority else where, connect=link(up, name), run=run,
                                 process=name, access=settings, also_connect=also,
                                 tls=authority.issue(name, [at]) if authority else None)
                endpoints.append(where)
                reached.append(linked)
                netns_of[where] = host.netns if host else None
            if await_alive(extra):
                raise RuntimeError(f"routers did not come up: {', '.join(await_alive(extra, 0.0))}")
            phases["routers"] = time.monotonic() - t0
            phase("routers", n_routers, n_routers)
            if recorder is not None:
                supervisor.start(
                    "recorder",
                    recorder,
                    death_signal=signal.SIGTERM,
                    connect=link(endpoint, acl.RECORDER),
                    run=run,
                    path=out,
                    metadata=metadata(s, run, hosts, here, topology if n_routers > 1 else None, tls),
                    attachments=scn.attachments(s),
                )
                if await_alive(["recorder"]):
                    raise RuntimeError("the recorder did not come up (no alive/recorder token)")
                phase("recorder", 1, 1)
            # Announced once the recorder listens, like everything the run publishes.
            bus.publish(keys.HELLO, "launcher", messages.Hello(sim_ns=0, id="launcher", kind="launcher", pid=os.getpid()))
            world_kwargs: dict[str, Any] = dict(connect=link(endpoint, acl.WORLD), run=run, s=shared, realtime=realtime)
            if stall_s is not None:
                world_kwargs["stall_s"] = stall_s
            phases["recorder"] = time.monotonic() - t0 - phases["routers"]
            supervisor.start("world", WORLD_TARGET, **world_kwargs)
            if await_alive(["world"]):
                raise RuntimeError("the world process did not come up")
            phase("world", 1, 1)
            phases["world"] = time.monotonic() - t0 - phases["routers"] - phases["recorder"]
            # A sliding window of connecting agents: at most BATCH started but not yet alive.
            started: list[str] = []
            for worker, theirs in remote.items():
                meshed.ask(worker, "start", StartAgents(run=run, agents={a: credentials(agent_link(bridge, a)) for a in theirs}))
                started += theirs
            pending = [a for a in agents if a not in started]
            router_of = {agent: endpoints[on_host[agent] if meshed is None else 0] for agent in agents}
            deadline = time.monotonic() + START_TIMEOUT_S + len(agents) * 0.05
            shown_up = -1
            while time.monotonic() < deadline and not signals.flag.is_set():
                with lock:
                    up = sum(1 for a in started if a in alive)
                if up != shown_up:
                    shown_up = up
                    phase("agents", up, len(agents))
                if not pending and up == len(started):
                    break
                for _ in range(min(len(pending), BATCH - (len(started) - up))):
                    agent = pending.pop(0)
                    supervisor.start(agent, AGENT_TARGET, netns=netns_of.get(router_of[agent]),
                                     connect=agent_link(router_of[agent], agent), run=run, s=shared, agent=agent)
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
                    if join is not None and join.id in supervisor.processes:
                        # A restart fault: the world only brings back an agent it took out.
                        restart(join)
                    elif join is not None:
                        # The world waits for its hello before the tick it joins at.
                        where = endpoints[len(agents) % len(endpoints)]
                        netns = netns_of.get(where)
                        try:
                            joiner = access.joiner(where) if access is not None else where
                        except RuntimeError as exc:  # the pool is spent: the world drops it as never saying hello
                            print(f"swarm: {join.id} cannot join: {exc}", file=sys.stderr, flush=True)
                            continue
                        supervisor.start(join.id, AGENT_TARGET, netns=netns, connect=joiner, run=run, s=shared, agent=join.id, join=join)
                        agents.append(join.id)
                try:
                    payload = ticks.get(timeout=0.1)
                except queue.Empty:
                    payload = None
                while payload is not None:
                    t = bus.decode(payload, tick_type, "clock")
                    if t is not None:
                        hangs.start(t.tick, supervisor)
                        completed = max(completed, t.tick)
                        if t.final:
                            final_tick = t.tick
                        if progress is not None:
                            progress(t.tick, last_tick)
                    try:
                        payload = ticks.get_nowait()
                    except queue.Empty:
                        payload = None
                hangs.resume_due(supervisor)
                for name, code in supervisor.failures():
                    _report_failure(bus, name, code)
                note_controls()
                if signals.flag.is_set():
                    stopped = "signal"
                    break
                if "recorder" in supervisor.processes and supervisor.processes["recorder"].exitcode is not None:
                    # Nothing is recorded any more: going on would only produce an unrecorded run.
                    print("swarm: the recorder died; stopping the run", file=sys.stderr, flush=True)
                    stopped = "recorder failed"
                    break
                if supervisor.processes["world"].exitcode is not None:
                    if supervisor.processes["world"].exitcode != 0:
                        stopped = "world failed"
                    break
            wall_s = time.monotonic() - run_t0
            hangs.resume_all(supervisor)  # a stopped process could neither finish nor be stopped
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
                supervisor.wait([a for a in agents if a in supervisor.processes], 30.0)
            supervisor.terminate(agents + ["world"])
            for name, code in supervisor.failures():
                _report_failure(bus, name, code)
            note_controls()
        finally:
            hangs.resume_all(supervisor)
            if "world" in supervisor.processes:
                supervisor.terminate(agents + ["world"])
            publish_stop(bus, s, completed)
            if "recorder" in supervisor.processes and supervisor.wait(["recorder"], RECORDER_FINISH_S):
                print("swarm: warning: the recorder did not finish in time; stopping it", file=sys.stderr)
            supervisor.shutdown()
            bus.close()

    complete, problem = recording_state(out) if recorder is not None else (False, "no recorder")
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
        failures=sorted((n, c) for n, c in supervisor.reported.items() if n not in supervisor.killed),
        pids={name: p.pid or 0 for name, p in supervisor.processes.items()},
        startup=phases,
        routers=n_routers,
        dropped=dropped,
        rejected=rejected,
        faulted=faulted,
        expected_crashes=sorted(expected_crashes(s)),
        recording_complete=complete,
        recording_problem=problem,
        access_control=access is not None,
    )


def recording_state(path: Path) -> tuple[bool, str]:
    """``(complete, why not)`` from the recorder's own summary in the finished file."""
    from beaconswarm.recordings import reader

    try:
        summary = reader.metadata(path).get("recorder")
    except Exception as exc:  # a file the recorder never finished
        return False, f"{path}: {exc}"
    if summary is None:
        return False, f"{path}: the recorder's summary is missing (it did not finish the file)"
    if summary.get("complete") == "true":
        return True, ""
    why = [f"stopped by {summary.get('stopped_by')}"]
    if summary.get("missing_stats"):
        why.append(f"no Stats from {summary['missing_stats']}")
    return False, ", ".join(why)


def exited(name: str, code: int) -> messages.Control:
    """The launcher's ``control/exited`` of a process that ended abnormally with ``code``."""
    how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
    return messages.Control(sim_ns=0, verb="exited", process=name, detail=how)


def _report_failure(bus, name: str, code: int) -> None:
    message = exited(name, code)
    print(f"swarm: {name} crashed ({message.detail})", file=sys.stderr, flush=True)
    bus.publish(keys.CONTROL, "exited", message)
