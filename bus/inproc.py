"""The in-process transport: every process of a run inside one Python process.

A :class:`Hub` stands in for the Zenoh router: each process gets an :class:`Endpoint` (the
:class:`bus.transport.Transport` surface of :class:`bus.session.Bus`); a publish encodes the
message exactly as over Zenoh, hands the bytes to the hub's recorder, and queues them for every
endpoint whose subscription matches the key. :meth:`Hub.deliver` delivers the queue in FIFO order,
one sample at a time, to the endpoint's owner (``take(key, payload)``, then ``poll()``), until it
is empty. Everything is single-threaded and clock-free.

Radio samples are held in the hub instead of being copied to every subscriber of ``radio/*``:
a receiver fetches the transmissions its ``links`` row names (:meth:`Endpoint.fetch_radio`).
That is the only difference from Zenoh's delivery, and it is invisible to the protocol: an
agent decides exactly the messages its row names, whichever way they reach it.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

import msgspec

from beaconswarm.bus import codec, keys
from beaconswarm.bus.transport import decode_counted

T = TypeVar("T")


class Owner(Protocol):
    """What the hub drives: a protocol core."""

    def take(self, key: str, payload: bytes) -> None: ...

    def poll(self) -> Any: ...


class _Node:
    """One level of the subscription trie (chunk -> node; ``*`` is a chunk too)."""

    __slots__ = ("children", "sinks")

    def __init__(self) -> None:
        self.children: dict[str, _Node] = {}
        self.sinks: list[tuple[Owner | None, Callable[[str, bytes], None]]] = []


class _Tick(msgspec.Struct):
    tick: int = 0


_tick = msgspec.json.Decoder(_Tick)


class Hub:
    """The router of an in-process run. ``record(key, payload)`` sees every publish, in order."""

    def __init__(self, run: str, record: Callable[[str, bytes], None] | None = None) -> None:
        self.run = run
        self.record = record
        self._root = _Node()
        self._queue: collections.deque[tuple[Owner | None, Callable[[str, bytes], None], str, bytes]] = collections.deque()
        self._radio_prefix = keys.key(run, keys.RADIO) + "/"
        self._clock_key = keys.key(run, keys.CLOCK)
        # (src, seq) -> (tick sent, key, payload); kept for two ticks (decided at the next one).
        self._radio: dict[tuple[str, int], tuple[int, str, bytes]] = {}
        self._tick = 0
        self.delivered = 0

    def endpoint(self, process: str, owner: Owner | None = None) -> Endpoint:
        """A new endpoint named ``process``; samples for it go to ``owner`` (settable later)."""
        return Endpoint(self, process, owner)

    # ------------------------------------------------------------------ routing

    def subscribe(self, key_expr: str, sink: Callable[[str, bytes], None], owner: Owner | None) -> None:
        """Route samples matching ``key_expr`` (chunks, ``*`` = any one chunk) to ``sink``."""
        if key_expr.startswith(self._radio_prefix):
            return  # radio is fetched by the rows that name it (module docstring)
        if "**" in key_expr.split("/"):
            raise ValueError(f"{key_expr!r}: the in-process hub matches '*' chunks only")
        node = self._root
        for chunk in key_expr.split("/"):
            node = node.children.setdefault(chunk, _Node())
        node.sinks.append((owner, sink))

    def detach(self, owner: Owner) -> None:
        """Route nothing more to ``owner`` (an agent killed, or crashed): its subscriptions and
        its queued samples go."""
        nodes = [self._root]
        while nodes:
            node = nodes.pop()
            node.sinks = [entry for entry in node.sinks if entry[0] is not owner]
            nodes.extend(node.children.values())
        self._queue = collections.deque(item for item in self._queue if item[0] is not owner)

    def _match(self, node: _Node, chunks: list[str], i: int, out: list) -> None:
        if i == len(chunks):
            out.extend(node.sinks)
            return
        for name in (chunks[i], "*"):
            child = node.children.get(name)
            if child is not None:
                self._match(child, chunks, i + 1, out)

    def publish(self, key: str, payload: bytes) -> None:
        if self.record is not None:
            self.record(key, payload)
        if key.startswith(self._radio_prefix):
            message = codec.decode(payload, _RadioId)
            self._radio[(message.src, message.seq)] = (message.tick, key, payload)
            return
        if key == self._clock_key:
            self._tick = _tick.decode(payload).tick
            if self._radio:
                # Sent at tick k, decided at k + 1: nothing older than the previous tick is wanted.
                self._radio = {k: v for k, v in self._radio.items() if v[0] >= self._tick - 1}
        found: list = []
        self._match(self._root, key.split("/"), 0, found)
        for owner, sink in found:
            self._queue.append((owner, sink, key, payload))

    def fetch_radio(self, wanted: Sequence[tuple[str, int]]) -> list[tuple[str, bytes]]:
        out = []
        for src, seq in wanted:
            held = self._radio.get((src, seq))
            if held is not None:
                out.append((held[1], held[2]))
        return out

    def deliver(self, until: Callable[[], bool] | None = None) -> int:
        """Deliver queued samples (FIFO) until the queue is empty or ``until()``; returns how many."""
        n = 0
        queue = self._queue
        while queue:
            owner, sink, key, payload = queue.popleft()
            sink(key, payload)
            if owner is not None:
                owner.poll()
            n += 1
            if until is not None and until():
                break
        self.delivered += n
        return n


class _RadioId(msgspec.Struct):
    src: str
    seq: int
    tick: int


class Endpoint:
    """One process's view of an in-process run: the :class:`bus.transport.Transport` surface."""

    def __init__(self, hub: Hub, process: str, owner: Owner | None = None) -> None:
        self.hub = hub
        self.run = hub.run
        self.process = process
        self.owner = owner
        self.malformed = 0
        self._counts: dict[str, int] = {}

    def key(self, kind: str, name: str | None = None) -> str:
        return keys.key(self.run, kind, name)

    def publish(self, kind: str, name: str | None, message: msgspec.Struct) -> None:
        self.publish_key(self.key(kind, name), message)

    def publish_key(self, full: str, message: msgspec.Struct) -> None:
        self._counts[full] = self._counts.get(full, 0) + 1
        self.hub.publish(full, codec.encode(message))

    def published(self) -> dict[str, int]:
        return dict(self._counts)

    def subscribe(self, key_expr: str, sink: Callable[[str, bytes], None] | None = None) -> None:
        if sink is None:
            if self.owner is None:
                raise ValueError(f"endpoint {self.process!r} has no owner to deliver {key_expr!r} to")
            sink = self.owner.take
            self.hub.subscribe(key_expr, sink, self.owner)
        else:
            self.hub.subscribe(key_expr, sink, None)

    def declare_alive(self, name: str | None = None) -> None:
        """Nothing to declare: no process of an in-process run can vanish on its own."""

    def watch_alive(self, callback: Callable[[str, bool], None], process: str | None = None) -> None:
        """Nothing to watch (see :meth:`declare_alive`)."""

    def decode(self, payload: bytes, message_type: type[T], key: str = "?") -> T | None:
        """Typed decode; a malformed payload is counted, logged to stderr and answered with ``None``."""
        return decode_counted(self, payload, message_type, key)

    def fetch_radio(self, wanted: Sequence[tuple[str, int]]) -> list[tuple[str, bytes]]:
        return self.hub.fetch_radio(wanted)

    def flush_to_recorder(self, timeout: float = 10.0) -> bool:
        return True  # the hub hands every publish to the recorder synchronously

    def close(self) -> None:
        pass
