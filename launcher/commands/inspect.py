"""``swarm inspect FILE [--json] [--links] [--digest] [--check] [--scenario]``: summarize or validate a recording,
or print the scenario it was recorded from."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaconswarm.launcher.errors import UsageError

#: Exit code of ``--check`` for a file with problems (the CLI's code for bad input).
EXIT_DAMAGED = 2


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("inspect", help="summarize an MCAP recording")
    parser.add_argument("file", type=Path, help="MCAP recording")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--json", action="store_true", help="print one JSON object")
    group.add_argument("--digest", action="store_true", help="print only the content digest")
    group.add_argument("--scenario", action="store_true",
                       help="print the scenario TOML attached to the recording (replayable with `swarm run`)")
    parser.add_argument("--links", action="store_true",
                        help="also print the per-link table: sent, delivered, dropped by reason, mean latency (ticks), "
                             "bits, for every directed link that carried anything (in --json: always, key \"links\")")
    parser.add_argument("--check", action="store_true",
                        help="validate every record, chunk CRC, index and the summary; list every problem "
                             "(exit code 0: intact, 2: damaged)")
    parser.set_defaults(func=_inspect)


def _inspect(args: argparse.Namespace) -> int:
    """Print the summary (``--json``: one JSON object; ``--digest``: only the content digest;
    ``--check``: the integrity report; ``--scenario``: the attached scenario TOML)."""
    import json

    from beaconswarm.recordings.digest import digest
    from beaconswarm.recordings.errors import RecordingError
    from beaconswarm.recordings.check import check, format_check
    from beaconswarm.recordings.inspect import format_links, format_summary, summarize

    path = Path(args.file)
    if args.check and args.digest:
        raise UsageError("--check and --digest cannot be combined")
    if args.check and args.scenario:
        raise UsageError("--check and --scenario cannot be combined")
    try:
        if args.scenario:
            print(_scenario_toml(path), end="")
            return 0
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
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        if args.links:
            print(format_links(summary))
    return 0


def _scenario_toml(path: Path) -> str:
    """The recording's ``scenario.toml`` attachment (``UsageError`` if it has none)."""
    from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT
    from beaconswarm.recordings.reader import attachments

    attached = attachments(path)
    if SCENARIO_ATTACHMENT not in attached:
        names = ", ".join(sorted(attached)) or "none"
        raise UsageError(f"{path}: the recording has no {SCENARIO_ATTACHMENT} attachment "
                         f"(its attachments: {names}); was it written by `swarm run`?")
    return attached[SCENARIO_ATTACHMENT].decode("utf-8")
