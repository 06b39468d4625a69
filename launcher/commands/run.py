"""``swarm demo`` and ``swarm run SCENARIO.toml``: launch a swarm and record it to MCAP."""

from __future__ import annotations

import argparse
from pathlib import Path

from launcher.commands.arguments import positive_float, seed


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None, help="MCAP file to write, replaced if it exists (default: out/<scenario>-seed<N>.mcap)")
    parser.add_argument("--seed", type=seed, default=None, help="run seed (default: the scenario's)")
    parser.add_argument("--duration", type=positive_float, default=None, help="simulated seconds (default: the scenario's)")
    parser.add_argument("--realtime", action="store_true", help="pace ticks to the wall clock")
    parser.add_argument("--connect", default=None, metavar="ENDPOINT", help="use an existing Zenoh router (e.g. tcp/127.0.0.1:7447)")


def register(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser("demo", help="run the embedded default scenario and record it")
    _common(demo)
    demo.set_defaults(func=_demo)
    run = subparsers.add_parser("run", help="run a scenario file and record it")
    run.add_argument("scenario", type=Path, help="scenario TOML file")
    _common(run)
    run.set_defaults(func=_run)


def _demo(args: argparse.Namespace) -> int:
    from launcher import runner

    return runner.demo(args)


def _run(args: argparse.Namespace) -> int:
    from launcher import runner

    return runner.run(args)
