"""``swarm experiment NAME [options]``: the thesis's experiments of :mod:`launcher.lab.experiments`,
one per module there (``thesis``: all of them, then the reproduction report).

``swarm experiment --help`` lists them without importing one; ``swarm experiment NAME --help``
imports that one and shows its options.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from beaconswarm.launcher.commands.arguments import seed
from beaconswarm.launcher import lab
from beaconswarm.launcher.lab import experiments

def register(subparsers: argparse._SubParsersAction) -> None:
    lab.register(subparsers, "experiment", experiments, "reproduce one of the thesis's experiments")
    subparsers.choices["experiment"].set_defaults(func=_run)


def _common(parser: argparse.ArgumentParser, name: str) -> None:
    parser.add_argument("--out", type=Path, default=Path("out") / name, help=f"output folder (default: out/{name}/)")
    parser.add_argument("--seed", type=seed, default=0, help="random seed (default: 0)")


def parser_for(name: str) -> tuple[argparse.ArgumentParser, object]:
    """The option parser of experiment ``name`` and its module."""
    return lab.parser_for("experiment", experiments, name, _common)


def _run(args: argparse.Namespace) -> int:
    import contextlib
    import sys
    import time

    parser, module = parser_for(args.entry)
    options = vars(parser.parse_args(args.options))
    out = options["out"]
    what = f"swarm experiment {args.entry} (seed {options['seed']}) into {out}/"
    started = time.monotonic()
    if sys.stderr.isatty():  # a spinner with the elapsed time; a plain line otherwise (logs, CI)
        from rich.console import Console

        working = Console(file=sys.stderr).status(f"{what}: running")
    else:
        print(f"{what}: running", file=sys.stderr, flush=True)
        working = contextlib.nullcontext()
    with working:
        metrics = module.run(**options)
    print(module.format_table(metrics))
    figures = sorted(Path(out).glob(getattr(module, "FIGURES_GLOB", "*.png")))
    print(f"metrics: {Path(out) / getattr(module, 'METRICS_FILE', 'metrics.json')}")
    print(f"figures ({len(figures)}): " + (", ".join(str(f) for f in figures) or "none"))
    print(f"done in {time.monotonic() - started:.1f} s", file=sys.stderr)
    return 0
