"""Fixtures of the world's tests: a transport that keeps what the world's clock publishes."""

from __future__ import annotations

import pytest

from beaconswarm.bus.codec import decode


class KeepingTransport:
    """Keeps every ``(kind, name, message)`` published; decodes like the real transports
    (an undecodable payload is counted on ``malformed`` and answered with None)."""

    run = "test"

    def __init__(self) -> None:
        self.published: list[tuple[str, str | None, object]] = []
        self.malformed = 0

    def publish(self, kind, name, message):
        self.published.append((kind, name, message))

    def subscribe(self, *args, **kwargs):
        pass

    def declare_alive(self, *args, **kwargs):
        pass

    def decode(self, payload, message_type, key="?"):
        try:
            return decode(payload, message_type)
        except Exception:
            self.malformed += 1
            return None


@pytest.fixture
def transport() -> KeepingTransport:
    return KeepingTransport()
