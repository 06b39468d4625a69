"""The ``swarm`` command line.

Each subcommand lives in its own module under :mod:`launcher.commands` and exposes
``register(subparsers)``; heavy imports happen inside the handlers so that
``swarm --help`` stays instant.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from launcher.errors import UsageError

COMMAND_MODULES = (
    "launcher.commands.run",
    "launcher.commands.inspect",
    "launcher.commands.recover",
    "launcher.commands.experiment",
    "launcher.commands.bench",
)

EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm",
        description="beaconswarm: agent-per-process emulator for mixed robot and beacon networks.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UsageError, ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        print(f"swarm {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (``swarm inspect --json | head``): not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
