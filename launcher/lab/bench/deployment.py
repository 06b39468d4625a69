"""``swarm bench deployment``: one candidate design, and the distributed growth beside the library's.

Two parts, measured in one invocation:

- the design (``launcher.lab.bench._design``): one Algorithm 4/5 candidate, coarse-to-fine, against
  brute-force lattices and the thesis's full variance map, and against one beacon tick;
- the growth: ``launcher/scenarios/deploy.toml`` (3 anchors, unit square, thesis parameters,
  Bernoulli 20 % loss) run over the bus — every beacon its own process on Zenoh — and in one
  process (same digest), beside the library's sequential growth (``agents.deployment.growth``,
  Algorithm 5, the same anchors and loss) in this process: wall seconds, radio messages, RTF,
  beacons and the placement quality of each, all from the recordings (``recordings.deployment``).

``--quick`` skips the multi-process run and uses small design lattices.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from beaconswarm.launcher.lab.bench import _design as design_bench
from beaconswarm.agents.deployment.growth import Config, grow
from beaconswarm.launcher.progress import run_progress
from beaconswarm.launcher.scenarios import example


def _quality(d: dict[str, Any]) -> dict[str, Any]:
    keys = ("beacons", "placed", "fraction_below_threshold", "mean_variance", "covered", "max_hops",
            "beacon_rms_error", "agreements", "disagreements", "withdrawn", "offers_sent", "min_distance")
    return {k: d[k] for k in keys}


def library_config(s) -> Config:
    """The library's growth (``agents.deployment.growth``) for a ``[deployment]`` scenario ``s``:
    its anchors, their variance, d_max, threshold, sampling, budget and Bernoulli loss."""
    d = s.deployment
    return Config(anchors=tuple(b.position for b in s.beacons), beacon_var=s.beacons[0].variance, d_max=d.d_max,
                  threshold=d.threshold, per_side=d.per_side, budget=len(s.beacons) + d.budget,
                  loss=s.radio.loss.p if hasattr(s.radio.loss, "p") else 0.0)


def growth(quick: bool = False) -> dict[str, Any]:
    """The distributed growth over the bus and in one process, and the library's, side by side."""
    from beaconswarm.launcher import runner
    from beaconswarm.launcher.inproc import execute_inproc
    from beaconswarm.recordings import inspect

    s = example("deploy")
    d = s.deployment
    assert d is not None
    out: dict[str, Any] = {"scenario": "deploy", "seed": s.seed}
    with tempfile.TemporaryDirectory() as tmp:
        runs = [("inproc", execute_inproc)] + ([] if quick else [("processes", runner.execute)])
        for name, execute in runs:
            with run_progress(s.dt, f"bench deployment: deploy.toml, {name}") as shown:
                result = execute(s, Path(tmp) / f"{name}.mcap", progress=shown)
            summary = inspect.summarize(Path(result.path))
            out[name] = {
                "wall_s": result.wall_s, "sim_s": summary["sim_seconds"], "rtf": summary["sim_seconds"] / result.wall_s,
                "processes": len([a for a in summary["agents"] if a["kind"] == "beacon"]),
                "radio_sent": summary["radio"]["sent"], "radio_delivered": summary["radio"]["delivered"],
                "messages": summary["messages"], "digest": summary["digest"], **_quality(summary["deployment"]),
            }
    if "processes" in out:
        out["same_digest"] = out["processes"]["digest"] == out["inproc"]["digest"]
    cfg = library_config(s)
    t0 = time.perf_counter()
    g = grow(f"algorithm{d.algorithm}", cfg, s.seed)
    wall = time.perf_counter() - t0
    m = g.metrics(cfg, cfg.validated())
    out["library"] = {"wall_s": wall, "beacons": m["beacons"], "placed": len(g.steps),
                      "fraction_below_threshold": m[f"fraction_below_{cfg.threshold:g}"], "mean_variance": m["mean_variance"],
                      "covered": m["covered"], "max_hops": m["max_hops"],
                      "consensus_ticks": sum(step.consensus_ticks for step in g.steps)}
    dist = out["processes" if "processes" in out else "inproc"]
    out["beacons_ratio"] = dist["placed"] / max(out["library"]["placed"], 1)
    out["fraction_difference"] = dist["fraction_below_threshold"] - out["library"]["fraction_below_threshold"]
    return out


def run(quick: bool = False) -> dict[str, Any]:
    """Both parts (module doc); JSON-ready."""
    return {"design": design_bench.run(quick=quick), "growth": growth(quick)}


def format_table(result: dict[str, Any]) -> str:
    g = result["growth"]
    lines = [design_bench.format_table(result["design"]), "",
             f"growth of launcher/scenarios/deploy.toml (seed {g['seed']}): 3 anchors -> a covered unit square",
             f"{'':<11} {'wall s':>7} {'sim s':>6} {'rtf':>6} {'beacons':>8} {'placed':>7} {'radio sent':>11} "
             f"{'below 0.1':>10} {'mean var':>9} {'covered':>8} {'hops':>5} {'rms err m':>10}"]
    for name in ("processes", "inproc"):
        if name in g:
            r = g[name]
            lines.append(
                f"{name:<11} {r['wall_s']:>7.1f} {r['sim_s']:>6.1f} {r['rtf']:>6.2f} {r['beacons']:>8d} {r['placed']:>7d} "
                f"{r['radio_sent']:>11d} {r['fraction_below_threshold']:>10.3f} {r['mean_variance']:>9.4f} "
                f"{r['covered']:>8.3f} {r['max_hops']:>5d} {r['beacon_rms_error']:>10.4f}")
    lib = g["library"]
    lines.append(
        f"{'library':<11} {lib['wall_s']:>7.1f} {'-':>6} {'-':>6} {lib['beacons']:>8d} {lib['placed']:>7d} {'-':>11} "
        f"{lib['fraction_below_threshold']:>10.3f} {lib['mean_variance']:>9.4f} {lib['covered']:>8.3f} {lib['max_hops']:>5d} {'-':>10}")
    lines.append(f"distributed / library: {g['beacons_ratio']:.2f}x the beacons placed, "
                 f"fraction below 0.1 m^2 {g['fraction_difference']:+.3f}"
                 + (f"; same digest in processes and in one process: {'yes' if g['same_digest'] else 'NO'}" if "same_digest" in g else ""))
    return "\n".join(lines)
