"""``swarm report FILE -o report.html``: one self-contained HTML page about a recording."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaconswarm.launcher.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("report", help="write one self-contained HTML page about a recording (figures embedded)")
    parser.add_argument("file", type=Path, help="MCAP recording")
    parser.add_argument("-o", "--output", type=Path, required=True, help="HTML file to write (replaced if it exists)")
    parser.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from beaconswarm.recordings.report import report

    out = Path(args.output)
    if out.exists() and not out.is_file():
        raise UsageError(f"--output: {out} exists and is not a regular file")
    if not out.parent.is_dir():
        raise UsageError(f"--output: {out.parent} is not a directory")
    result = report(args.file, out)
    print(f"report: {out} ({result['figures']} figures, {result['bytes'] // 1024} KiB)")
    return 0
