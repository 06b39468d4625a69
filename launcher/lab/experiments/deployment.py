"""`swarm experiment deployment`: grow beacon networks with each strategy (thesis Sec. 6.2).

From 3 anchors in the unit square with d_MAX = 0.25 m, every strategy of `growth` adds beacons
until Omega is covered (or the budget is spent). Reported per strategy at that point; then
again with every strategy grown to the same number of beacons as Algorithm 5 needed
("matched"). Also: closest vs best triplet selection on the triangle grid (Fig. 51), the
candidates' distance to their triplet's singular lines and circle (Fig. 54), the consensus
under message loss, and how beacon uncertainty grows with hops from the anchors.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from beaconswarm.agents.deployment import consensus as cons
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.design import circle_distance, line_distance
from beaconswarm.agents.deployment.growth import STRATEGIES, Config, grow, measure
from beaconswarm.agents.deployment.network import Network, self_localize
from beaconswarm.agents.deployment.quality import point_variance

def run(out: Path, seed: int, per_side: int = P.GRID_POINTS, budget: int = P.BUDGET, figures: bool = True) -> dict:
    """Run the experiment, write `out/metrics.json` and PNG figures, return the metrics."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = Config(per_side=per_side, budget=budget)
    polygon = cfg.validated()
    key = f"fraction_below_{cfg.threshold:g}"

    first = {s: grow(s, cfg, seed + i, keep_history=s == "algorithm5") for i, s in enumerate(STRATEGIES)}
    strategies = {s: _clean(g.metrics(cfg, polygon)) for s, g in first.items()}
    n_match = len(first["algorithm5"].network)
    matched = {}
    grown = {}
    for i, s in enumerate(STRATEGIES):
        g = first[s] if len(first[s].network) >= n_match else grow(s, cfg, seed + i, min_beacons=n_match)
        grown[s] = g
        matched[s] = _clean(g.at(n_match))

    metrics = {
        "strategies": strategies,
        "matched": {"beacons": n_match, "strategies": matched},
        "selection": _selection(first["triangle_grid"], cfg, polygon),
        "candidates": _candidates(first, cfg),
        "consensus": _consensus(seed),
        "hops": _hops(first, cfg, seed),
        "parameters": {
            "d_max": cfg.d_max, "beacon_var": cfg.beacon_var, "bearing_var": cfg.bearing_var,
            "self_range": cfg.self_range, "separation": cfg.separation, "per_side": cfg.per_side,
            "budget": cfg.budget, "threshold": cfg.threshold, "cap": cfg.cap, "seed": seed,
            "variance": "(var_x + var_y) / 2, m^2",
        },
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False))
    if figures:
        from beaconswarm.launcher.lab.figures import deployment as fig

        fig.variance_maps(out / "variance_maps.png", first, cfg, polygon)
        fig.growth_steps(out / "algorithm5_steps.png", first["algorithm5"], cfg, polygon)
        fig.quality_vs_beacons(out / "quality_vs_beacons.png", grown, key)
        fig.consensus_traces(out / "consensus_traces.png", seed)
        fig.selection(out / "selection.png", first["triangle_grid"], cfg, polygon)
        fig.hops(out / "hops.png", first, metrics["hops"]["monte_carlo_algorithm5"])
    return metrics


