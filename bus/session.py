"""Zenoh sessions for a run: a loopback router, client sessions, control-plane publishers.

Open a session only inside the process that uses it (a fork after ``zenoh.open`` hangs the
child). Multicast scouting is off and every endpoint is an explicit ``tcp/127.0.0.1:PORT``, so
a run never finds, or is found by, anything else on the machine.
"""

from __future__ import annotations

import contextlib
import json
import queue
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence

import msgspec
import zenoh

from beaconswarm.bus import codec, keys
from beaconswarm.bus.access import Link, dictionary_file, endpoint_of
from beaconswarm.bus.tls import Identity, zenoh_settings
from beaconswarm.bus.transport import T, decode_counted

#: Wall ms a client keeps trying to reach its router (it may still be coming up).
CONNECT_TIMEOUT_MS = 30000
#: Liveliness lease (ms): a hung process's token disappears after about this long. A killed one's
#: goes at once (its TCP link closes); a shorter lease made CPU-starved processes look dead
#: while hundreds of agents started on 2 cores.
LEASE_MS = 10000


def free_port(address: str = "127.0.0.1") -> int:
    """A TCP port on ``address`` that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((address, 0))
        return sock.getsockname()[1]


def endpoint(port: int) -> str:
    """``tcp/127.0.0.1:<port>``."""
    return f"tcp/127.0.0.1:{port}"


def config(*, mode: str, listen: str | Sequence[str] | None = None, connect: str | Link | None = None,
           access: dict | None = None, also_connect: Sequence[str] = (), tls: Identity | None = None) -> zenoh.Config:
    """A Zenoh config: ``mode`` ``"router"`` or ``"client"``, scouting off, explicit endpoints
    (``listen``: one or several; ``also_connect``: more endpoints to connect to, as the same user).
    ``tls``: the certificate its ``tls/`` links present and require (:mod:`bus.tls`).

    ``connect`` as a :class:`bus.access.Link` also authenticates as its user; ``access`` (a
    router's: :meth:`bus.access.Access.router_settings` with its ``dictionary`` already a file
    path) makes the router require authentication and enforce the run's ACL.
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    # Shared memory off: with it on (the default), a router accepts only ~351 clients. Each
    # client's session takes a counter from the router's fixed SHM metadata pool; once it is
    # empty the router drops every further handshake ("No available SHM counters", logged at
    # DEBUG only) and the client times out on connect. Measured here: 351 sessions, from one or
    # from several processes, then none; with SHM off 1040 from 4 processes (router RSS 66 MB).
    # Either side turning it off suffices, so clients also get past an external SHM router.
    # Without it, payloads over 3 KiB go through the loopback TCP link like the rest (300-agent
    # bench: RTF 0.95 against ~1.05 before, within the noise of other load), and no killed
    # process leaves /dev/shm/*.zenoh files behind.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps([listen] if isinstance(listen, str) else list(listen)))
    else:
        conf.insert_json5("listen/endpoints", "[]")
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps([endpoint_of(connect), *also_connect]))
        # Keep trying while the router comes up instead of failing at once.
        conf.insert_json5("connect/timeout_ms", str(CONNECT_TIMEOUT_MS))
        if isinstance(connect, Link) and connect.user:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(connect.user))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(connect.password))
    if access is not None:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(access["dictionary"]))
        conf.insert_json5("access_control", json.dumps(access["acl"]))
        if access.get("zid"):
            conf.insert_json5("id", json.dumps(access["zid"]))
    if tls is not None:
        for name, value in zenoh_settings(tls).items():
            conf.insert_json5(f"transport/link/tls/{name}", json.dumps(value))
    if mode == "router":
        # A run may start hundreds of clients in a burst.
        conf.insert_json5("transport/unicast/accept_pending", "1000")
        conf.insert_json5("transport/unicast/max_sessions", "10000")
    return conf


