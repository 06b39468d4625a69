"""``swarm demo`` and ``swarm run SCENARIO.toml``: launch a swarm and record it to MCAP."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beaconswarm.launcher.commands.arguments import bindable, endpoint, host_count, port, positive_float, reachable, seed, topology
from beaconswarm.launcher.errors import UsageError
from beaconswarm.launcher.generator import add_arguments
from beaconswarm.launcher.progress import TickProgress

#: ``swarm run``/``demo`` exit codes (documented in the README): 0 the run completed cleanly,
#: 1 it ran but something failed (a process crashed or was dropped as stalled, the recorder died
#: or left an incomplete file, the world failed), 2 bad input (nothing started), 130 a signal.
EXIT_FAILED = 1
EXIT_SIGNAL = 130
#: ``--live`` without a port: Foxglove's own default WebSocket port.
LIVE_PORT = 8765

if TYPE_CHECKING:
    from beaconswarm.agents import scenario as scn


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None, help="MCAP file to write, replaced if it exists (default: out/<scenario>-seed<N>.mcap)")
    parser.add_argument("--seed", type=seed, default=None, help="run seed (default: the scenario's)")
    parser.add_argument("--duration", type=positive_float, default=None, help="simulated seconds (default: the scenario's)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks to the wall clock")
    parser.add_argument("--connect", type=endpoint, default=None, metavar="ENDPOINT", help="use an existing Zenoh router (e.g. tcp/127.0.0.1:7447)")
    parser.add_argument("--hosts", type=host_count, default=None, metavar="auto|N",
                        help="run across hosts: this one and N (or all) `swarm host` workers on the mesh router --mesh")
    parser.add_argument("--mesh", type=endpoint, default=None, metavar="ENDPOINT",
                        help="the mesh router the workers of --hosts are on (e.g. tcp/10.0.0.2:7446)")
    parser.add_argument("--topology", type=topology, default="star", metavar="star|line|mesh",
                        help="with --hosts: how the hosts' routers link (star: each to this one's; line: each to the one before; mesh: each to all)")
    parser.add_argument("--tls", action="store_true",
                        help="with --hosts: link the hosts' routers by mutual TLS, certificates of an authority made for this run")
    parser.add_argument("--inproc", action="store_true", help="run every agent inside this one process (same recording digest, no Zenoh)")
    parser.add_argument("--fault", action="append", default=[], metavar="SPEC",
                        help="a scripted fault, KIND[:AGENT]@AT[,KEY=VALUE...] (e.g. kill:b2@5, hang:r1@3,wall=2; "
                             "repeatable; the grammar of the scenario's [[faults]], see the README)")
    parser.add_argument("--live", type=port, nargs="?", const=LIVE_PORT, default=None, metavar="PORT",
                        help=f"serve the run to Foxglove while it runs: ws://127.0.0.1:PORT (default {LIVE_PORT}; 0 picks a free port)")
    parser.add_argument("--foxglove", type=Path, default=None, metavar="FILE",
                        help="when the run ends, also write a Foxglove-ready copy of the recording (as swarm export --foxglove)")


def register(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser("demo", help="run the embedded default scenario and record it")
    _common(demo)
    demo.set_defaults(func=_demo)
    run = subparsers.add_parser("run", help="run a scenario file (or a generated swarm: --beacons/--robots) and record it")
    run.add_argument("scenario", type=Path, nargs="?", default=None,
                     help="scenario TOML file (leave it out with --beacons/--robots: a generated swarm)")
    _common(run)
    add_arguments(run.add_argument_group(
        "a generated swarm instead of a file",
        "the scenario `swarm new` writes for the same options (--seed and --duration above feed it too), run without a file"),
        seed_and_duration=False)
    run.set_defaults(func=_run)


def _summary_table(path: Path, result: Any) -> str:
    """The run's numbers, then what the recording says (``recordings.inspect.summarize``)."""
    rows = [
        ("agents (beacons + robots)", str(result.agents)),
        ("ticks run", f"{max(result.completed_ticks, 0)} of {result.ticks}"),
        ("simulated s", f"{result.sim_s:.2f}"),
        ("wall s (after start-up)", f"{result.wall_s:.2f}"),
        ("real-time factor (after start-up)", f"{result.rtf:.2f}"),
        ("start-up s (all alive)", f"{result.alive_s:.2f}"),
    ]
    if result.joined:
        rows.append(("agents joined at run time", str(result.joined)))
    if result.failures:
        rows.append(("failed processes", ", ".join(f"{n} ({c})" for n, c in result.failures)))
    if result.dropped:
        rows.append(("agents dropped by the world", ", ".join(a for a, _ in result.dropped)))
    if result.rejected:
        rows.append(("messages rejected", str(result.rejected)))
    try:
        from beaconswarm.recordings import inspect

        summary = inspect.summarize(path)
    except Exception as exc:  # the summary is a courtesy; the run itself is over
        rows.append(("recording summary", f"unavailable: {exc}"))
        summary = {}
    radio = summary.get("radio") or {}
    if radio:
        dropped = radio.get("dropped") or {}
        rows.append(("radio sent / delivered", f"{radio.get('sent')} / {radio.get('delivered')}"))
        rows.append(("radio dropped", ", ".join(f"{k} {v}" for k, v in sorted(dropped.items())) or "none"))
    control = summary.get("control_plane") or {}
    if control:
        rows.append(("control plane published / recorded", f"{control.get('published')} / {control.get('recorded')}"))
    loc = summary.get("localization") or {}
    if "rmse" in loc:
        rows.append(("localization RMSE / max error (m)", f"{inspect.figure(loc.get('rmse'))} / {inspect.figure(loc.get('max_error'))}"))
    if summary.get("digest"):
        rows.append(("digest", str(summary["digest"])))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def launch(s: scn.Scenario, args: argparse.Namespace) -> int:
    """Run ``s`` with the CLI's options; prints the recording's path and summary; the exit code."""
    from beaconswarm.agents import scenario as scn
    from beaconswarm.launcher import runner

    s = scn.with_overrides(s, seed=args.seed, duration=args.duration)
    if args.fault:
        s = scn.with_faults(s, args.fault)
    out = args.out if args.out is not None else runner.default_out(s)
    _check_viewers(out, args)
    _check_out(out)
    if args.connect is not None and (why := reachable(args.connect)) is not None:
        raise UsageError(f"--connect: no router accepts connections at {args.connect} ({why})")
    if (args.hosts is None) != (args.mesh is None):
        raise UsageError("--hosts and --mesh go together: the workers to run on, and the mesh router they are on")
    if args.hosts is not None and (args.connect is not None or args.inproc):
        raise UsageError("--hosts: not with --connect or --inproc (a run across hosts has its own routers)")
    if args.topology != "star" and args.hosts is None:
        raise UsageError("--topology: only with --hosts (a run on one host has one router)")
    if args.tls and args.hosts is None:
        raise UsageError("--tls: only with --hosts (it secures the links between the hosts' routers)")
    if args.mesh is not None and (why := reachable(args.mesh)) is not None:
        raise UsageError(f"--mesh: no router accepts connections at {args.mesh} ({why})")
    shown = TickProgress(s.dt)
    where = "in one process" if args.inproc else "one process per agent"
    print(f"swarm: {s.name}: {len(s.beacons)} beacons, {len(s.robots)} robots, {scn.n_ticks(s)} ticks of {s.dt} s, seed {s.seed}, {where}", file=sys.stderr)
    try:
        if args.inproc:
            from beaconswarm.launcher.inproc import execute_inproc

            result = execute_inproc(s, out, realtime=args.realtime, progress=shown)
        else:
            result = runner.execute(s, out, realtime=args.realtime, connect=args.connect, progress=shown, live=args.live,
                                    on_phase=shown.phase, mesh=args.mesh, workers=args.hosts, topology=args.topology, tls=args.tls)
    except RuntimeError as exc:
        shown.close()
        print(f"swarm: error: {exc}", file=sys.stderr)
        return 1
    finally:
        shown.close()
    print(f"recording: {result.path}")
    print(_summary_table(Path(result.path), result))
    if args.foxglove is not None and (exported := _export_foxglove(Path(result.path), args.foxglove)) is not None:
        print(f"foxglove: {exported}")
    if result.rejected:
        print(f"swarm: warning: the world rejected {result.rejected} messages impossible for the protocol "
              "(dropped and recorded as control/rejected; the run went on)", file=sys.stderr)
    problems = result.problems()
    for problem in problems:
        print(f"swarm: {problem}", file=sys.stderr)
    if result.stopped == "signal":
        print("swarm: stopped by signal; the recording holds the ticks done so far", file=sys.stderr)
        return EXIT_SIGNAL
    return EXIT_FAILED if problems else 0


