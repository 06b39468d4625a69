"""``swarm inspect FILE [--json] [--digest]``: summarize a recording."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("inspect", help="summarize an MCAP recording")
    parser.add_argument("file", type=Path, help="MCAP recording")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--json", action="store_true", help="print one JSON object")
    group.add_argument("--digest", action="store_true", help="print only the content digest")
    parser.set_defaults(func=_inspect)


def _inspect(args: argparse.Namespace) -> int:
    from recordings import inspect

    return inspect.main(args)
