"""Synthetic publisher processes on a loopback router, for the recorder benchmark and tests.

The publishers follow the runtime protocol (contract 3): ``hello/<name>`` first, then messages
carrying ``sim_ns`` on ``radio/<name>`` and ``state/<name>``, then ``stats/<name>`` with every
key's published count. Processes start with multiprocessing *forkserver*: a Zenoh session never
survives a fork, so each child opens its own.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from typing import Any

from beaconswarm.bus import keys, messages, session as bus_session
from beaconswarm.bus.codec import encode


def context() -> mp.context.BaseContext:
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["zenoh", "msgspec", "mcap.writer", "beaconswarm.recordings.recorder"])
    return ctx


def wait_alive(session: Any, key: str, timeout: float = 20.0) -> None:
    """Block until a liveliness token ``key`` exists (e.g. ``alive/recorder``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        replies = list(session.liveliness().get(key, timeout=1.0))
        if any(r.ok is not None for r in replies):
            return
        time.sleep(0.05)
    raise TimeoutError(f"no liveliness token {key} after {timeout} s")


def publish_stop(session: Any, run: str) -> None:
    import zenoh

    session.put(keys.key(run, keys.CONTROL, "stop"), encode(messages.Control(sim_ns=0, verb="stop")),
                congestion_control=zenoh.CongestionControl.BLOCK)


def publisher(connect: str, run: str, name: str, count: int, seconds: float, go: Any, malformed: int = 0) -> None:
    """Process body: publish ``count`` messages (or as many as fit in ``seconds`` if ``count`` is 0).

    Alternates ``radio/<name>`` and ``state/<name>``; ``malformed`` extra payloads that are not
    JSON go on ``radio/<name>`` too. Waits for the ``go`` event before the first message.
    """
    import zenoh

    session = zenoh.open(bus_session.config(mode="client", connect=connect))
    published: dict[str, int] = {}
    try:
        block = zenoh.CongestionControl.BLOCK
        reliable = zenoh.Reliability.RELIABLE

        def declare(kind: str) -> tuple[str, Any]:
            k = keys.key(run, kind, name)
            published[k] = 0
            return k, session.declare_publisher(k, congestion_control=block, reliability=reliable)

        hello_key, hello = declare(keys.HELLO)
        radio_key, radio = declare(keys.RADIO)
        state_key, state = declare(keys.STATE)
        stats_key, stats = declare(keys.STATS)
        go.wait()
        hello.put(encode(messages.Hello(sim_ns=0, id=name, kind="beacon", pid=os.getpid())))
        published[hello_key] += 1
        deadline = time.monotonic() + seconds
        i = 0
        while (i < count) if count else (i % 256 or time.monotonic() < deadline):
            tick = i // 2
            sim_ns = tick * 100_000_000
            if i % 2 == 0:
                body = messages.PositionReply(position=(i + 0.25, -1.5), variance=0.01)
                radio.put(encode(messages.Radio(sim_ns=sim_ns, src=name, seq=tick, tick=tick, dst="*", body=body)))
            else:
                state.put(encode(messages.State(sim_ns=sim_ns, tick=tick, id=name, kind="beacon",
                                                pose=[i + 0.5, 2.0], covariance=[[0.01, 0.0], [0.0, 0.01]])))
            i += 1
        published[radio_key] += (i + 1) // 2
        published[state_key] += i // 2
        for _ in range(malformed):
            radio.put(b"\xff not json {")
            published[radio_key] += 1
        published[stats_key] += 1
        stats.put(encode(messages.Stats(sim_ns=(i // 2) * 100_000_000, process=name, published=published)))
        time.sleep(0.2)  # let the last samples leave before the session closes
    finally:
        session.close()
