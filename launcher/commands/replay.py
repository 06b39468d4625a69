"""``swarm replay FILE [options]``: republish a recording onto Zenoh in log-time order;
``swarm replay --control ENDPOINT RUN VERB [VALUE]``: pause, resume, seek, rate or status of a
running replay (see :mod:`recordings.replay`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from beaconswarm.launcher.commands.arguments import endpoint, positive_float, reachable
from beaconswarm.launcher.errors import UsageError

#: Wall seconds ``--control`` waits for the player's answer.
CONTROL_TIMEOUT_S = 3.0


def non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay", help="republish a recording onto Zenoh in log-time order",
        description="Republish the messages of FILE onto Zenoh in log-time order, paced on simulated time "
                    "(x --rate) or as fast as possible (--max). Without --connect the replay runs its own "
                    "router on 127.0.0.1 and prints its endpoint on stderr. While it runs, "
                    "`swarm replay --control ENDPOINT RUN VERB [VALUE]` pauses, resumes, seeks (VALUE: "
                    "simulated seconds), sets the rate or asks the status.")
    parser.add_argument("file", type=Path, nargs="?", help="MCAP recording")
    parser.add_argument("--connect", type=endpoint, metavar="ENDPOINT",
                        help="publish through the Zenoh router at ENDPOINT (default: run one)")
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument("--rate", type=positive_float, default=1.0, metavar="R",
                       help="simulated time x R (default 1.0)")
    speed.add_argument("--max", action="store_true", help="publish as fast as possible")
    parser.add_argument("--loop", action="store_true", help="start over at the end, until interrupted")
    parser.add_argument("--start-offset", type=non_negative_float, default=0.0, metavar="S",
                        help="skip the first S simulated seconds")
    parser.add_argument("--duration", type=positive_float, default=None, metavar="D",
                        help="replay only D simulated seconds (from the start offset)")
    parser.add_argument("--topics", nargs="+", default=[], metavar="REGEX",
                        help="replay only keys (below swarm/<run>/, e.g. 'truth/.*') one REGEX fully matches")
    parser.add_argument("--exclude", nargs="+", default=[], metavar="REGEX",
                        help="leave out keys (below swarm/<run>/) a REGEX fully matches")
    parser.add_argument("--start-paused", action="store_true", help="wait for a resume control query")
    parser.add_argument("--remap", metavar="RUN", help="publish under swarm/RUN/ instead of the recorded run id")
    parser.add_argument("--control", nargs="+", metavar="ARG",
                        help="ENDPOINT RUN VERB [VALUE]: send one control query to a running replay "
                             "(VERB: pause, resume, seek SECONDS, rate R, status) and print its reply")
    parser.set_defaults(func=_replay)


def _replay(args: argparse.Namespace) -> int:
    if args.control is not None:
        if args.file is not None:
            raise UsageError(f"--control takes ENDPOINT RUN VERB [VALUE], not a FILE ({args.file})")
        return control(*_control_args(args.control))
    if args.file is None:
        raise UsageError("FILE is required (or --control ENDPOINT RUN VERB [VALUE])")
    return replay(args)


def _control_args(words: list[str]) -> tuple[str, str, str, float | None]:
    from beaconswarm.bus import keys
    from beaconswarm.recordings.replay import VERBS

    if not 3 <= len(words) <= 4:
        raise UsageError(f"--control takes ENDPOINT RUN VERB [VALUE], got {' '.join(words)!r}")
    where, run, verb, *rest = words
    try:
        endpoint(where)
        keys.check_name(run, "--control run id")
    except (argparse.ArgumentTypeError, ValueError) as exc:
        raise UsageError(f"--control: {exc}") from None
    if verb not in VERBS:
        raise UsageError(f"--control: unknown verb {verb!r} (one of {', '.join(VERBS)})")
    value: float | None = None
    if verb in ("seek", "rate"):
        if not rest:
            raise UsageError(f"--control: {verb} needs a VALUE ({'simulated seconds' if verb == 'seek' else 'a rate'})")
        try:
            value = (non_negative_float if verb == "seek" else positive_float)(rest[0])
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"--control {verb}: {exc}") from None
    elif rest:
        raise UsageError(f"--control: {verb} takes no VALUE, got {rest[0]!r}")
    return where, run, verb, value


def control(where: str, run: str, verb: str, value: float | None = None,
            timeout: float = CONTROL_TIMEOUT_S) -> int:
    """Send one control query to the replay of ``run`` through the router at ``where``; print its reply."""
    import msgspec

    from beaconswarm.bus import keys, session
    from beaconswarm.recordings.replay import Control

    why = reachable(where)
    if why is not None:
        raise UsageError(f"--control: nothing accepts connections at {where} ({why})")
    key = keys.key(run, keys.REPLAY, "control")
    with session.client(where) as s:
        for reply in s.get(key, payload=msgspec.json.encode(Control(verb, value)), timeout=timeout):
            if reply.ok is not None:
                print(reply.ok.payload.to_bytes().decode())
                return 0
            raise UsageError(f"--control: the replay refused {verb!r}: {reply.err.payload.to_bytes().decode()}")
    raise UsageError(f"--control: no replay answered on {key} at {where} within {timeout:g} s")


def replay(args: argparse.Namespace) -> int:
    """Check everything, then publish (own router unless ``--connect``)."""
    import contextlib

    from beaconswarm.bus import session
    from beaconswarm.recordings.reader import records
    from beaconswarm.recordings.replay import Player, recorded_run, select

    path = Path(args.file)
    try:
        recs = list(records(path))
    except (ValueError, FileNotFoundError):
        raise  # RecordingError names the file; the CLI exits 2
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror or exc}") from None
    run = args.remap or recorded_run(recs)
    plan = select(recs, topics=args.topics, exclude=args.exclude,
                  start_offset_ns=round(args.start_offset * 1e9),
                  duration_ns=None if args.duration is None else round(args.duration * 1e9),
                  remap=args.remap)
    if not plan:
        span = (max(r.sim_ns for r in recs) - min(r.sim_ns for r in recs)) / 1e9
        raise UsageError(f"nothing to replay: no message of {path} (spanning {span:g} simulated s) is selected "
                         f"by --start-offset {args.start_offset:g}"
                         + ("" if args.duration is None else f" --duration {args.duration:g}")
                         + (" with --topics/--exclude" if args.topics or args.exclude else ""))
    if args.connect is not None:
        why = reachable(args.connect)
        if why is not None:
            raise UsageError(f"--connect: nothing accepts connections at {args.connect} ({why})")
    with contextlib.ExitStack() as stack:
        where = args.connect
        if where is None:
            where = stack.enter_context(session.router())
            print(f"swarm replay: router at {where} (run {run}; control: "
                  f"swarm replay --control {where} {run} status)", file=sys.stderr, flush=True)
        s = stack.enter_context(session.client(where))
        player = Player(s, plan, run, rate=args.rate, max_speed=args.max, loop=args.loop, paused=args.start_paused)
        try:
            sent = player.run()
        except KeyboardInterrupt:
            player.stop()
            raise
    print(f"swarm replay: {sent} messages of {path} published under swarm/{run}/", file=sys.stderr)
    return 0
