"""The transport interface: what the protocol cores (:class:`bus.lockstep.AgentCore`, the world's
:class:`agents.world.clock.Clock`) need from the wire, and nothing else.

Two implementations: :class:`bus.session.Bus` (one Zenoh session per process: the real
multi-process run) and :class:`bus.inproc.Endpoint` (every process of a run inside one Python
process, for fast protocol tests and sweeps). A core that only talks through this interface
publishes the same messages on both, so the two runs of one scenario and seed record the same
digest (the determinism contract: arrival order never reaches a computation).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

import sys

import msgspec

from beaconswarm.bus import codec

T = TypeVar("T")


def decode_counted(transport: Any, payload: bytes, message_type: type[T], key: str = "?") -> T | None:
    """Typed decode for ``transport``: a malformed payload is counted on ``transport.malformed``,
    logged to stderr naming the process and key, and answered with None (the process lives on)."""
    try:
        return codec.decode(payload, message_type)
    except (codec.DecodeError, msgspec.ValidationError) as exc:
        transport.malformed += 1
        print(f"[{transport.process}] malformed message on {key}: {exc}", file=sys.stderr, flush=True)
        return None


def reject_counted(transport: Any, who: str, key: str, why: str) -> None:
    """Drop a message impossible for the protocol: counted with the malformed ones on
    ``transport.malformed`` and logged to stderr naming the process (``who``), key and reason."""
    transport.malformed += 1
    print(f"[{who}] rejected a message on {key}: {why}", file=sys.stderr, flush=True)


class Transport(Protocol):
    """One process's view of a run."""

    run: str
    process: str
    #: Inbound messages this process could not decode (counted, logged, dropped).
    malformed: int

    def key(self, kind: str, name: str | None = None) -> str:
        """``swarm/<run>/<kind>[/<name>]``."""

    def publish(self, kind: str, name: str | None, message: msgspec.Struct) -> None:
        """Publish losslessly on ``swarm/<run>/<kind>[/<name>]`` (counted per key)."""

    def publish_key(self, full: str, message: msgspec.Struct) -> None:
        """Publish losslessly on a full key of :mod:`bus.keys`."""

    def published(self) -> dict[str, int]:
        """Full key -> messages this process published (what its ``Stats`` reports)."""

    def subscribe(self, key_expr: str, sink: Callable[[str, bytes], None] | None = None) -> None:
        """Deliver samples on ``key_expr`` (``*`` one chunk, ``**`` any) to ``sink`` or the process."""

    def declare_alive(self, name: str | None = None) -> None:
        """Declare this process's liveliness token."""

    def watch_alive(self, callback: Callable[[str, bool], None], process: str | None = None) -> None:
        """``callback(process, alive)`` when a liveliness token appears or vanishes."""

    def decode(self, payload: bytes, message_type: type[T], key: str = "?") -> T | None:
        """Typed decode; a malformed payload is counted and answered with None."""

    def fetch_radio(self, wanted: Sequence[tuple[str, int]]) -> list[tuple[str, bytes]]:
        """Radio samples ``(key, payload)`` of the transmissions ``(src, seq)`` a links row names
        that the transport holds back instead of delivering to every subscriber (in-process:
        a broadcast is looked up, not copied N times); Zenoh delivers them and returns []."""

    def flush_to_recorder(self, timeout: float = 10.0) -> bool:
        """Return once everything published so far has reached the recorder."""
