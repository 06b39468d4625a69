"""``swarm bench sweep``: one small sweep run twice in one invocation — ``--jobs 1`` (one process
per agent, runs one after another) and ``--jobs 2 --inproc`` (each run in one process, two at a
time) — with both wall times, their ratio and whether every run's digest agrees.

The sweep: the demo, radio loss p in {0.1, 0.3, 0.5} x seeds 1..4, 5 simulated seconds per run
(``quick``: p in {0.1, 0.3} x seeds 1..2, 1 s). Recordings are not kept (``--no-record``).
Wall times include each leg's own start-up (the pool's workers, the runs' routers), not the
forkserver's, which both use and which is started once before either is timed.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

#: (loss values, seeds, simulated seconds) of the sweep, full and ``quick``.
SWEEP = ((0.1, 0.3, 0.5), range(1, 5), 5.0)
QUICK = ((0.1, 0.3), range(1, 3), 1.0)


def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm bench sweep``'s options (``run``'s keywords)."""
    from beaconswarm.launcher.commands.arguments import positive_int

    parser.add_argument("--jobs", type=positive_int, default=2, help="jobs of the --inproc leg (default: 2, at most the cores)")


def run(quick: bool = False, jobs: int = 2) -> dict[str, Any]:
    """Run the sweep with one job over the multi-process runtime, then with ``jobs`` (at most the
    cores) in-process; wall seconds of each, their ratio, and whether their digests agree."""
    from beaconswarm.agents import scenario as scn
    from beaconswarm.launcher import scenarios
    from beaconswarm.launcher.lab import sweep
    from beaconswarm.launcher.supervisor import context

    losses, seeds, duration = QUICK if quick else SWEEP
    base = scn.with_overrides(scenarios.demo(), duration=duration)
    p = sweep.plan(base, [("radio.loss.p", losses)], tuple(seeds), source="launcher/scenarios/demo.toml")
    jobs = max(1, min(jobs, sweep.cores()))
    legs: dict[str, dict[str, Any]] = {}
    context()  # the forkserver both legs fork from: started (and its modules preloaded) untimed
    with tempfile.TemporaryDirectory(prefix="swarm-bench-sweep-") as tmp:
        for name, k, inproc in (("processes", 1, False), ("inproc", jobs, True)):
            t0 = time.monotonic()
            outcome = sweep.execute_sweep(p, Path(tmp) / name, jobs=k, inproc=inproc, record=False, label=f"bench sweep ({name})")
            wall = time.monotonic() - t0
            legs[name] = {"jobs": k, "wall_s": wall, "runs": outcome.ran, "failed": len(outcome.failed),
                          "digests": {(r["setting_id"], r["seed"]): r["digest"] for r in outcome.rows}}
    a, b = legs["processes"], legs["inproc"]
    return {
        "scenario": base.name,
        "runs": len(p.runs),
        "duration": duration,
        "cores": sweep.cores(),
        "load_1min": os.getloadavg()[0],
        "jobs1_processes_s": a["wall_s"],
        "jobs": jobs,
        "inproc_s": b["wall_s"],
        "ratio": a["wall_s"] / b["wall_s"] if b["wall_s"] > 0 else None,
        "failed": a["failed"] + b["failed"],
        "digests_agree": bool(a["digests"]) and a["digests"] == b["digests"],
    }


def format_table(result: dict[str, Any]) -> str:
    rows = [
        ("sweep", f"{result['scenario']}: {result['runs']} runs of {result['duration']:g} simulated s (radio.loss.p x seeds)"),
        ("--jobs 1, one process per agent: wall s", f"{result['jobs1_processes_s']:.2f}"),
        (f"--jobs {result['jobs']} --inproc: wall s", f"{result['inproc_s']:.2f}"),
        ("ratio (jobs 1 / jobs 2 --inproc)", f"{result['ratio']:.1f}x" if result["ratio"] else "-"),
        ("every run's digest the same both ways", "yes" if result["digests_agree"] else "NO"),
        ("runs failed", str(result["failed"])),
        ("machine", f"{result['cores']} cores, load {result['load_1min']:.2f} (1 min average, at the end)"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