def _check_viewers(out: Path, args: argparse.Namespace) -> None:
    """Refuse ``--inproc``/``--live``/``--foxglove`` combinations that cannot work, before any process starts."""
    if args.inproc and args.connect is not None:
        raise UsageError("--inproc: runs without Zenoh, so it cannot --connect to a router")
    if args.live is not None:
        if args.inproc:
            raise UsageError("--live: the live view listens on Zenoh; --inproc runs without it")
        if args.live and (why := bindable(args.live)) is not None:
            raise UsageError(f"--live: cannot serve on 127.0.0.1:{args.live} ({why}); choose another port or 0")
    if args.foxglove is not None:
        if args.foxglove.resolve() == out.resolve():
            raise UsageError(f"--foxglove: {args.foxglove} is the recording itself (--out); choose another file")
        _check_out(args.foxglove, "--foxglove")


def _export_foxglove(path: Path, dst: Path) -> str | None:
    """Write the Foxglove-ready copy of the finished recording; a failure is reported, not raised."""
    from beaconswarm.recordings.foxglove import export

    try:
        result = export(path, dst)
    except (ValueError, OSError) as exc:
        print(f"swarm: warning: no Foxglove copy written: {exc}", file=sys.stderr)
        return None
    return f"{dst} ({result['scenes']} scenes; open it in Foxglove with recordings/foxglove_layout.json)"


