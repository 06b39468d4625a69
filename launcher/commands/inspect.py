"""``swarm inspect FILE [--json] [--digest] [--check]``: summarize or validate a recording."""

from __future__ import annotations

import argparse
from pathlib import Path

from launcher.errors import UsageError

#: Exit code of ``--check`` for a file with problems (the CLI's code for bad input).
EXIT_DAMAGED = 2


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("inspect", help="summarize an MCAP recording")
    parser.add_argument("file", type=Path, help="MCAP recording")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--json", action="store_true", help="print one JSON object")
    group.add_argument("--digest", action="store_true", help="print only the content digest")
    parser.add_argument("--check", action="store_true",
                        help="validate every record, chunk CRC, index and the summary; list every problem "
                             "(exit code 0: intact, 2: damaged)")
    parser.set_defaults(func=_inspect)


def _inspect(args: argparse.Namespace) -> int:
    """Print the summary (``--json``: one JSON object; ``--digest``: only the content digest;
    ``--check``: the integrity report)."""
    import json

    from recordings.digest import digest
    from recordings.errors import RecordingError
    from recordings.check import check, format_check
    from recordings.inspect import format_summary, summarize

    path = Path(args.file)
    if args.check and args.digest:
        raise UsageError("--check and --digest cannot be combined")
    try:
        if args.check:
            result = check(path)
            print(json.dumps(result, indent=2) if args.json else format_check(result))
            return 0 if result["ok"] else EXIT_DAMAGED
        if args.digest:
            print(digest(path))
            return 0
        summary = summarize(path)
    except RecordingError:
        raise  # names the file already; the CLI reports every ValueError with exit code 2
    except (ValueError, OSError) as exc:
        # e.g. a permission error, which the CLI would show as a traceback; the file must be named
        raise UsageError(str(exc) if str(path) in str(exc) else f"{path}: {exc}") from None
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0
