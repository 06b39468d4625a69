"""``swarm host``: the worker daemon of one machine in runs across hosts (:mod:`launcher.host`)."""

from __future__ import annotations

import argparse
import socket

from beaconswarm.launcher.commands.arguments import endpoint, reachable
from beaconswarm.launcher.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("host", help="serve this machine to runs across hosts (a worker on a Zenoh mesh)")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--connect", type=endpoint, default=None, metavar="ENDPOINT", help="the mesh router to join (e.g. tcp/10.0.0.2:7446)")
    where.add_argument("--listen", type=endpoint, default=None, metavar="ENDPOINT",
                       help="be the mesh router, listening here (the other workers and the launcher --connect/--mesh to it)")
    parser.add_argument("--name", default=None, help="this host's name on the mesh (default: the machine's host name)")
    parser.add_argument("--address", default=None,
                        help="the address the other hosts reach this one at (default: this machine's address towards the mesh)")
    parser.set_defaults(func=_host)


def _host(args: argparse.Namespace) -> int:
    from beaconswarm.bus import keys
    from beaconswarm.launcher import host

    name = args.name or socket.gethostname().split(".")[0]
    try:
        keys.check_name(name, "--name")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.connect is not None and (why := reachable(args.connect)) is not None:
        raise UsageError(f"--connect: no router accepts connections at {args.connect} ({why})")
    host.serve(name, connect=args.connect, listen=args.listen, address=args.address)
    return 0
