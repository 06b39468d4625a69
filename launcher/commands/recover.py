"""``swarm recover BROKEN.mcap -o FIXED.mcap``: rebuild a file whose writer was killed."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("recover", help="recover every complete chunk of a truncated MCAP file")
    parser.add_argument("file", type=Path, help="truncated MCAP file")
    parser.add_argument("-o", "--output", type=Path, required=True, help="recovered MCAP file to write")
    parser.set_defaults(func=_recover)


def _recover(args: argparse.Namespace) -> int:
    from recordings import recover

    return recover.main(args)
