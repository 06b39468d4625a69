"""One router takes more clients than zenoh's shared-memory pool would allow (~351 with SHM on)."""

import contextlib
import queue

from beaconswarm.bus import keys, session
from beaconswarm.bus.messages import Stats

#: Past the 351 sessions after which a router with shared memory on refuses every handshake.
CLIENTS = 400


def test_a_router_accepts_400_clients_and_routes_from_the_last_to_the_first():
    got: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    with session.router() as endpoint, contextlib.ExitStack() as stack:
        sessions = [stack.enter_context(session.client(endpoint)) for _ in range(CLIENTS)]
        assert len(sessions) == CLIENTS
        first = session.Bus(sessions[0], "t", "first")
        first.subscribe(keys.key("t", keys.STATS, "last"), lambda k, p: got.put((k, p)))
        last = session.Bus(sessions[-1], "t", "last")
        # The subscription reaches the router asynchronously: publish until one arrives.
        for i in range(200):
            last.publish(keys.STATS, "last", Stats(sim_ns=i, process="last", published={}))
            with contextlib.suppress(queue.Empty):
                key, payload = got.get(timeout=0.05)
                break
        else:
            raise AssertionError("no message crossed the router from client 400 to client 1")
        assert key == keys.key("t", keys.STATS, "last")
        assert first.decode(payload, Stats).process == "last"
        first.close()
        last.close()


def test_two_linked_routers_carry_messages_and_liveliness_between_their_clients():
    import multiprocessing
    import time

    got: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    seen: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()
    ctx = multiprocessing.get_context("spawn")  # the child opens its own session (no fork after zenoh.open)
    with session.router() as main:
        second = session.endpoint(session.free_port())
        child = ctx.Process(target=session.serve_router, args=(second, main, "t", "router1"))
        child.start()
        try:
            with session.client(main) as za, session.client(second) as zb:
                a, b = session.Bus(za, "t", "a"), session.Bus(zb, "t", "b")
                a.watch_alive(lambda name, up: seen.put((name, up)))
                assert seen.get(timeout=20) == ("router1", True)
                b.declare_alive()
                assert seen.get(timeout=10) == ("b", True)
                a.subscribe(keys.key("t", keys.STATS, "b"), lambda k, p: got.put(p))
                deadline = time.monotonic() + 10
                while got.empty() and time.monotonic() < deadline:
                    b.publish(keys.STATS, "b", Stats(sim_ns=0, process="b", published={}))
                    time.sleep(0.05)
                assert a.decode(got.get(timeout=1), Stats).process == "b"
                b.close()
                assert seen.get(timeout=10) == ("b", False)
                a.close()
        finally:
            child.terminate()
            child.join(10)
        assert child.exitcode == 0  # SIGTERM ends the router process cleanly


def test_a_run_spread_over_three_routers_records_the_same_digest_as_one_router(tmp_path):
    from beaconswarm.launcher import runner
    from beaconswarm.launcher.scenarios import sized
    from beaconswarm.recordings import inspect
    from beaconswarm.recordings.digest import digest

    s = sized.swarm_scenario(12, 1.0)
    results, digests = [], []
    for n in (1, 3):
        out = tmp_path / f"routers{n}.mcap"
        results.append(runner.execute(s, out, routers=n))
        digests.append(digest(out))
        control = inspect.summarize(out)["control_plane"]
        assert control["published"] == control["recorded"] > 0  # lossless across router hops
    assert [r.routers for r in results] == [1, 3]
    assert [r.stopped for r in results] == ["completed", "completed"] and not any(r.failures for r in results)
    assert {"router1", "router2"} <= set(results[1].pids) and "router1" not in results[0].pids
    assert digests[0] == digests[1]
