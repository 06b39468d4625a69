"""The world's OS process: :class:`agents.world.clock.Clock` driven over a Zenoh session."""

from __future__ import annotations

import queue
import sys
import threading
import time

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.stored import Stored, resolve
from beaconswarm.agents.world.clock import STALL_S, Clock
from beaconswarm.bus import keys, lockstep


def main(connect: str, run: str, s: scn.Scenario | Stored, realtime: bool = False, stall_s: float = STALL_S) -> None:
    """Body of the world process: lockstep clock until the final tick (or SIGTERM); ``s`` the
    scenario or where the launcher stored it (:mod:`agents.scenario.stored`)."""
    s = resolve(s)
    from beaconswarm.bus import session

    stop = threading.Event()
    lockstep.install_stop_signals(stop)
    with session.client(connect) as zs:
        bus = session.Bus(zs, run, "world")
        try:
            serve(bus, s, realtime=realtime, stall_s=stall_s, stop=stop)
        finally:
            bus.close()


def serve(bus, s: scn.Scenario, *, realtime: bool = False, stall_s: float = STALL_S,
          stop: threading.Event | None = None) -> Clock:
    """Run the clock on ``bus`` until the final tick is taken (or ``stop``); returns it."""
    stop = stop or threading.Event()
    started = time.monotonic()

    def pace(tick: int) -> None:
        ahead = started + tick * s.dt - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)

    clock = Clock(s, bus, stall_s=stall_s, pace=pace if realtime else None, now=time.monotonic)
    lost: queue.SimpleQueue[str] = queue.SimpleQueue()
    bus.watch_alive(lambda process, alive: None if alive else lost.put(process))
    clock.start()
    try:
        while not clock.over and not stop.is_set():
            try:
                clock.take(*bus.inbox.get(timeout=0.05))
            except queue.Empty:
                pass
            while True:
                try:
                    clock.take(*bus.inbox.get_nowait())
                except queue.Empty:
                    break
            while True:
                try:
                    clock.vanished(lost.get_nowait())
                except queue.Empty:
                    break
            clock.poll()
    finally:
        bus.publish(keys.STATS, "world", clock.stats())
        bus.flush_to_recorder()
    if stop.is_set():
        print(f"[world] stopped at tick {clock.tick}", file=sys.stderr, flush=True)
    return clock
