"""``swarm inspect FILE [--json] [--digest]``: summarize a recording."""

from __future__ import annotations

import argparse
from pathlib import Path

from launcher.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("inspect", help="summarize an MCAP recording")
    parser.add_argument("file", type=Path, help="MCAP recording")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--json", action="store_true", help="print one JSON object")
    group.add_argument("--digest", action="store_true", help="print only the content digest")
    parser.set_defaults(func=_inspect)


def _inspect(args: argparse.Namespace) -> int:
    """Print the summary (``--json``: one JSON object; ``--digest``: only the content digest)."""
    import json

    from recordings.digest import digest
    from recordings.errors import RecordingError
    from recordings.inspect import format_summary, summarize

    path = Path(args.file)
    try:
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
