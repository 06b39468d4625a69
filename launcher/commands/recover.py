"""``swarm recover BROKEN.mcap -o FIXED.mcap``: rebuild a file whose writer was killed.

Exit code 0: something was recovered; 1: not one message was; 2: bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from beaconswarm.launcher.errors import UsageError

#: Exit code when not one message could be recovered (the output file is still written).
EXIT_NOTHING = 1


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("recover", help="recover every intact chunk of a truncated or damaged MCAP file",
                                   description="Recover every intact chunk of a truncated or damaged MCAP file "
                                               "(exit code 0: messages recovered, 1: none could be, 2: bad input).")
    parser.add_argument("file", type=Path, help="truncated or damaged MCAP file")
    parser.add_argument("-o", "--output", type=Path, required=True, help="recovered MCAP file to write")
    parser.set_defaults(func=_recover)


def _recover(args: argparse.Namespace) -> int:
    """Write the recovered file and say what was kept and what was dropped."""
    from beaconswarm.recordings.recover import recover

    broken, fixed = Path(args.file), Path(args.output)
    try:
        result = recover(broken, fixed)
    except OSError as exc:
        # FileExistsError (the output is never overwritten) and permission errors are the user's
        # to fix, but the CLI maps only the FileNotFoundError family to exit code 2
        raise UsageError(str(exc)) from None
    if result["truncated"]:
        tail = "the tail was cut off: the incomplete chunk after them was dropped"
    else:
        tail = "the rest of the file was intact" if result["dropped"] else "the file was complete"
    print(f"recovered {result['messages']} messages in {result['chunks']} complete chunks "
          f"from {broken} into {fixed}; {tail}")
    for line in _losses(result):
        print(line)
    if not result["messages"]:
        print(f"swarm recover: no message could be recovered from {broken}", file=sys.stderr)
        return EXIT_NOTHING
    return 0


def _losses(result: dict) -> list[str]:
    """One line per dropped chunk or unreadable region, and for messages that lost their channel."""
    lines = []
    for drop in result["dropped"]:
        if drop["chunk"] is not None:
            place = f"chunk {drop['chunk']} at byte {drop['offset']}"
        else:
            place = f"bytes {drop['offset']}-{drop['end']}" if "end" in drop else f"the record at byte {drop['offset']}"
        lines.append(f"dropped {place}: {drop['reason']}")
    if result["orphaned"]:
        lines.append(f"dropped {result['orphaned']} messages whose channel was defined only in a dropped chunk")
    return lines + [f"note: {note}" for note in result["notes"]]
