"""``swarm bench NAME [options]``: the benchmarks of :mod:`launcher.lab.bench`, one per module there.

``swarm bench --help`` lists them without importing one; ``swarm bench NAME --help`` imports that
one and shows its options.
"""

from __future__ import annotations

import argparse
import json

from beaconswarm.launcher import lab
from beaconswarm.launcher.lab import bench


def register(subparsers: argparse._SubParsersAction) -> None:
    lab.register(subparsers, "bench", bench, "run a benchmark and print measured ratios")
    subparsers.choices["bench"].set_defaults(func=_run)


def _common(parser: argparse.ArgumentParser, name: str) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")


def parser_for(name: str) -> tuple[argparse.ArgumentParser, object]:
    """The option parser of benchmark ``name`` and its module."""
    return lab.parser_for("bench", bench, name, _common)


def _run(args: argparse.Namespace) -> int:
    parser, module = parser_for(args.entry)
    options = vars(parser.parse_args(args.options))
    as_json = options.pop("json")
    result = module.run(**options)
    print(json.dumps(result, indent=2) if as_json else module.format_table(result))
    return 0