def _clean(d):
    """JSON-safe: inf/NaN become None (an uncovered Omega has U = inf)."""
    if isinstance(d, dict):
        return {k: _clean(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_clean(v) for v in d]
    if isinstance(d, float) and not math.isfinite(d):
        return None
    return d


def _selection(g, cfg: Config, polygon) -> dict:
    """The triangle grid as an a-priori pattern (Figs. 50-51: every beacon surveyed with sigma_B^2)
    with the "best" and the "closest" triplet rule."""
    net = g.network
    out = {}
    for rule in ("best", "closest"):
        v = point_variance(g.points, net.positions, cfg.beacon_var, cfg.bearing_var, cfg.d_max, rule=rule)
        out[rule] = _clean(measure(net, v, cfg, polygon))
    return out


def _candidates(first, cfg: Config) -> dict:
    """Fig. 54: the candidates' distance to their designing triplet's singular lines and circle."""
    out = {}
    for s in ("algorithm4", "algorithm5"):
        net = first[s].network
        lines, circles, split = [], [], []
        for st in first[s].steps:
            tri = net.positions[list(st.triplet)]
            for p in [st.position, *st.candidates]:
                lines.append(line_distance(p, tri))
                circles.append(circle_distance(p, tri))
            split.append(float(np.linalg.norm(st.candidates[0] - st.candidates[1])))
        out[s] = {
            "designs": len(first[s].steps),
            "min_distance_to_lines": min(lines),
            "min_distance_to_circle": min(circles),
            "max_designer_disagreement": max(split),
            "mean_consensus_ticks": float(np.mean([st.consensus_ticks for st in first[s].steps])),
        }
    return out


def consensus_runs(loss: float, rng, trials: int = P.CONSENSUS_TRIALS) -> dict:
    """Acknowledged agreement vs plain averaging between two designers over a lossy link."""
    gaps, ticks, sent, naive_off = [], [], [], []
    for _ in range(trials):
        a, b = rng.random(2), rng.random(2)
        mean = 0.5 * (a + b)
        states, trace, n = cons.simulate([cons.start(0, 1, a), cons.start(1, 0, b)], cons.step, loss, rng, P.CONSENSUS_TICKS)
        gaps.append(float(np.max(np.abs(trace[-1, 0] - trace[-1, 1]))))
        gaps.append(float(np.max(np.abs(trace[-1, 0] - mean))))
        ticks.append(len(trace) - 1)
        sent.append(n)
        naive = [cons.NaiveState(0, 1, tuple(a)), cons.NaiveState(1, 0, tuple(b))]
        _, ntrace, _ = cons.simulate(naive, cons.naive_step, loss, rng, 40)
        naive_off.append(float(np.linalg.norm(ntrace[-1].mean(axis=0) - mean)))
    return {
        "trials": trials,
        "max_disagreement": max(gaps[0::2]),
        "max_error_from_average": max(gaps[1::2]),
        "mean_ticks": float(np.mean(ticks)),
        "max_ticks": int(np.max(ticks)),
        "mean_messages": float(np.mean(sent)),
        "naive_mean_error_from_average": float(np.mean(naive_off)),
    }


def _consensus(seed: int) -> dict:
    rng = np.random.default_rng(seed + 1000)
    return {f"{p:g}": consensus_runs(p, rng) for p in P.CONSENSUS_LOSS}


def hop_table(net: Network) -> dict:
    """Mean and max of the beacons' own predicted variance per hop count."""
    v = net.variance()
    return {
        str(h): {"beacons": int(np.sum(net.hops == h)), "mean_variance": float(np.mean(v[net.hops == h])),
                 "max_variance": float(np.max(v[net.hops == h]))}
        for h in np.unique(net.hops)
    }


def monte_carlo_hops(net: Network, cfg: Config, rng, runs: int = P.HOP_RUNS) -> dict:
    """Re-deploy the network's beacons `runs` times with noisy anchors and bearings.

    Anchors' beliefs are drawn from N(truth, sigma_B^2 I); each later beacon triangulates from
    its recorded parents' beliefs (`self_localize`). Per hop: the first-order prediction carried
    by the network (beacons treated as independent), the empirical mean squared error
    (|e|^2 / 2, comparable to (var_x + var_y) / 2), the norm of the mean error (bias) and the
    median error.
    """
    n = len(net)
    belief = np.empty((runs, n, 2))
    anchors = net.hops == 0
    belief[:, anchors] = net.positions[anchors] + rng.normal(0.0, math.sqrt(cfg.beacon_var), (runs, anchors.sum(), 2))
    for k in np.flatnonzero(~anchors):
        par = net.parents[k]
        b, _ = self_localize(
            np.broadcast_to(net.positions[k], (runs, 2)), net.positions[par], belief[:, par],
            net.covariances[par], cfg.bearing_var, rng,
        )
        belief[:, k] = b
    err = belief - net.positions
    mse = 0.5 * np.nanmean(np.sum(err**2, axis=-1), axis=0)
    bias = np.linalg.norm(np.nanmean(err, axis=0), axis=-1)
    med = np.nanmedian(np.linalg.norm(err, axis=-1), axis=0)
    pred = net.variance()

    def at(h, x):
        return float(np.mean(x[net.hops == h]))

    return {
        str(h): {"predicted": at(h, pred), "empirical_mse": at(h, mse), "bias_m": at(h, bias), "median_error_m": at(h, med)}
        for h in np.unique(net.hops)
    }


def _hops(first, cfg: Config, seed: int) -> dict:
    out = {s: hop_table(g.network) for s, g in first.items()}
    out["monte_carlo_algorithm5"] = monte_carlo_hops(first["algorithm5"].network, cfg, np.random.default_rng(seed + 2000))
    return _clean(out)


def format_table(metrics: dict) -> str:
    """The strategies' metrics as a text table (then the matched comparison and consensus)."""
    key = next(k for k in next(iter(metrics["strategies"].values())) if k.startswith("fraction_below"))

    def rows(block):
        lines = [f"{'strategy':<14} {'beacons':>7} {'U m^2':>10} {'mean m^2':>9} {key:>18} {'covered':>8} {'hops':>5}"]
        for name, m in block.items():
            u = "inf" if m["U"] is None else f"{m['U']:.3g}"
            lines.append(
                f"{name:<14} {m['beacons']:>7d} {u:>10} {m['mean_variance']:>9.4f} {m[key]:>18.4f} {m['covered']:>8.4f} {m['max_hops']:>5d}"
            )
        return lines

    out = ["until covered (or budget):", *rows(metrics["strategies"])]
    out += ["", f"all with {metrics['matched']['beacons']} beacons:", *rows(metrics["matched"]["strategies"])]
    out += ["", f"{'loss':>5} {'max |xA-xB|':>12} {'mean ticks':>10} {'naive error':>12}"]
    for p, c in metrics["consensus"].items():
        out.append(f"{p:>5} {c['max_disagreement']:>12.3g} {c['mean_ticks']:>10.2f} {c['naive_mean_error_from_average']:>12.4f}")
    return "\n".join(out)