def _check_out(out: Path, option: str = "--out") -> None:
    """Refuse an ``--out`` the recorder could not write, before any process starts."""
    if out.exists() and not out.is_file():
        raise UsageError(f"{option}: {out} exists and is not a regular file")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{option}: {out}: {parent} is not a directory")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "ab"):
            pass
    except OSError as exc:
        raise UsageError(f"{option}: cannot write {out}: {exc.strerror or exc}") from None


def _demo(args: argparse.Namespace) -> int:
    """``swarm demo``: the embedded default scenario."""
    from beaconswarm.launcher import scenarios

    return launch(scenarios.demo(), args)


def _run(args: argparse.Namespace) -> int:
    """``swarm run SCENARIO.toml``: a scenario file, validated before any process starts; or
    ``swarm run --beacons N --robots M ...``: the scenario ``swarm new`` would write (exactly
    one of the two)."""
    from beaconswarm.agents import scenario as scn
    from beaconswarm.launcher import generator

    generated = args.beacons is not None or args.robots is not None
    if args.scenario is not None and generated:
        raise UsageError(f"{args.scenario}: a scenario file or --beacons/--robots (a generated swarm), not both")
    if args.scenario is None and not generated:
        raise UsageError("no scenario: give a scenario file, or --beacons N and/or --robots M for a generated swarm")
    if args.scenario is not None:
        stray = generator.given(args)
        if stray:
            raise UsageError(f"{stray[0]}: only for a generated swarm (--beacons/--robots), not with a scenario file")
        return launch(scn.load(args.scenario), args)
    return launch(generator.scenario(generator.options_from_args(args)), args)
