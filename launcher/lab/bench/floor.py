"""``swarm bench floor --agents N [--active A]``: the transport's floor, N null agent processes in
lockstep on one router, A of them answering each tick.

Every null agent is its own process, started like a real one (the run's forkserver,
:class:`launcher.supervisor.Supervisor`), with a client session on one loopback router. An active
one subscribes to ``swarm/<run>/clock`` and answers each tick with one ``done/<agent>`` the size of
a robot's real ``Done``, from the Zenoh callback itself: no decode, no step, no thread hop (with
``hop``: handed to the main thread first, as :func:`bus.lockstep.run_agent` does). An idle one
only holds its session, as a beacon with nothing to send or hear does in most ticks. The driver
(the launcher's stand-in, holding the router as the launcher does) announces tick k+1 once it has
every answer to tick k; a counting subscriber on ``swarm/<run>/**`` in a process of its own
stands in for the recorder. That is one message in and one out per active agent and tick, the
least any lockstep protocol on this transport pays, so the ticks per second measured here, times
dt, bound the real-time factor of any swarm of N processes with A busy in each tick on this
machine, whatever its agents compute. The time until every token is up bounds its start-up the
same way.
"""

from __future__ import annotations

import argparse
import os
import queue
import threading
import time
from typing import Any

from beaconswarm.bus import keys, session as bus_session
from beaconswarm.launcher.usage import cpu_s

#: Bytes of one answer: a robot's ``Done`` with its estimate, as encoded in the 300-agent bench.
DONE_BYTES = 160

#: The runtime's step, for the real-time factor of a tick rate.
DT_S = 0.1


def null_agent(connect: str, run: str, agent: str, hop: bool, active: bool = True) -> None:
    """Process body: answer every ``clock`` sample with ``done/<agent>`` until the clock says
    ``stop``; an idle one (not ``active``) only holds its session until ``control/stop``."""
    import zenoh

    pad = bytes(DONE_BYTES - 8)
    stop = threading.Event()
    inbox: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    with zenoh.open(bus_session.config(mode="client", connect=connect)) as session:
        done = session.declare_publisher(keys.key(run, keys.DONE, agent), congestion_control=zenoh.CongestionControl.BLOCK)

        def on_clock(sample: Any) -> None:
            tick = sample.payload.to_bytes()
            if hop:
                inbox.put(tick)
            elif tick == b"stop":
                stop.set()
            else:
                done.put(tick + pad)

        if active:
            session.declare_subscriber(keys.key(run, keys.CLOCK), on_clock)
        else:
            session.declare_subscriber(keys.key(run, keys.CONTROL, "stop"), lambda _sample: stop.set())
            hop = False
        session.liveliness().declare_token(keys.key(run, keys.ALIVE, agent))
        while not stop.is_set():
            if not hop:
                stop.wait(1.0)
                continue
            tick = inbox.get()
            if tick == b"stop":
                break
            done.put(tick + pad)


def counting_sink(connect: str, run: str, out: Any) -> None:
    """Process body: count every sample on ``swarm/<run>/**`` (the recorder's stand-in) until ``stop``."""
    import zenoh

    count = [0]
    stop = threading.Event()
    clock = keys.key(run, keys.CLOCK)

    def on_sample(sample: Any) -> None:
        count[0] += 1
        if str(sample.key_expr) == clock and sample.payload.to_bytes() == b"stop":  # the driver's last message
            stop.set()

    with zenoh.open(bus_session.config(mode="client", connect=connect)) as session:
        session.declare_subscriber(keys.wildcard(run), on_sample)
        session.liveliness().declare_token(keys.key(run, keys.ALIVE, "sink"))
        stop.wait()
        out.put(count[0])


def _cpu_by_role(supervisor: Any) -> dict[str, float]:
    """CPU seconds so far of the driver (with the router), the sink and all null agents together."""
    agents = sum(cpu_s(p.pid) for name, p in supervisor.processes.items() if name != "sink")
    return {"driver_and_router": cpu_s(os.getpid()), "sink": cpu_s(supervisor.processes["sink"].pid), "agents": agents}