def open_router(listen: str | Sequence[str], connect: str | Link | None = None, access: dict | None = None,
                also_connect: Sequence[str] = (), tls: Identity | None = None) -> zenoh.Session:
    """Open a router session listening on ``listen``, linked to ``connect`` and ``also_connect``;
    with ``access`` (a run's :meth:`bus.access.Access.router_settings`) it authenticates every
    client and enforces the ACL. The dictionary is on disk only while the router opens.
    ``tls``: its certificate for ``tls/`` links (:func:`config`)."""
    if access is None:
        return zenoh.open(config(mode="router", listen=listen, connect=connect, also_connect=also_connect, tls=tls))
    with dictionary_file(access["dictionary"]) as path:
        return zenoh.open(config(mode="router", listen=listen, connect=connect, access={**access, "dictionary": path},
                                 also_connect=also_connect, tls=tls))


@contextlib.contextmanager
def router(port: int | None = None, connect: str | Link | None = None, access: dict | None = None,
           also: Sequence[str] = (), tls: Identity | None = None) -> Iterator[str]:
    """Run a Zenoh router on 127.0.0.1 for the duration of the block; yields its endpoint.

    ``connect``: another router's endpoint to link to (Zenoh then routes between the two);
    ``access``, ``tls``: see :func:`open_router`; ``also``: more endpoints to listen on (an
    address other hosts reach, :mod:`launcher.netns`).
    """
    where = endpoint(port if port is not None else free_port())
    session = open_router([where, *also], connect, access, tls=tls)
    try:
        yield where
    finally:
        session.close()


