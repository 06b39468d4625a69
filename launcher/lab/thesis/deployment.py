"""The claims of Sec. 6.2, deployment: Figs. 50-55: ``measure_<figure>(ctx)`` and ``judge_<figure>(numbers)``."""

from __future__ import annotations

from beaconswarm.launcher.lab.thesis.claim import ALMOST_ALL, Finding, NEAR, TRIANGLE_PATTERN, number
from beaconswarm.launcher.lab.thesis.context import Context


# Figs. 50-55 ---------------------------------------------------------------------------------


def measure_50(ctx: Context) -> dict:
    sel, strategies = ctx.dep["selection"]["best"], ctx.dep["strategies"]
    key = next(k for k in sel if k.startswith("fraction_below"))
    net = ctx.algorithm5.network
    grid_n = strategies["triangle_grid"]["beacons_for_coverage"]
    pattern = [k for k in TRIANGLE_PATTERN if k in strategies]  # the a-priori grid and its pair-designed growth
    return {
        "fraction_below": sel[key], "threshold": float(key.rpartition("_")[2]), "grid_mean": sel["mean_variance"],
        "grid_beacons": grid_n, "pattern_strategies": pattern,
        "pattern_beacons": min((strategies[k]["beacons_for_coverage"] for k in pattern
                                if strategies[k]["beacons_for_coverage"] is not None), default=None),
        "fewest_other_beacons": min((s["beacons_for_coverage"] for k, s in strategies.items()
                                     if k not in pattern and s["beacons_for_coverage"] is not None), default=None),
        "algorithm5_beacons": len(net), "algorithm5_mean": ctx.surveyed_mean_variance(net.positions),
        "algorithm5_mean_same_count": ctx.surveyed_mean_variance(net.positions[:grid_n]),
        "algorithm5_regrown_matches": len(net) == strategies["algorithm5"]["beacons"],
    }


def judge_50(n: dict) -> Finding:
    ours = (f"triangle grid (every beacon surveyed with sigma_B^2, best triplet): {n['fraction_below']:.1%} below "
            f"{n['threshold']:g} m^2, mean {number(n['grid_mean'], 2)} m^2; the triangle pattern covers with "
            f"{n['pattern_beacons']} beacons ({', '.join(n['pattern_strategies'])}; fewest of the other strategies: "
            f"{n['fewest_other_beacons']}); Algorithm 5's {n['algorithm5_beacons']} beacons surveyed the same way: "
            f"mean {number(n['algorithm5_mean'], 2)} m^2 (its first {n['grid_beacons']}: {number(n['algorithm5_mean_same_count'], 2)})")
    most = n["fraction_below"] >= ALMOST_ALL
    fewest = n["fewest_other_beacons"] is None or (n["pattern_beacons"] or float("inf")) <= n["fewest_other_beacons"]
    least_uncertain = n["grid_mean"] <= n["algorithm5_mean"]
    if most and fewest and least_uncertain:
        return Finding("reproduced", ours, "test: >= 90 % below the threshold, fewest beacons, lowest mean variance")
    parts = [f"below the threshold almost everywhere: {'yes' if most else 'no'}",
             f"minimum density: {'yes' if fewest else 'no'}",
             f"minimum uncertainty: {'yes' if least_uncertain else 'no'}"]
    if least_uncertain:
        return Finding("differs", ours, "; ".join(parts))
    verdict = "corrected" if most and fewest else "differs"
    same_count = n["algorithm5_mean_same_count"] < n["grid_mean"]
    return Finding(verdict, ours, "; ".join(parts) + ". Algorithm 5's deployment has a lower mean variance than the grid"
                   + (" (even with the grid's beacon count)" if same_count else " (with more beacons)")
                   + ", so the grid is " + ("the minimum-density pattern, " if fewest else "")
                   + "not the minimum-uncertainty one: the thesis infers minimum uncertainty from the absence of "
                   "circle artefacts alone, without comparing any other deployment.")


def measure_51(ctx: Context) -> dict:
    sel = ctx.dep["selection"]
    key = next(k for k in sel["best"] if k.startswith("fraction_below"))
    border, total = ctx.border_beacons
    return {"border_beacons": border, "beacons": total,
            "best": {"mean": sel["best"]["mean_variance"], "fraction_below": sel["best"][key]},
            "closest": {"mean": sel["closest"]["mean_variance"], "fraction_below": sel["closest"][key]}}


def judge_51(n: dict) -> Finding:
    b, c = n["best"], n["closest"]
    ours = (f"{n['border_beacons']} of the grid's {n['beacons']} beacons are border beacons; three closest vs best triplet: "
            f"mean {number(c['mean'], 2)} vs {number(b['mean'], 2)} m^2, below the threshold {c['fraction_below']:.1%} vs "
            f"{b['fraction_below']:.1%}")
    if n["border_beacons"] > 0 and c["mean"] > 2 * b["mean"]:
        return Finding("reproduced", ours, "test: border beacons are needed, and the three-closest "
                       "rule more than doubles the mean variance against the best triplet: the selection rule matters")
    return Finding("differs", ours, "no border beacons, or the selection rule hardly matters")


def measure_52(ctx: Context) -> dict:
    cand = ctx.dep["candidates"]["algorithm5"]
    return {"designs": cand["designs"], "designer_disagreement": cand["max_designer_disagreement"],
            "consensus": {p: {"max_disagreement": c["max_disagreement"], "mean_ticks": c["mean_ticks"], "trials": c["trials"]}
                          for p, c in ctx.dep["consensus"].items()}}