def _lockstep(agents: int, ticks: int, hop: bool, active: int | None = None) -> dict[str, Any]:
    """One run of ``agents`` null agent processes, the first ``active`` of them (default: all)
    answering, for ``ticks`` ticks; start-up, tick rate, CPU, messages counted."""
    active = agents if active is None else active
    import zenoh

    from beaconswarm.launcher.supervisor import Supervisor

    run = f"floor{agents}{'h' if hop else ''}-{os.getpid()}"
    supervisor = Supervisor()
    result: dict[str, Any] = {"agents": agents, "active": active, "hop": hop, "ticks": ticks}
    alive: set[str] = set()
    answered = [0]
    all_up, all_done = threading.Event(), threading.Event()

    def on_alive(sample: Any) -> None:
        alive.add(str(sample.key_expr))
        if len(alive) == agents + 1:
            all_up.set()

    def on_done(_sample: Any) -> None:
        answered[0] += 1
        if answered[0] == active:
            all_done.set()

    with bus_session.router() as where, bus_session.client(where) as session:
        session.liveliness().declare_subscriber(keys.wildcard(run, keys.ALIVE), on_alive)
        session.declare_subscriber(keys.wildcard(run, keys.DONE), on_done)
        clock = session.declare_publisher(keys.key(run, keys.CLOCK), congestion_control=zenoh.CongestionControl.BLOCK)
        out = supervisor.ctx.Queue()
        try:
            start = time.perf_counter()
            supervisor.start("sink", "beaconswarm.launcher.lab.bench.floor.counting_sink", connect=where, run=run, out=out)
            for i in range(agents):
                supervisor.start(f"n{i}", "beaconswarm.launcher.lab.bench.floor.null_agent", connect=where, run=run, agent=f"n{i}", hop=hop,
                                 active=i < active)
            if not all_up.wait(60 + agents * 0.2):
                raise TimeoutError(f"{len(alive)} of {agents + 1} floor processes up")
            result["alive_s"] = time.perf_counter() - start
            while not clock.matching_status.matching:
                time.sleep(0.01)
            time.sleep(1.0 + agents * 0.003)  # every agent's subscription known to the router before tick 0
            cpu_before = _cpu_by_role(supervisor)
            start = time.perf_counter()
            for tick in range(ticks):
                answered[0] = 0
                all_done.clear()
                clock.put(tick.to_bytes(8, "little"))
                if not all_done.wait(30.0):
                    raise TimeoutError(f"tick {tick}: {answered[0]} of {active} answers")
            wall = time.perf_counter() - start
            cpu = {role: spent - cpu_before[role] for role, spent in _cpu_by_role(supervisor).items()}
            session.put(keys.key(run, keys.CONTROL, "stop"), b"stop")
            clock.put(b"stop")
            result["sink_messages"] = out.get(timeout=30.0)
        finally:
            supervisor.shutdown(grace=5.0)
    result.update(wall_s=wall, ticks_per_s=ticks / wall, rtf=ticks / wall * DT_S,
                  published=ticks * (active + 1) + 2, us_per_agent_tick=wall / ticks / active * 1e6,
                  cpu_us_per_agent_tick={role: spent / ticks / active * 1e6 for role, spent in cpu.items()})
    return result


def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm bench floor``'s options (``run``'s keywords)."""
    from beaconswarm.launcher.commands.arguments import positive_int

    parser.add_argument("--agents", type=positive_int, default=1000, help="number of agents (default: 1000)")
    parser.add_argument("--active", type=positive_int, default=None,
                        help="agents that answer each tick, the others only hold a session (default: all)")


def run(quick: bool = False, agents: int = 1000, active: int | None = None, ticks: int | None = None) -> dict[str, Any]:
    """The floor at ``agents`` null agent processes of which ``active`` answer each tick (default:
    all), answering in the callback and after a thread hop."""
    if quick:
        agents = min(agents, 12)
    active = agents if active is None else min(active, agents)
    ticks = ticks or (20 if quick else 100)
    return {"agents": agents, "active": active, "dt": DT_S,
            "callback": _lockstep(agents, ticks, hop=False, active=active),
            "hop": _lockstep(agents, ticks, hop=True, active=active)}


def format_table(result: dict[str, Any]) -> str:
    """The two floors side by side, with the issue's target."""
    rows = [("null agent processes, answering each tick (dt = 0.1 s)", f"{result['agents']}, {result['active']}")]
    for name, label in (("callback", "answering in the Zenoh callback"), ("hop", "answering from the main thread")):
        r = result[name]
        rows.append((f"{label}: real-time factor", f"{r['rtf']:.2f}   ({r['ticks_per_s']:.1f} ticks/s, "
                                                     f"{r['us_per_agent_tick']:.0f} us wall per answering agent-tick)"))
        rows.append((f"{label}: all alive (s)", f"{r['alive_s']:.1f}"))
        rows.append((f"{label}: CPU us per answering agent-tick", ", ".join(f"{role} {us:.0f}" for role, us in r["cpu_us_per_agent_tick"].items())))
        rows.append((f"{label}: sink counted / published", f"{r['sink_messages']} / {r['published']}"))
    rows.append(("ratio hop / callback", f"{result['hop']['rtf'] / result['callback']['rtf']:.2f}"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
