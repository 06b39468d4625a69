"""``swarm sweep SCENARIO --seeds A..B --set KEY=V1,V2 ...``: Monte Carlo sweeps over seeds and
scenario parameters (:mod:`launcher.lab.sweep`): every run recorded and summarized, one table, the
mean and 95 % confidence interval of every metric per setting, resumable after an interrupt."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from beaconswarm.launcher.commands.arguments import positive_int

#: Exit codes (as ``swarm run``'s): 0 every run completed cleanly, 1 a run failed or had a
#: problem (listed on stderr; run the same command again to retry it), 2 bad input (nothing
#: run), 130 a signal stopped it (the finished runs are kept: the same command resumes).
EXIT_FAILED = 1
EXIT_SIGNAL = 130


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sweep", help="run a scenario over seeds and parameter values: a table, means and 95%% CIs, plots",
        description="Run SCENARIO once per combination of the --set values and seed; record each run, "
                    "tabulate its metrics (results.csv/json, summary.json) and print per setting each metric's "
                    "n, mean, std and 95 % CI. Started again with the same arguments it runs only what is missing.")
    parser.add_argument("scenario", metavar="SCENARIO", help="a scenario TOML file or a shipped scenario's name (swarm scenarios)")
    parser.add_argument("--seeds", default=None, metavar="A..B|N|N,M,...",
                        help="the seeds: a range A..B (inclusive), one seed or a list (default: the scenario's seed)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1[,V2...]",
                        help="sweep a scenario key (dotted, as in its TOML: radio.loss.p, localization.trigger, "
                             "robots[0].speed_noise, robots[*].speed_noise; robots.count / beacons.count keeps the "
                             "first N: a team-size sweep) over TOML values; repeatable: the runs "
                             "are the product of all the values and the seeds")
    parser.add_argument("--jobs", type=positive_int, default=1, metavar="K", help="runs at once, at most the cores (default: 1)")
    parser.add_argument("--inproc", action="store_true", help="each run in one process (no Zenoh; the same digests)")
    parser.add_argument("--no-record", dest="record", action="store_false",
                        help="keep no recordings (each is deleted once its metrics are read)")
    parser.add_argument("--plot", action="append", default=[], metavar="METRIC",
                        help="write DIR/METRIC.png: its mean and 95%% CI against the first swept key (repeatable)")
    parser.add_argument("--show", action="append", default=[], metavar="METRIC",
                        help="print only these metrics in the table (repeatable; default: all)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="the sweep's folder (default: out/sweep-<scenario>/)")
    parser.set_defaults(func=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    from beaconswarm.launcher.lab import sweep

    s, source, search = sweep.resolve_scenario(args.scenario)
    seeds = sweep.parse_seeds(args.seeds) if args.seeds is not None else (s.seed,)
    sets = [sweep.parse_set(text) for text in args.sets]
    metrics = [sweep.check_metric(m) for m in args.plot]
    if args.jobs > sweep.cores():
        from beaconswarm.launcher.errors import UsageError

        raise UsageError(f"--jobs: {args.jobs}: this machine runs at most {sweep.cores()} jobs at once (its cores)")
    p = sweep.plan(s, sets, seeds, source=source, search=search)  # every run validated: nothing starts otherwise
    out = args.out if args.out is not None else Path("out") / f"sweep-{s.name}"
    where = "in one process each" if args.inproc else "one process per agent"
    print(f"swarm sweep: {s.name}: {len(p.settings)} settings x {len(p.seeds)} seeds = {len(p.runs)} runs, "
          f"{args.jobs} at a time, {where}, into {out}/", file=sys.stderr, flush=True)
    outcome = sweep.execute_sweep(p, out, jobs=args.jobs, inproc=args.inproc, record=args.record)
    if outcome.interrupted:
        print(f"swarm sweep: interrupted: {len(outcome.rows)} of {len(p.runs)} runs done, kept in {out / sweep.RUNS_FILE}; "
              "the same command runs the rest", file=sys.stderr)
        return EXIT_SIGNAL
    summary, written = sweep.write_results(p, outcome.rows, out)
    print(sweep.format_summary(summary, args.show))
    for metric in metrics:
        png = sweep.plot(summary, metric, sweep.plot_path(out, metric))
        if png is None:
            print(f"swarm sweep: warning: --plot {metric}: no run has this metric; no plot", file=sys.stderr)
        else:
            written.append(png)
    print(f"ran {outcome.ran}, skipped {outcome.skipped} (already in {out / sweep.RUNS_FILE}), failed {len(outcome.failed)}")
    print("wrote " + ", ".join(str(path) for path in written))
    for name, why in [*outcome.failed, *outcome.problems]:
        print(f"swarm sweep: {name}: {why}", file=sys.stderr)
    return EXIT_FAILED if outcome.failed or outcome.problems else 0
