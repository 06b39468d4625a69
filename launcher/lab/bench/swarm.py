"""``swarm bench swarm --agents N``: start-up, memory, tick rate and recorder throughput of a swarm.

One run of N agents (two thirds beacons on a jittered grid, one third robots circling on the
thesis's trajectory, localization active) on a square mission sized so each robot sees a few
beacons and hears its neighbours. Measured in that run: wall time until every agent's liveliness
token is up, per-process memory (PSS from ``/proc/<pid>/smaps_rollup``, sampled once all are up), ticks
per second and real-time factor at dt = 0.1 s. Beside it, in the same invocation, the recorder's
message rate against a bare Zenoh subscriber (``launcher.lab.bench._recorder.recorder_throughput``).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from beaconswarm.agents import scenario as scn
from beaconswarm.launcher.progress import run_progress
from beaconswarm.launcher.usage import cpu_s, pss_kib

from beaconswarm.launcher.scenarios.sized import RANGE_M, swarm_scenario


def _sample_memory(result: dict[str, Any], pids: dict[str, int], agent_ids: set[str]) -> None:
    samples = {name: pss_kib(pid) for name, pid in pids.items()}
    agents = [v for name, v in samples.items() if v is not None and name in agent_ids]
    routers = [v for name, v in samples.items() if v is not None and name.startswith("router")]
    if routers:  # the launcher's own router lives in the launcher process, not counted here
        result["pss_router_mib_mean"] = float(np.mean(routers)) / 1024
    if agents:
        result["pss_agent_mib_mean"] = float(np.mean(agents)) / 1024
        result["pss_agent_mib_max"] = float(np.max(agents)) / 1024
        result["pss_total_mib"] = float(sum(v for v in samples.values() if v is not None)) / 1024


class SteadyWindow:
    """The CPU of every process of a run, by role, over its second half (the start's transient,
    when every agent declares its first radio pairs, left out), and the real-time factor there.

    Fed the run's processes (``started``) and its ticks (``tick``): when the launcher hears tick
    ``k`` announced, ticks ``< k`` are done, so the window from the announcement of tick ``a`` to
    that of the last tick ``b`` holds ``b - a`` ticks of work.
    """

    def __init__(self, s: scn.Scenario) -> None:
        self.dt = s.dt
        self.robots = set(scn.agent_ids(s, "robot"))
        self.beacons = set(scn.agent_ids(s, "beacon"))
        self.pids: dict[str, int] = {}
        self.marks: list[tuple[int, float, dict[str, float]]] = []

    def role(self, name: str) -> str:
        if name in self.robots:
            return "robots"
        if name in self.beacons:
            return "beacons"
        return "routers" if name.startswith("router") else name

    def cpu(self) -> dict[str, float]:
        """CPU seconds so far by role; the launcher's process holds the main Zenoh router."""
        by_role: dict[str, float] = {"launcher_and_router": cpu_s(os.getpid())}
        for name, pid in self.pids.items():
            role = self.role(name)
            by_role[role] = by_role.get(role, 0.0) + cpu_s(pid)
        return by_role

    def tick(self, tick: int, last: int) -> None:
        if tick in (max(1, last // 2), last) and all(tick != t for t, _, _ in self.marks):
            self.marks.append((tick, time.perf_counter(), self.cpu()))

    def result(self) -> dict[str, Any] | None:
        if len(self.marks) < 2:
            return None
        (a, wall_a, cpu_a), (b, wall_b, cpu_b) = self.marks[0], self.marks[-1]
        ticks, wall = b - a, wall_b - wall_a
        spent = {role: cpu_b[role] - cpu_a.get(role, 0.0) for role in cpu_b}
        return {"from_tick": a, "ticks": ticks, "wall_s": wall, "rtf": ticks * self.dt / wall,
                "cpu_cores": sum(spent.values()) / wall,
                "cpu_ms_per_tick": {role: 1e3 * v / ticks for role, v in sorted(spent.items())},
                "cpu_us_per_robot_tick": 1e6 * spent.get("robots", 0.0) / ticks / max(1, len(self.robots)),
                "cpu_us_per_beacon_tick": 1e6 * spent.get("beacons", 0.0) / ticks / max(1, len(self.beacons))}


def with_propagation(s: scn.Scenario) -> scn.Scenario:
    """``s`` with log-distance path loss and 4 dB of shadowing (1 s decorrelation) inside the
    range disk: the logistic PER's 50 % point at 1.5 x the disk's range for a 1024-bit message
    (5.3 dB of margin at the range: a 1.3-sigma fade loses a message there), links capped at the
    disk's range. Both runs have the same links and a similar loss (the disk's Bernoulli 0.1 is
    kept), so the traffic is alike and the ratio of their cost is the models' (``bus.radio``)."""
    import msgspec

    # SNR(1.5 RANGE_M) = 0 dBm - PL(d0) - 30 log10(1.5 RANGE_M / d0) + 95 dB = snr50 (1 mW, noise -95 dBm, n = 3)
    d0 = 0.1
    prop = scn.Propagation(tx_power=1.0, exponent=3.0, reference_distance=d0, noise_floor=-95.0, shadowing=4.0,
                           decorrelation=1.0)
    prop = msgspec.structs.replace(prop, reference_loss=95.0 - 30.0 * math.log10(1.5 * RANGE_M / d0) - prop.snr50)
    return msgspec.structs.replace(s, radio=msgspec.structs.replace(s.radio, propagation=prop))


def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm bench swarm``'s options (``run``'s keywords)."""
    from beaconswarm.launcher.commands.arguments import positive_float, positive_int, topologies

    parser.add_argument("--agents", type=positive_int, default=100, help="number of agents (default: 100)")
    parser.add_argument("--inproc", action="store_true", help="also run it in one process: RTF side by side, same digest")
    parser.add_argument("--duration", type=positive_float, default=None, help="simulated seconds (default: 30; 2 with --quick)")
    parser.add_argument("--hosts", type=positive_int, default=None,
                        help="also run it across N hosts made of network namespaces on this machine (root): side by side")
    parser.add_argument("--topology", dest="topologies", type=topologies, default=["star"], metavar="T[,T...]",
                        help="with --hosts: how the hosts' routers link, one run across hosts each (star, line, mesh; default star)")
    parser.add_argument("--tls", action="store_true",
                        help="with --hosts: each run across hosts once more with the routers' links over mutual TLS, side by side")
    parser.add_argument("--propagation", action="store_true",
                        help="also run it with path loss and shadowing instead of the range disk: RTF side by side")
    parser.add_argument("--no-open-run", dest="access", action="store_false",
                        help="skip the second run without authentication and ACL (their cost, side by side)")


def run(quick: bool = False, agents: int = 100, routers: int | None = None, inproc: bool = False,
        duration: float | None = None, access: bool = True, hosts: int | None = None,
        topologies: Sequence[str] = ("star",), tls: bool = False, propagation: bool = False) -> dict[str, Any]:
    """Run the swarm benchmark; ``quick``: 12 agents, 2 simulated seconds, short recorder check.

    ``routers``: Zenoh routers for the run (``runner.execute``'s default when None). ``inproc``:
    also run the same scenario in one process (:mod:`launcher.inproc`) first and report its RTF
    and whether both recordings have the same digest. ``duration``: simulated seconds
    (default 30, 2 with ``quick``). ``access``: then run it once more with the router's
    authentication and ACL off (:mod:`bus.access`), to set the cost of access control beside it.
    ``hosts``: then run it once more across that many hosts, network namespaces on this machine
    (:mod:`launcher.netns`, root), once per router topology in ``topologies``
    (:data:`launcher.runner.TOPOLOGIES`), and report each one's RTF, the CPU of its routers per
    tick, its start-up and whether its digest is the same; ``tls``: each once more with the
    routers' links over mutual TLS (:mod:`bus.tls`). ``propagation``: then once more with path
    loss and shadowing instead of the range disk (:func:`with_propagation`), RTF side by side."""
    from beaconswarm.launcher import netns, runner
    from beaconswarm.launcher.errors import UsageError

    if hosts is not None and (why := netns.unavailable()) is not None:
        raise UsageError(f"--hosts: no network namespaces here: {why}")

    if quick:
        agents = min(agents, 12)
    # Long enough that the start (every robot asking its first beacons) does not dominate.
    if duration is None:
        duration = 2.0 if quick else 30.0
    s = swarm_scenario(agents, duration)
    result: dict[str, Any] = {"agents": len(s.beacons) + len(s.robots), "beacons": len(s.beacons), "robots": len(s.robots), "dt": s.dt, "sim_seconds": duration}

    with tempfile.TemporaryDirectory() as tmp:
        if inproc:
            from beaconswarm.launcher.inproc import execute_inproc
            from beaconswarm.recordings.digest import digest

            with run_progress(s.dt, f"bench swarm: {result['agents']} agents in one process") as shown:
                one = execute_inproc(s, Path(tmp) / "inproc.mcap", progress=shown)
            result["inproc"] = {"wall_s": one.wall_s, "rtf": one.rtf, "alive_s": one.alive_s, "stopped": one.stopped,
                                "digest": digest(Path(one.path))}
        out = Path(tmp) / "bench.mcap"
        # Memory is sampled once every agent is up (sessions open, subscriptions declared).
        agent_ids = set(scn.agent_ids(s, "beacon") + scn.agent_ids(s, "robot"))
        steady = SteadyWindow(s)

        def started(pids: dict[str, int]) -> None:
            steady.pids = pids
            _sample_memory(result, pids, agent_ids)

        with run_progress(s.dt, f"bench swarm: {result['agents']} agent processes") as shown:

            def progress(tick: int, last: int) -> None:
                steady.tick(tick, last)
                shown(tick, last)

            outcome = runner.execute(s, out, routers=routers, on_started=started, progress=progress, on_phase=shown.phase)
        result.update(
            routers=outcome.routers,
            startup=outcome.startup,
            alive_s=outcome.alive_s,
            wall_s=outcome.wall_s,
            ticks=outcome.completed_ticks,
            ticks_per_s=outcome.completed_ticks / outcome.wall_s if outcome.wall_s > 0 else float("nan"),
            rtf=outcome.rtf,
            stopped=outcome.stopped,
            failures=len(outcome.failures),
            # Agents the world gave up on (stalled past its wall-clock bound, crashed): content lost,
            # so the digest of such a run differs from an undisturbed one's.
            dropped=[f"{agent}: {why}" for agent, why in outcome.dropped],
            steady=steady.result(),
        )
        if access:
            # The same run without authentication and ACL: what access control costs.
            with run_progress(s.dt, f"bench swarm: {result['agents']} agent processes, no access control") as shown:
                open_run = runner.execute(s, Path(tmp) / "open.mcap", routers=routers, secure=False, progress=shown,
                                          on_phase=shown.phase)
            result["open"] = {"rtf": open_run.rtf, "wall_s": open_run.wall_s, "alive_s": open_run.alive_s, "stopped": open_run.stopped}
            result["access_rtf_ratio"] = outcome.rtf / open_run.rtf if open_run.rtf > 0 else float("nan")
        if propagation:
            with run_progress(s.dt, f"bench swarm: {result['agents']} agent processes, path loss + shadowing") as shown:
                window = SteadyWindow(s)

                def lossy_progress(tick: int, last: int) -> None:
                    window.tick(tick, last)
                    shown(tick, last)

                lossy = runner.execute(with_propagation(s), Path(tmp) / "propagation.mcap", routers=routers, progress=lossy_progress,
                                       on_phase=shown.phase, on_started=lambda pids: setattr(window, "pids", pids))
            from beaconswarm.recordings import inspect as inspect_

            radio = inspect_.summarize(Path(tmp) / "propagation.mcap")["radio"]
            result["propagation"] = {"rtf": lossy.rtf, "wall_s": lossy.wall_s, "stopped": lossy.stopped, "radio": radio,
                                     "steady": window.result()}
            result["propagation_rtf_ratio"] = lossy.rtf / outcome.rtf if outcome.rtf > 0 else float("nan")
            # CPU per tick over the second halves: what the models cost, less noisy than wall time
            disk, models = (result.get("steady") or {}), (result["propagation"]["steady"] or {})
            if disk.get("cpu_ms_per_tick") and models.get("cpu_ms_per_tick"):
                result["propagation_cpu_ratio"] = sum(models["cpu_ms_per_tick"].values()) / sum(disk["cpu_ms_per_tick"].values())
        if hosts is not None:
            from beaconswarm.recordings.digest import digest

            result["hosts"] = []
            for topology, secured in [(t, over) for t in topologies for over in ((False, True) if tls else (False,))]:
                with netns.Testbed(hosts) as bed, run_progress(
                        s.dt, f"bench swarm: {result['agents']} agent processes on {hosts} hosts, {topology}"
                        + (", TLS" if secured else "")) as shown:
                    spread = SteadyWindow(s)

                    def spread_progress(tick: int, last: int) -> None:
                        spread.tick(tick, last)
                        shown(tick, last)

                    across = runner.execute(s, Path(tmp) / "hosts.mcap", hosts=bed.hosts, progress=spread_progress, topology=topology, tls=secured,
                                            on_started=lambda pids: setattr(spread, "pids", pids), on_phase=shown.phase)
                result["hosts"].append({
                    "hosts": hosts, "topology": topology, "tls": secured, "rtf": across.rtf, "wall_s": across.wall_s, "alive_s": across.alive_s,
                    "stopped": across.stopped, "dropped": [f"{a}: {why}" for a, why in across.dropped],
                    "steady": spread.result(), "same_digest": digest(Path(tmp) / "hosts.mcap") == digest(out)})
        if inproc:
            from beaconswarm.recordings.digest import digest

            result["digest"] = digest(out)
            result["same_digest"] = result["digest"] == result["inproc"]["digest"]
        try:
            from beaconswarm.recordings import inspect

            summary = inspect.summarize(out)
            result["recorded_messages"] = int(sum(summary.get("topics", {}).values()))
            # Everything the run published went through the recorder while the run lasted.
            result["recorded_msgs_per_s_in_run"] = result["recorded_messages"] / outcome.wall_s if outcome.wall_s > 0 else float("nan")
            control = summary.get("control_plane", {})
            result["control_published"] = control.get("published")
            result["control_recorded"] = control.get("recorded")
        except Exception as exc:  # reported, not fatal: the timing numbers stand on their own
            result["recording_error"] = str(exc)
    try:
        from beaconswarm.launcher.lab.bench import _recorder as recorder_bench

        throughput = recorder_bench.recorder_throughput(publishers=4, seconds=0.5 if quick else 2.0)
        result["recorder"] = throughput
    except Exception as exc:
        result["recorder_error"] = str(exc)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The benchmark as a table, with the targets of the issue beside the measurements."""

    def fmt(value: Any, spec: str = ".2f") -> str:
        return format(value, spec) if isinstance(value, (int, float)) else str(value)

    rows = [
        ("agents (beacons + robots)", f"{result['agents']} ({result['beacons']} + {result['robots']})"),
        ("time until all alive (s)", fmt(result.get("alive_s")) + ("   target <= 5 s at 100" if result["agents"] >= 100 else "")),
        ("  of which routers / recorder / world / agents", " / ".join(fmt(result.get("startup", {}).get(k)) for k in ("routers", "recorder", "world", "agents"))),
        ("routers", fmt(result.get("routers"), "") + (f" (extra ones {result['pss_router_mib_mean']:.0f} MiB PSS each)" if "pss_router_mib_mean" in result else "")),
        ("PSS per agent, mean / max (MiB)", f"{fmt(result.get('pss_agent_mib_mean'), '.1f')} / {fmt(result.get('pss_agent_mib_max'), '.1f')}"),
        ("PSS total (MiB)", fmt(result.get("pss_total_mib"), ".0f")),
        ("ticks / s (dt = 0.1 s)", fmt(result.get("ticks_per_s"), ".1f")),
        ("real-time factor", fmt(result.get("rtf")) + "   target >= 1 at 300"),
    ]
    steady = result.get("steady")
    if isinstance(steady, dict):
        rows += [
            (f"  in the second half (ticks {steady['from_tick']}+, {steady['ticks']} ticks)", f"{fmt(steady['rtf'])}   ({fmt(steady['cpu_cores'])} cores busy)"),
            ("  CPU ms per tick by role", ", ".join(f"{role} {ms:.1f}" for role, ms in steady["cpu_ms_per_tick"].items())),
            ("  CPU us per robot-tick / beacon-tick", f"{steady['cpu_us_per_robot_tick']:.0f} / {steady['cpu_us_per_beacon_tick']:.0f}"),
        ]
    rows += [
        ("run ended", f"{result.get('stopped')}, {result.get('failures')} failed processes, "
                      f"{len(result.get('dropped', []))} agents dropped" + (f" ({result['dropped'][0]}, ...)" if result.get("dropped") else "")),
    ]
    opened = result.get("open")
    if isinstance(opened, dict):
        rows.append(("without authentication and ACL: real-time factor",
                     f"{fmt(opened.get('rtf'))}   (with them {fmt(result.get('access_rtf_ratio'))}x that, target >= 0.95)"))
    lossy = result.get("propagation")
    if isinstance(lossy, dict):
        dropped = ", ".join(f"{k} {n}" for k, n in lossy["radio"]["dropped"].items()) or "none"
        rows.append(("path loss + shadowing: real-time factor",
                     f"{fmt(lossy.get('rtf'))}   ({fmt(result.get('propagation_rtf_ratio'))}x the range disk's, target >= 0.90; "
                     f"radio delivered {lossy['radio']['delivered']} of {lossy['radio']['sent']} sent, dropped: {dropped})"))
        rows.append(("path loss + shadowing: CPU per tick (2nd half)",
                     f"{fmt(result.get('propagation_cpu_ratio'))}x the range disk's"))
    for spread in result.get("hosts") or []:
        steady = spread.get("steady") or {}
        where = f"across {spread['hosts']} hosts, {spread['topology']}" + (", TLS" if spread.get("tls") else "")
        routers_ms = (steady.get("cpu_ms_per_tick") or {}).get("routers")
        rows.append((f"{where} (namespaces): real-time factor",
                     f"{fmt(spread.get('rtf'))}   (second half {fmt(steady.get('rtf'))}; one host {fmt(result.get('rtf'))})"))
        rows.append((f"{where}: extra routers' CPU ms per tick (second half)", fmt(routers_ms)))
        rows.append((f"{where}: all alive (s) / run ended", f"{fmt(spread.get('alive_s'))} / {spread.get('stopped')}, "
                     f"{len(spread.get('dropped', []))} agents dropped"))
        rows.append((f"{where}: same digest as on one host", str(spread.get("same_digest"))))
    one = result.get("inproc")
    if isinstance(one, dict):
        rows.append(("in one process: real-time factor", f"{fmt(one.get('rtf'))}   ({fmt(one.get('rtf', 0) / result['rtf'] if result.get('rtf') else None)}x the processes')"))
        rows.append(("in one process: wall s / start-up s", f"{fmt(one.get('wall_s'))} / {fmt(one.get('alive_s'))}"))
        rows.append(("same digest in one process and in processes", f"{result.get('same_digest')}   ({str(result.get('digest'))[:16]}...)"))
    if "control_published" in result:
        rows.append(("control plane published / recorded", f"{result['control_published']} / {result['control_recorded']}"))
        rows.append(("recorder msgs/s during the run", fmt(result.get("recorded_msgs_per_s_in_run"), ".0f")))
    recorder = result.get("recorder")
    if isinstance(recorder, dict):
        bare = recorder.get("bare_msgs_per_s") or recorder.get("bare")
        rec = recorder.get("recorder_msgs_per_s") or recorder.get("recorder")
        ratio = recorder.get("ratio")
        rows.append(("recorder msgs/s vs bare subscriber", f"{fmt(rec, '.0f')} vs {fmt(bare, '.0f')} (ratio {fmt(ratio)}, target >= 0.8)"))
        rows.append(("recorder lost", fmt(recorder.get("lost"), "")))
    elif "recorder_error" in result:
        rows.append(("recorder throughput", f"not measured: {result['recorder_error']}"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