def serve_router(listen: str | Sequence[str], connect: str | Link, run: str, process: str, access: dict | None = None,
                 also_connect: Sequence[str] = (), tls: Identity | None = None) -> None:
    """Body of a router process: listen on ``listen``, link to the router at ``connect`` (and
    ``also_connect``; over TLS with ``tls``), declare ``swarm/<run>/alive/<process>`` once linked
    (the launcher waits for it), run until SIGTERM."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # Not the main router: it takes its own id of the run's (the routers linked to it know it by that).
    session = open_router(listen, connect, None if access is None else {**access, "zid": access.get("zids", {}).get(process)},
                          also_connect, tls)
    try:
        token = session.liveliness().declare_token(keys.key(run, keys.ALIVE, process))
        while not stop.wait(0.5):
            pass
        with contextlib.suppress(Exception):
            token.undeclare()
    finally:
        session.close()


@contextlib.contextmanager
def client(connect: str | Link) -> Iterator[zenoh.Session]:
    """A client session connected to the router at ``connect``; closed at the end of the block."""
    session = zenoh.open(config(mode="client", connect=connect))
    try:
        yield session
    finally:
        session.close()


#: Wall seconds a new publisher waits to learn of a matching subscriber before its first put.
MATCHING_S = 5.0


def _await_matching(publisher: zenoh.Publisher) -> None:
    """Wait until ``publisher`` knows a matching subscriber (every key has one: the recorder's).

    A client's publisher filters on the writer side: until the router has answered its interest
    with the matching subscribers, a put is dropped. The first put right after the declaration
    raced that answer and was lost (seen once in ~50 deployment runs: a unicast that no one,
    not even the recorder, got — its receiver then waited for it until declared stalled).
    The wall clock only bounds the wait; nothing computed depends on it.
    """
    deadline = time.monotonic() + MATCHING_S
    while not publisher.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.0005)


class Bus:
    """One process's view of a run over Zenoh (a :class:`bus.transport.Transport`): counted,
    lossless publishers and queue-feeding subscribers.

    Every ``publish`` is counted per full key (:meth:`published` is what ``Stats`` reports).
    Subscriber callbacks only decode-free enqueue ``(key, payload bytes)``; the process's own
    thread decodes with a typed decoder and counts what it cannot decode (:meth:`decode`).
    """

    def __init__(self, session: zenoh.Session, run: str, process: str) -> None:
        self.session = session
        self.run = run
        self.process = process
        self.inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._counts: dict[str, int] = {}
        self._subscribers: list[zenoh.Subscriber] = []
        self._tokens: list[zenoh.LivelinessToken] = []
        self.malformed = 0

    def key(self, kind: str, name: str | None = None) -> str:
        return keys.key(self.run, kind, name)

    def publish(self, kind: str, name: str | None, message: msgspec.Struct) -> None:
        """Publish ``message`` on ``swarm/<run>/<kind>[/<name>]`` (reliable, congestion BLOCK)."""
        self.publish_key(self.key(kind, name), message)

    def publish_key(self, full: str, message: msgspec.Struct) -> None:
        """Publish ``message`` on the full key ``full`` (one of :mod:`bus.keys`'s)."""
        publisher = self._publishers.get(full)
        if publisher is None:
            publisher = self.session.declare_publisher(
                full,
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
            )
            self._publishers[full] = publisher
            _await_matching(publisher)
        publisher.put(codec.encode(message))
        self._counts[full] = self._counts.get(full, 0) + 1

    def published(self) -> dict[str, int]:
        """Full key -> number of messages this process published."""
        return dict(self._counts)

    def subscribe(self, key_expr: str, sink: Callable[[str, bytes], None] | None = None) -> None:
        """Subscribe ``key_expr``; each sample goes to ``sink(key, payload)`` (default: the inbox)."""
        put = sink if sink is not None else (lambda k, p: self.inbox.put((k, p)))

        def callback(sample: zenoh.Sample) -> None:
            put(str(sample.key_expr), sample.payload.to_bytes())

        self._subscribers.append(self.session.declare_subscriber(key_expr, callback))

    def declare_alive(self, name: str | None = None) -> None:
        """Declare the liveliness token ``swarm/<run>/alive/<name>`` (default: this process)."""
        token = self.session.liveliness().declare_token(self.key(keys.ALIVE, name or self.process))
        self._tokens.append(token)

    def watch_alive(self, callback: Callable[[str, bool], None], process: str | None = None) -> None:
        """Call ``callback(process, alive)`` when an ``alive/<process>`` token (any process, or only
        ``process``) appears or vanishes; tokens already present are reported too."""

        def on_sample(sample: zenoh.Sample) -> None:
            _, _, name = keys.split(str(sample.key_expr))
            callback(name or "", sample.kind == zenoh.SampleKind.PUT)

        self._subscribers.append(
            self.session.liveliness().declare_subscriber(
                keys.wildcard(self.run, keys.ALIVE) if process is None else self.key(keys.ALIVE, process),
                on_sample,
                history=True,
            )
        )

    def fetch_radio(self, wanted) -> list[tuple[str, bytes]]:
        """Nothing held back: over Zenoh every radio sample reaches its subscribers (see
        :meth:`bus.transport.Transport.fetch_radio`)."""
        return []

    def flush_to_recorder(self, timeout: float = 10.0) -> bool:
        """Return once everything this process published before has reached the recorder.

        A query to the recorder's ``ack`` queryable travels the same links as the earlier
        samples, behind them, so its reply proves they arrived. Needed before a process exits:
        a sample still queued when the session closes can be lost (seen with 1000 agents
        leaving at once: ~200 ``stats`` never recorded). False if no recorder answered.
        """
        replies = self.session.get(self.key(keys.ACK, "recorder"), timeout=timeout)
        return any(True for _ in replies)

    def decode(self, payload: bytes, message_type: type[T], key: str = "?") -> T | None:
        """Typed decode; a malformed payload is counted, logged to stderr and answered with ``None``."""
        return decode_counted(self, payload, message_type, key)

    def close(self) -> None:
        """Undeclare tokens, subscribers and publishers (the session itself is closed by its owner)."""
        for token in self._tokens:
            with contextlib.suppress(Exception):
                token.undeclare()
        for subscriber in self._subscribers:
            with contextlib.suppress(Exception):
                subscriber.undeclare()
        for publisher in self._publishers.values():
            with contextlib.suppress(Exception):
                publisher.undeclare()
        self._tokens.clear()
        self._subscribers.clear()
        self._publishers.clear()
