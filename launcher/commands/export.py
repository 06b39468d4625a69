"""``swarm export --foxglove IN OUT``: a copy of a recording ready for Foxglove (the recording is
only read; see :mod:`recordings.foxglove`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaconswarm.launcher.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export", help="write a copy of a recording for a viewer (--foxglove: 3D scene, paths, log)")
    parser.add_argument("input", type=Path, help="MCAP recording (left untouched)")
    parser.add_argument("output", type=Path, help="MCAP file to write (replaced if it exists)")
    parser.add_argument("--foxglove", action="store_true",
                        help="Foxglove-ready: every message copied, plus /scene, /poses/<robot>, "
                             "/truth/<robot>, /tf and /log on Foxglove's schemas; time is simulated "
                             "time from 2023-11-14T22:13:20Z")
    parser.add_argument("--json", action="store_true", help="print what was written as one JSON object")
    parser.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    import json

    from beaconswarm.recordings.errors import RecordingError
    from beaconswarm.recordings.foxglove import export

    src, dst = Path(args.input), Path(args.output)
    if not args.foxglove:
        raise UsageError("choose the export format: --foxglove (the only one so far)")
    try:
        if dst.exists() and src.exists() and dst.resolve() == src.resolve():
            raise UsageError(f"{dst}: the output is the input recording; choose another file")
        if dst.is_dir():
            raise UsageError(f"{dst}: is a directory; give the output file's name")
        result = export(src, dst)
    except RecordingError:
        raise  # names the file already; the CLI reports every ValueError with exit code 2
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc) if str(src) in str(exc) or str(dst) in str(exc) else f"{src}: {exc}") from None
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{dst}: {result['copied']} messages copied, {result['scenes']} scenes, "
              f"{sum(result['topics'].values())} visual messages on {len(result['topics'])} topics")
    return 0
