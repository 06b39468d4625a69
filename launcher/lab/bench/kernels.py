"""``swarm bench kernels``: what the pin of numpy's kernels (:mod:`bus.cpu`) costs.

The same runs, side by side, in fresh interpreters with the pin (numpy's baseline kernels, the
default) and without it (``BEACONSWARM_NUMPY_KERNELS=native``: whatever this CPU dispatches to),
alternating the two, best of ``repeats`` each: the bench swarm in one process and over one process
per agent, ``deploy`` and ``coverage`` in one process. Ratios are pinned over native wall time
(> 1: the pin costs). The digests say whether this CPU's own kernels would have recorded another run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from typing import Any

#: Run in each fresh interpreter: one workload, its wall and CPU seconds, its digest.
_CHILD = r"""
import json, os, sys, tempfile, time
from pathlib import Path
from beaconswarm.bus import cpu
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.scenarios import sized
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.launcher.runner import execute
from beaconswarm.agents import scenario as scn
from beaconswarm.recordings import digest
name, agents, duration = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
if name.startswith("swarm"):
    s = sized.swarm_scenario(agents, duration)
else:
    s = scn.with_overrides(scenarios.example(name), duration=duration)
run = execute if name == "swarm-processes" else execute_inproc
with tempfile.TemporaryDirectory(prefix="swarm-bench-kernels-") as tmp:
    out = Path(tmp) / "run.mcap"
    t0, c0 = time.perf_counter(), os.times()
    result = run(s, out)
    t1, c1 = time.perf_counter(), os.times()
    cpu_s = (c1.user + c1.system + c1.children_user + c1.children_system) - (c0.user + c0.system + c0.children_user + c0.children_system)
    print(json.dumps({"wall_s": t1 - t0, "cpu_s": cpu_s, "rtf": result.rtf, "digest": digest.digest(out), "kernels": cpu.kernels(children=name == "swarm-processes")}))
"""


def _workloads(quick: bool, agents: int) -> list[tuple[str, int, float]]:
    if quick:
        return [("swarm-inproc", 20, 2.0), ("swarm-processes", 10, 2.0), ("deploy", 0, 2.0)]
    return [("swarm-inproc", agents, 10.0), ("swarm-processes", agents, 10.0), ("deploy", 0, 6.0), ("coverage", 0, 20.0)]


def _once(name: str, agents: int, duration: float, native: bool) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_ENABLE_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES")}
    env.pop("BEACONSWARM_NUMPY_KERNELS", None)
    if native:
        env["BEACONSWARM_NUMPY_KERNELS"] = "native"
    done = subprocess.run([sys.executable, "-c", _CHILD, name, str(agents), str(duration)], env=env,
                          capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f"bench kernels: {name} ({'native' if native else 'pinned'}) failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm bench kernels``'s options (``run``'s keywords)."""
    from beaconswarm.launcher.commands.arguments import positive_int

    parser.add_argument("--agents", type=positive_int, default=300, help="number of agents (default: 300)")


def run(quick: bool = False, agents: int = 300, repeats: int = 2) -> dict[str, Any]:
    """Each workload ``repeats`` times pinned and native, alternating; the best wall time of each."""
    rows = []
    for name, n, duration in _workloads(quick, agents):
        tries: dict[str, list[dict[str, Any]]] = {"pinned": [], "native": []}
        for _ in range(1 if quick else repeats):
            for side in ("pinned", "native"):
                tries[side].append(_once(name, n, duration, native=side == "native"))
        best = {side: min(t, key=lambda r: r["wall_s"]) for side, t in tries.items()}
        rows.append({"workload": name, "agents": n, "sim_s": duration,
                     "pinned": best["pinned"], "native": best["native"],
                     "wall_ratio": best["pinned"]["wall_s"] / best["native"]["wall_s"],
                     "cpu_ratio": best["pinned"]["cpu_s"] / best["native"]["cpu_s"] if best["native"]["cpu_s"] else None,
                     "same_digest": best["pinned"]["digest"] == best["native"]["digest"]})
    return {"rows": rows, "repeats": 1 if quick else repeats}


def format_table(result: dict[str, Any]) -> str:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="numpy's kernels: pinned (baseline) against this CPU's own (native)")
    for column in ("workload", "kernels pinned / native", "wall s pinned", "wall s native", "pinned / native (wall)",
                   "(CPU)", "RTF pinned", "RTF native", "same digest"):
        table.add_column(column)
    for r in result["rows"]:
        p, n = r["pinned"], r["native"]
        label = r["workload"] + (f" ({r['agents']} agents)" if r["agents"] else "") + f", {r['sim_s']:g} s"
        table.add_row(label, f"{p['kernels']} / {n['kernels']}", f"{p['wall_s']:.2f}", f"{n['wall_s']:.2f}",
                      f"{r['wall_ratio']:.3f}", f"{r['cpu_ratio']:.3f}" if r["cpu_ratio"] else "-",
                      f"{p['rtf']:.2f}", f"{n['rtf']:.2f}", "yes" if r["same_digest"] else "NO")
    console = Console(width=200, record=True, file=open(os.devnull, "w"))
    console.print(table)
    return console.export_text() + f"best of {result['repeats']} alternating runs each, in fresh interpreters"
