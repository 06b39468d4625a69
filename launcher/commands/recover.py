"""``swarm recover BROKEN.mcap -o FIXED.mcap``: rebuild a file whose writer was killed."""

from __future__ import annotations

import argparse
from pathlib import Path

from launcher.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("recover", help="recover every complete chunk of a truncated MCAP file")
    parser.add_argument("file", type=Path, help="truncated MCAP file")
    parser.add_argument("-o", "--output", type=Path, required=True, help="recovered MCAP file to write")
    parser.set_defaults(func=_recover)


def _recover(args: argparse.Namespace) -> int:
    """Write the recovered file and say what was kept."""
    from recordings.recover import recover

    broken, fixed = Path(args.file), Path(args.output)
    try:
        result = recover(broken, fixed)
    except OSError as exc:
        # FileExistsError (the output is never overwritten) and permission errors are the user's
        # to fix, but the CLI maps only the FileNotFoundError family to exit code 2
        raise UsageError(str(exc)) from None
    tail = ("the tail was cut off: the incomplete chunk after them was dropped"
            if result["truncated"] else "the file was complete")
    print(f"recovered {result['messages']} messages in {result['chunks']} complete chunks "
          f"from {broken} into {fixed}; {tail}")
    return 0
