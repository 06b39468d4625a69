"""Zenoh sessions on loopback: a real router, clients in real processes, liveliness, counting."""

import os
import queue
import signal
import subprocess
import sys

from beaconswarm.bus import keys, session
from beaconswarm.bus.messages import Stats


PUBLISHER = """
import sys
from beaconswarm.bus import keys, session
from beaconswarm.bus.messages import Stats
with session.client(sys.argv[1]) as zs:
    bus = session.Bus(zs, "t", "pub")
    for i in range(int(sys.argv[2])):
        bus.publish(keys.STATS, "pub", Stats(sim_ns=i, process="pub", published={}))
    bus.close()
"""

SLEEPER = """
import sys, time
from beaconswarm.bus import session
with session.client(sys.argv[1]) as zs:
    bus = session.Bus(zs, "t", "sleeper")
    bus.declare_alive()
    time.sleep(60)
"""


def child(code: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code, *args])


def test_every_message_of_a_child_arrives_in_order_and_is_counted():
    n = 5000
    with session.router() as endpoint, session.client(endpoint) as zs:
        bus = session.Bus(zs, "t", "test")
        bus.subscribe(keys.wildcard("t", keys.STATS))
        publisher = child(PUBLISHER, endpoint, str(n))
        assert publisher.wait(30) == 0
        got = []
        while len(got) < n:
            key, payload = bus.inbox.get(timeout=10)
            got.append(bus.decode(payload, Stats, key).sim_ns)
        assert got == list(range(n))
        bus.close()


def test_liveliness_reports_a_killed_process():
    events: queue.SimpleQueue = queue.SimpleQueue()
    with session.router() as endpoint, session.client(endpoint) as zs:
        bus = session.Bus(zs, "t", "test")
        bus.watch_alive(lambda name, up: events.put((name, up)))
        sleeper = child(SLEEPER, endpoint)
        try:
            assert events.get(timeout=20) == ("sleeper", True)
            os.kill(sleeper.pid, signal.SIGKILL)
            assert events.get(timeout=10) == ("sleeper", False)
        finally:
            sleeper.kill()
            sleeper.wait(5)
        bus.close()


def test_malformed_payloads_are_counted_not_raised():
    with session.router() as endpoint, session.client(endpoint) as zs:
        bus = session.Bus(zs, "t", "test")
        assert bus.decode(b"{broken", Stats, "k") is None
        assert bus.decode(b'{"sim_ns": 1}', Stats, "k") is None
        assert bus.malformed == 2
        message = Stats(sim_ns=1, process="p", published={})
        bus.publish(keys.STATS, "p", message)
        bus.publish(keys.STATS, "p", message)
        assert bus.published() == {keys.key("t", keys.STATS, "p"): 2}
        bus.close()


def test_free_ports_and_endpoints_are_loopback():
    port = session.free_port()
    assert session.endpoint(port) == f"tcp/127.0.0.1:{port}"
