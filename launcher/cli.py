"""The ``swarm`` command line.

Each subcommand lives in its own module under :mod:`launcher.commands` and exposes
``register(subparsers)``; every module of that package that has a ``register`` function is a
command (:func:`command_modules`). Heavy imports happen inside the handlers so that
``swarm --help`` stays instant.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence
from pathlib import Path

from beaconswarm.launcher.errors import UsageError

#: The package searched for commands.
COMMANDS_PACKAGE = "beaconswarm.launcher.commands"
#: These come first, in this order (the order of ``swarm --help``); any other command follows
#: alphabetically.
FIRST_COMMANDS = ("run", "inspect", "recover", "experiment", "bench")

EXIT_USAGE = 2


def _ordered(names: Sequence[str]) -> list[str]:
    first = [n for n in FIRST_COMMANDS if n in names]
    return first + sorted(n for n in names if n not in FIRST_COMMANDS)


def command_modules() -> list[str]:
    """Every module of :mod:`launcher.commands` that defines ``register``, as dotted names, in a
    stable order. A module that fails to import is a bug: its ImportError propagates."""
    package = importlib.import_module(COMMANDS_PACKAGE)
    names = [m.name for m in pkgutil.iter_modules(package.__path__) if not m.name.startswith("_")]
    found = []
    for name in _ordered(names):
        dotted = f"{COMMANDS_PACKAGE}.{name}"
        if callable(getattr(importlib.import_module(dotted), "register", None)):
            found.append(dotted)
    return found


def version() -> str:
    """The installed distribution's version, else the one in ``pyproject.toml`` (a source tree)."""
    from importlib import metadata

    try:
        return metadata.version("beaconswarm")
    except metadata.PackageNotFoundError:
        pass
    import tomllib

    pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
    try:
        return str(tomllib.loads(pyproject.read_text())["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "unknown"


class _Version(argparse.Action):
    """``--version``: looks the version up only when asked (``swarm --help`` stays instant)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None) -> None:  # type: ignore[no-untyped-def]
        print(f"beaconswarm {version()}")
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm",
        description="beaconswarm: agent-per-process emulator for mixed robot and beacon networks.",
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in command_modules():
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if os.environ.get("RUST_LOG"):  # debugging aid: Zenoh's log of this process's routers (on stdout)
        import zenoh

        zenoh.init_log_from_env_or("error")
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
