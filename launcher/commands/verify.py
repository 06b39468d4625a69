"""``swarm verify FILE``: run a recording's attached scenario again; identical or the first difference."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from beaconswarm.launcher.commands.arguments import seed

#: Exit code when the re-run records something else (0: identical; 2: bad input).
EXIT_DIFFERENT = 1


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "verify", help="run a recording's scenario again with its seed and compare the recordings (exit 0 identical, 1 different)")
    parser.add_argument("file", type=Path, help="MCAP recording with its scenario attached")
    parser.add_argument("--seed", type=seed, default=None, help="re-run with this seed instead of the recorded one")
    parser.add_argument("--json", action="store_true", help="print the verdict as JSON")
    parser.set_defaults(func=_verify)


def _verify(args: argparse.Namespace) -> int:
    from beaconswarm.launcher.verify import format_verify, verify

    result = verify(args.file, seed=args.seed)
    print(json.dumps(result, indent=2) if args.json else format_verify(result))
    return 0 if result["identical"] else EXIT_DIFFERENT