def judge_52(n: dict) -> Finding:
    cons = n["consensus"]
    ours = (f"Algorithm 5: {n['designs']} beacons each designed by a pair; the pair's own candidates differ by up to "
            f"{number(n['designer_disagreement'], 2)} m and are agreed by acknowledged consensus: disagreement "
            + ", ".join(f"{number(c['max_disagreement'])} at loss {p}" for p, c in cons.items())
            + " (" + ", ".join(f"{c['mean_ticks']:.1f}" for c in cons.values()) + " ticks on average)")
    if n["designs"] > 0 and all(c["max_disagreement"] == 0 for c in cons.values()):
        return Finding("reproduced", ours, "test: every new beacon "
                       "comes from a pair and both agree exactly at every loss rate. The exact equilateral design itself: 53.")
    return Finding("differs", ours, "the pair does not agree exactly")


def measure_53(ctx: Context) -> dict:
    s = ctx.dep["strategies"]
    eq = s.get("equilateral")
    return {"strategies": sorted(s), "equilateral": None if eq is None else {"beacons": eq["beacons"], "covered": eq["covered"]},
            "triangle_grid": {"beacons": s["triangle_grid"]["beacons"], "covered": s["triangle_grid"]["covered"]}}


def judge_53(n: dict) -> Finding:
    tg, eq = n["triangle_grid"], n["equilateral"]
    if eq is not None:
        ours = (f"pair-designed equilateral growth: {eq['beacons']} beacons, {eq['covered']:.1%} of Omega covered "
                f"(a-priori grid: {tg['beacons']})")
        if eq["covered"] >= 1.0:
            return Finding("reproduced", ours, "test: the pair-designed growth covers the whole mission space")
        return Finding("differs", ours, "the pair-designed growth leaves part of Omega uncovered")
    ours = f"a-priori triangle grid placed vertex by vertex: {tg['beacons']} beacons, {tg['covered']:.1%} covered"
    return Finding("differs", ours,
                   "the deployment experiment has no pair-designed equilateral growth (its strategies: "
                   + ", ".join(n["strategies"]) + "); the grid's vertices are placed nearest first, not designed by "
                   "pairs, so Fig. 53's process is not reproduced, only its result (coverage by the grid).")


def measure_54(ctx: Context) -> dict:
    from beaconswarm.agents.localization import params

    c = ctx.dep["candidates"]
    return {"min_distance_to_lines": {k: c[k]["min_distance_to_lines"] for k in ("algorithm4", "algorithm5")},
            "min_distance_to_circle": {k: c[k]["min_distance_to_circle"] for k in ("algorithm4", "algorithm5")},
            "max_variance_on_lines": ctx.line_variance(params.BEACON_VAR, params.BEARING_VAR),
            "sigma_B2": params.BEACON_VAR, "sigma_A2": params.BEARING_VAR}


def judge_54(n: dict) -> Finding:
    lines, circle = n["min_distance_to_lines"], n["min_distance_to_circle"]
    ours = (f"designed candidates come within {number(lines['algorithm4'], 2)} / {number(lines['algorithm5'], 2)} m of a line through "
            f"two beacons (Alg. 4 / 5) and stay >= {number(circle['algorithm4'], 2)} / {number(circle['algorithm5'], 2)} m from the "
            f"circle; variance on such lines (Table 1, sigma_B^2 = {n['sigma_B2']:g}, sigma_A^2 = {n['sigma_A2']:g}) at most "
            f"{number(n['max_variance_on_lines'], 2)} m^2")
    if min(lines.values()) > NEAR:
        return Finding("reproduced", ours, "test: the optimization keeps every candidate off the lines")
    return Finding("corrected", ours,
                   "a candidate on a line through two beacons is not a high-uncertainty location: the lines are not "
                   "singular (exact covariance, design.py docstring), so the optimization has no reason to avoid them "
                   "and does not; it avoids the circle, the only singular set.")


def measure_55(ctx: Context) -> dict:
    matched = ctx.dep["matched"]
    key = next(k for k in matched["strategies"]["algorithm5"] if k.startswith("fraction_below"))
    return {"beacons": matched["beacons"],
            "strategies": {k: {"mean": s["mean_variance"], "fraction_below": s[key]} for k, s in matched["strategies"].items()}}


def judge_55(n: dict) -> Finding:
    s = n["strategies"]
    best_mean = min(s, key=lambda k: s[k]["mean"])
    best_fraction = max(s, key=lambda k: s[k]["fraction_below"])
    ours = (f"all strategies at {n['beacons']} beacons: Algorithm 5 mean {number(s['algorithm5']['mean'], 2)} m^2, "
            f"{s['algorithm5']['fraction_below']:.1%} below the threshold; best other mean "
            f"{number(min(v['mean'] for k, v in s.items() if k != 'algorithm5'), 2)} m^2")
    if best_mean == "algorithm5" and best_fraction == "algorithm5":
        return Finding("reproduced", ours, "test: at equal beacon count Algorithm 5 has the "
                       "lowest mean variance and the largest well-localized fraction of all strategies")
    return Finding("differs", ours, f"at equal beacon count {best_mean} has the lowest mean variance and {best_fraction} "
                   "the largest well-localized fraction, not Algorithm 5")
