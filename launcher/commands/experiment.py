"""``swarm experiment {localization,deployment,coverage,thesis}``: the thesis's experiments
(``thesis``: all three, then the reproduction report, :mod:`launcher.reproduction`).

Each experiment module exposes ``run(out: Path, seed: int, **options) -> dict`` (writes
``out/metrics.json`` and PNG figures, returns the metrics) and ``format_table(metrics) -> str``.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from launcher.commands.arguments import positive_int, seed

EXPERIMENTS = {
    "localization": "agents.localization.experiment",
    "deployment": "agents.deployment.experiment",
    "coverage": "agents.coverage.experiment",
    "thesis": "launcher.reproduction",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("experiment", help="reproduce one of the thesis's experiments")
    inner = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    inner.required = True
    for name in EXPERIMENTS:
        sub = inner.add_parser(name, help=f"the {name} experiment")
        sub.add_argument("--out", type=Path, default=Path("out") / name, help=f"output folder (default: out/{name}/)")
        sub.add_argument("--seed", type=seed, default=0, help="random seed (default: 0)")
        if name == "localization":
            sub.add_argument("--runs", type=positive_int, default=100, help="Monte Carlo runs (default: 100)")
        if name == "thesis":
            sub.add_argument("--quick", action="store_true", help="small sizes: a smoke test, not the thesis's numbers")
        sub.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import contextlib
    import sys
    import time

    module = importlib.import_module(EXPERIMENTS[args.experiment])
    options = {"runs": args.runs} if args.experiment == "localization" else {"quick": args.quick} if args.experiment == "thesis" else {}
    what = f"swarm experiment {args.experiment} (seed {args.seed}) into {args.out}/"
    started = time.monotonic()
    if sys.stderr.isatty():  # a spinner with the elapsed time; a plain line otherwise (logs, CI)
        from rich.console import Console

        working = Console(file=sys.stderr).status(f"{what}: running")
    else:
        print(f"{what}: running", file=sys.stderr, flush=True)
        working = contextlib.nullcontext()
    with working:
        metrics = module.run(out=args.out, seed=args.seed, **options)
    print(module.format_table(metrics))
    figures = sorted(Path(args.out).glob(getattr(module, "FIGURES_GLOB", "*.png")))
    print(f"metrics: {Path(args.out) / getattr(module, 'METRICS_FILE', 'metrics.json')}")
    print(f"figures ({len(figures)}): " + (", ".join(str(f) for f in figures) or "none"))
    print(f"done in {time.monotonic() - started:.1f} s", file=sys.stderr)
    return 0
