"""``swarm bench {localization,deployment,coverage,swarm,floor,replay,sweep,kernels}``: benchmarks.

A benchmark prints ratios measured side by side in one run (never a timed test). Each bench
module exposes ``run(**options) -> dict`` and ``format_table(result) -> str``.
"""

from __future__ import annotations

import argparse
import importlib
import json

from launcher.commands.arguments import positive_float, positive_int, topologies

BENCHES = {
    "localization": "agents.localization.bench",
    "deployment": "launcher.bench_deployment",
    "coverage": "launcher.bench_coverage",
    "swarm": "launcher.bench_swarm",
    "floor": "launcher.bench_floor",
    "replay": "launcher.bench_replay",
    "sweep": "launcher.bench_sweep",
    "kernels": "launcher.bench_kernels",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print measured ratios")
    inner = parser.add_subparsers(dest="bench", metavar="BENCH")
    inner.required = True
    for name in BENCHES:
        sub = inner.add_parser(name, help=f"the {name} benchmark")
        sub.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
        sub.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
        if name in ("swarm", "floor", "kernels"):
            default = {"swarm": 100, "floor": 1000, "kernels": 300}[name]
            sub.add_argument("--agents", type=positive_int, default=default, help=f"number of agents (default: {default})")
        if name == "floor":
            sub.add_argument("--active", type=positive_int, default=None,
                             help="agents that answer each tick, the others only hold a session (default: all)")
        if name == "swarm":
            sub.add_argument("--inproc", action="store_true", help="also run it in one process: RTF side by side, same digest")
            sub.add_argument("--duration", type=positive_float, default=None, help="simulated seconds (default: 30; 2 with --quick)")
            sub.add_argument("--hosts", type=positive_int, default=None,
                             help="also run it across N hosts made of network namespaces on this machine (root): side by side")
            sub.add_argument("--topology", type=topologies, default=["star"], metavar="T[,T...]",
                             help="with --hosts: how the hosts' routers link, one run across hosts each (star, line, mesh; default star)")
            sub.add_argument("--tls", action="store_true",
                             help="with --hosts: each run across hosts once more with the routers' links over mutual TLS, side by side")
            sub.add_argument("--propagation", action="store_true",
                             help="also run it with path loss and shadowing instead of the range disk: RTF side by side")
            sub.add_argument("--no-open-run", dest="access", action="store_false",
                             help="skip the second run without authentication and ACL (their cost, side by side)")
        if name == "sweep":
            sub.add_argument("--jobs", type=positive_int, default=2, help="jobs of the --inproc leg (default: 2, at most the cores)")
        sub.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(BENCHES[args.bench])
    options = {"quick": args.quick}
    if args.bench == "swarm":
        options.update(agents=args.agents, inproc=args.inproc, duration=args.duration, access=args.access, hosts=args.hosts,
                       topologies=args.topology, tls=args.tls, propagation=args.propagation)
    elif args.bench == "floor":
        options.update(agents=args.agents, active=args.active)
    elif args.bench == "kernels":
        options.update(agents=args.agents)
    elif args.bench == "sweep":
        options.update(jobs=args.jobs)
    result = module.run(**options)
    print(json.dumps(result, indent=2) if args.json else module.format_table(result))
    return 0
