"""``swarm host``: the worker of one machine in runs across hosts, and the launcher's side of it.

A worker joins a mesh router (``--connect``, or it is that router: ``--listen``), declares its
liveliness token ``swarm-hosts/<name>`` and answers on four queryables (:mod:`bus.keys`):
``capacity`` (:class:`bus.messages.Capacity`), ``assign`` (start run R's router on this host,
linked to R's launcher, with R's ACL: a router's ACL is fixed when it opens, so every run gets
its own), ``start`` (start R's agents here, on that router) and ``release`` (stop R's processes
here). Its processes come from its own forkserver under a :class:`launcher.supervisor.Supervisor`,
as on the launcher's machine: each watches the worker, so none outlives it (a killed worker's
agents end at once; their liveliness tokens vanish and the run's world records them crashed). A
run whose launcher's token ``swarm-runs/<run>`` leaves the mesh is released at once.

The launcher's side (:class:`Mesh`) finds the workers present, takes the first ``n`` by name,
and drives them; which host an agent runs on never enters a computation.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import threading
from collections.abc import Iterator
from typing import Any

import msgspec

from beaconswarm.bus import codec, keys
from beaconswarm.bus.messages import AssignRouter, Capacity, Credentials, HostReply, Release, StartAgents

#: Wall seconds the launcher waits for a worker's answer (starting a run's router and hundreds of
#: agents is serial there too).
REPLY_S = 120.0
#: Wall seconds the launcher waits for the workers' tokens when it looks for them.
DISCOVER_S = 2.0


def address_towards(endpoint: str) -> str:
    """This machine's address on the route to ``endpoint`` (``tcp/HOST:PORT``): where the hosts
    beyond it reach this one. No packet is sent (a UDP socket's connect only picks the route)."""
    where = endpoint.split("/", 1)[-1]
    host, _, port = where.rpartition(":")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect((host.strip("[]"), int(port)))
        return sock.getsockname()[0]


class Worker:
    """The runs a worker serves: their processes, started and stopped on the mesh's requests."""

    def __init__(self, name: str, address: str, supervisor: Any) -> None:
        self.name = name
        self.address = address
        self.supervisor = supervisor
        self.lock = threading.Lock()
        self.runs: dict[str, dict[str, Any]] = {}  # run -> its router endpoint, stored scenario, processes

    def capacity(self) -> Capacity:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        return Capacity(host=self.name, address=self.address, cores=os.cpu_count() or 1, memory_bytes=memory, pid=os.getpid())

    def assign(self, a: AssignRouter) -> HostReply:
        """Start run ``a.run``'s router here and keep its scenario for its agents."""
        from beaconswarm.agents import scenario as scn
        from beaconswarm.agents.scenario import stored
        from beaconswarm.bus import session
        from beaconswarm.bus.access import Link, write_private
        from beaconswarm.launcher.supervisor import run_file

        keys.check_name(a.run, "run id")
        s = scn.with_behaviours(scn.loads(a.scenario, f"run {a.run}'s scenario"))
        data, sha256 = stored.encode(s)
        path = write_private(run_file(a.run, f".{self.name}.scenario.pickle"), data)
        where = f"tcp/{self.address}:{session.free_port(self.address)}"
        # Over TLS the other routers link on a port of its own; this host's agents stay on TCP.
        linked = f"tls/{self.address}:{session.free_port(self.address)}" if a.tls is not None else where
        with self.lock:
            if a.run in self.runs:
                return HostReply(ok=False, error=f"run {a.run} is already assigned to host {self.name}")
            self.runs[a.run] = {"router": where, "stored": stored.Stored(str(path), sha256), "processes": []}
        self._start(a.run, a.router, "beaconswarm.bus.session.serve_router", listen=[where, linked] if a.tls else where, run=a.run,
                    process=a.router, access=a.access, also_connect=list(a.also), tls=a.tls,
                    connect=Link(a.launcher, a.credentials.user, a.credentials.password) if a.credentials.user else a.launcher)
        return HostReply(ok=True, router=linked)

    def start(self, request: StartAgents) -> HostReply:
        """Start ``request``'s agents on this host's router of their run."""
        from beaconswarm.bus.access import Link
        from beaconswarm.launcher.supervisor import AGENT_TARGET

        with self.lock:
            run = self.runs.get(request.run)
        if run is None:
            return HostReply(ok=False, error=f"run {request.run} has no router on host {self.name} (assign first)")
        for agent, c in sorted(request.agents.items()):
            keys.check_name(agent, "agent id")
            connect = Link(run["router"], c.user, c.password) if c.user else run["router"]
            self._start(request.run, agent, AGENT_TARGET, connect=connect, run=request.run, s=run["stored"], agent=agent)
        return HostReply(ok=True)

    def _start(self, of_run: str, name: str, target: str, **kwargs: Any) -> None:
        process = f"{of_run}.{name}"
        self.supervisor.start(process, target, **kwargs)
        with self.lock:
            self.runs[of_run]["processes"].append(process)

    def release(self, run: str) -> HostReply:
        """Stop every process of ``run`` here and forget its scenario (nothing of it is left)."""
        with self.lock:
            held = self.runs.pop(run, None)
        if held is None:
            return HostReply(ok=True)
        self.supervisor.terminate(held["processes"], grace=5.0)
        for process in held["processes"]:
            self.supervisor.processes.pop(process, None)
        with contextlib.suppress(OSError):
            os.unlink(held["stored"].path)
        return HostReply(ok=True)

    def release_all(self) -> None:
        for run in list(self.runs):
            self.release(run)


def serve(name: str, connect: str | None = None, listen: str | None = None, address: str | None = None,
          stop: threading.Event | None = None) -> None:
    """Run a worker named ``name`` until SIGTERM (or ``stop``): on the mesh router at ``connect``,
    or being that router, listening on ``listen``. ``address``: where other hosts reach this
    one (default: this machine's address towards the mesh)."""
    import zenoh

    from beaconswarm.bus import session
    from beaconswarm.launcher.supervisor import Supervisor, context

    if (connect is None) == (listen is None):
        raise ValueError("a worker needs exactly one of connect (a mesh router) and listen (be the mesh router)")
    keys.check_name(name, "host name")
    address = address or address_towards(connect or listen or "")
    stop = stop or threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    supervisor = Supervisor(context())  # its forkserver starts before any Zenoh session here
    worker = Worker(name, address, supervisor)
    conf = session.config(mode="router", listen=listen) if listen else session.config(mode="client", connect=connect)
    with zenoh.open(conf) as zs:
        def answer(verb: str, handle: Any, message_type: type | None) -> None:
            def reply(query: Any) -> None:
                try:
                    if message_type is None:
                        answer: msgspec.Struct = handle()
                    else:
                        payload = query.payload.to_bytes() if query.payload is not None else b""
                        answer = handle(codec.decode(payload, message_type))
                except Exception as exc:  # a bad request is answered, the worker lives on
                    answer = HostReply(ok=False, error=f"{verb}: {type(exc).__name__}: {exc}")
                query.reply(keys.host(name, verb), codec.encode(answer))

            # Starting hundreds of processes takes seconds: not on one of Zenoh's own threads.
            queryables.append(zs.declare_queryable(
                keys.host(name, verb), lambda query: threading.Thread(target=reply, args=(query,), daemon=True).start()))

        queryables: list[Any] = []
        answer("capacity", worker.capacity, None)
        answer("assign", worker.assign, AssignRouter)
        answer("start", worker.start, StartAgents)
        answer("release", lambda r: worker.release(r.run), Release)

        def on_launcher(sample: Any) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:  # the run's launcher left the mesh
                run = str(sample.key_expr).rpartition("/")[2]
                threading.Thread(target=worker.release, args=(run,), daemon=True).start()

        watch = zs.liveliness().declare_subscriber(f"{keys.RUNS_ROOT}/*", on_launcher)
        token = zs.liveliness().declare_token(keys.host(name))
        print(f"swarm host {name}: at {address}, on the mesh {'listening on ' + listen if listen else 'via ' + str(connect)}",
              file=sys.stderr, flush=True)
        try:
            while not stop.wait(0.5):
                pass
        finally:
            token.undeclare()
            watch.undeclare()
            for q in queryables:
                q.undeclare()
            worker.release_all()
            supervisor.shutdown(grace=5.0)


class MeshError(RuntimeError):
    """The mesh cannot serve a run: too few workers, or one refused."""


class Mesh:
    """The launcher's side: the workers on the mesh at ``endpoint``, asked over a client session."""

    def __init__(self, zs: Any, endpoint: str) -> None:
        self.zs = zs
        self.endpoint = endpoint

    def workers(self) -> list[str]:
        """Names of the workers present, sorted."""
        replies = self.zs.liveliness().get(keys.hosts(), timeout=DISCOVER_S)
        return sorted(str(r.ok.key_expr).rpartition("/")[2] for r in replies if r.ok is not None)

    def take(self, wanted: int | str) -> list[Capacity]:
        """The first ``wanted`` workers by name (``"auto"``: all of them), with their capacity."""
        present = self.workers()
        if wanted == "auto":
            wanted = len(present)
        if not isinstance(wanted, int) or wanted < 1 or len(present) < wanted:
            raise MeshError(f"--hosts {wanted}: {len(present)} workers on the mesh at {self.endpoint}"
                            + (f" ({', '.join(present)})" if present else "") + "; start them with `swarm host`")
        return [self.ask(name, "capacity", None, Capacity) for name in present[:wanted]]

    def ask(self, host: str, verb: str, message: msgspec.Struct | None, answer: type = HostReply) -> Any:
        """Query worker ``host``'s ``verb`` with ``message``; its decoded answer."""
        payload = codec.encode(message) if message is not None else None
        replies = list(self.zs.get(keys.host(host, verb), payload=payload, timeout=REPLY_S))
        for reply in replies:
            if reply.ok is not None:
                decoded = codec.decode(reply.ok.payload.to_bytes(), answer)
                if isinstance(decoded, HostReply) and not decoded.ok:
                    raise MeshError(f"host {host} refused {verb}: {decoded.error}")
                return decoded
        raise MeshError(f"host {host} did not answer {verb} within {REPLY_S:.0f} s")

    @contextlib.contextmanager
    def running(self, run: str) -> Iterator[None]:
        """Hold ``swarm-runs/<run>`` on the mesh for the block: a worker releases the run's
        processes when it goes (the launcher ended, or died)."""
        token = self.zs.liveliness().declare_token(keys.run_on_mesh(run))
        try:
            yield
        finally:
            with contextlib.suppress(Exception):
                token.undeclare()


def credentials(link: Any) -> Credentials:
    """The :class:`Credentials` of a :class:`bus.access.Link` (or of a plain endpoint: none)."""
    return Credentials(getattr(link, "user", ""), getattr(link, "password", ""))
