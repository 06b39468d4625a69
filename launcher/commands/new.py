"""``swarm new [--beacons N] [--robots M] [...] [-o FILE [--force]]``: write a generated, commented scenario TOML.

The options and what they generate are :mod:`launcher.generator`'s (shared with ``swarm run
--beacons/--robots``, which runs the same scenario without a file).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from beaconswarm.launcher.errors import UsageError
from beaconswarm.launcher.generator import add_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "new", help="write a scenario TOML for a swarm of any size (beacons, robots, mission, radio)",
        description="Write a valid, commented scenario TOML generated from a few options (the same options give the "
                    "same bytes). `swarm run --beacons N --robots M ...` runs the same scenario without a file.")
    add_arguments(parser, seed_and_duration=True)
    parser.add_argument("-o", "--output", type=Path, default=None, metavar="FILE", help="write to FILE (default: stdout)")
    parser.add_argument("--force", action="store_true", help="with -o: replace FILE if it exists")
    parser.set_defaults(func=_new)


def _check_output(path: Path, force: bool) -> None:
    """Refuse an ``-o`` that exists (without ``--force``) or cannot be a file, before generating."""
    if path.is_dir():
        raise UsageError(f"-o: {path} is a directory")
    if path.exists() and not force:
        raise UsageError(f"-o: {path} exists (--force replaces it)")
    if not path.parent.is_dir():
        raise UsageError(f"-o: {path}: no directory {path.parent}")


def _new(args: argparse.Namespace) -> int:
    """Generate (every option checked first), then write the TOML to ``-o`` or stdout."""
    from beaconswarm.launcher import generator

    if args.force and args.output is None:
        raise UsageError("--force: only with -o FILE (stdout is never refused)")
    if args.output is not None:
        _check_output(args.output, args.force)
    made = generator.generate(generator.options_from_args(args))
    text = generator.render(made)
    if args.output is None:
        sys.stdout.write(text)
        return 0
    # Written whole or not at all: a temporary file beside it, then renamed over it.
    partial = args.output.with_name(f".{args.output.name}.{os.getpid()}.partial")
    try:
        partial.write_text(text, encoding="utf-8")
        os.replace(partial, args.output)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise UsageError(f"-o: cannot write {args.output}: {exc.strerror or exc}") from None
    s = made.scenario
    print(f"swarm new: wrote {args.output}: {len(s.beacons)} beacons, {len(s.robots)} robots, {s.duration:g} s "
          f"(run it: swarm run {args.output})", file=sys.stderr)
    return 0
