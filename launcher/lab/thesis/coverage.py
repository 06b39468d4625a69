"""The claims of Sec. 6.3, coverage and exploration (Figs. 56-61, and Fig. 37 of ch. 5):
``measure_<figure>(ctx)`` and ``judge_<figure>(numbers)``."""

from __future__ import annotations

import numpy as np

from beaconswarm.launcher.lab.thesis.claim import ALMOST_ALL, C, NEAR, SAME, STRONG_RANK, Finding, number, spearman
from beaconswarm.launcher.lab.thesis.context import Context


# Figs. 56-61 (and 37) ------------------------------------------------------------------------


def measure_56(ctx: Context) -> dict:
    from scipy.ndimage import maximum_filter

    from beaconswarm.agents.coverage.density import thesis_density
    from beaconswarm.agents.coverage.params import THESIS_PEAKS

    xs = np.arange(0.0, 1.0 + 0.0025, 0.005)
    gx, gy = np.meshgrid(xs, xs)
    R = thesis_density(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    iy, ix = np.nonzero((R == maximum_filter(R, size=9, mode="nearest")) & (R > 0.1 * R.max()))
    maxima = np.column_stack([xs[ix], xs[iy]])
    centres = np.array([c for c, _ in THESIS_PEAKS])
    k = int(np.argmax(R))
    return {"argmax": [float(gx.ravel()[k]), float(gy.ravel()[k])], "maxima": maxima.tolist(),
            "max_offset_from_centres": float(max(np.min(np.linalg.norm(maxima - c, axis=1)) for c in centres)) if len(maxima) else None,
            "R_at_centres": thesis_density(centres).tolist()}


def judge_56(n: dict) -> Finding:
    ours = (f"R(x) on a 5 mm grid: global maximum at ({n['argmax'][0]:.3f}, {n['argmax'][1]:.3f}); {len(n['maxima'])} local "
            f"maxima, each within {number(n['max_offset_from_centres'], 2)} m of P1, P2, P3; R there "
            + ", ".join(f"{r:.2f}" for r in n["R_at_centres"]))
    p1 = np.hypot(n["argmax"][0] - 0.8, n["argmax"][1] - 0.8) < NEAR
    if p1 and len(n["maxima"]) == 3 and n["max_offset_from_centres"] < 0.05:
        return Finding("reproduced", ours, "test: three peaks at P1-P3 (R's contours are drawn under the gradient paths), the "
                       "highest at P1 (0.8, 0.8)")
    return Finding("differs", ours, "R's peaks are not where Eqs. 55-56 put them")


def measure_56b(ctx: Context) -> dict:
    from beaconswarm.agents.coverage import params as P
    from beaconswarm.agents.coverage.density import thesis_density
    from beaconswarm.agents.coverage.sensing import detection_probability

    sensing = ctx.coverage_setup["params"].sensing
    p2 = np.array([[0.4, 0.5]])
    distances = [float(np.min(np.linalg.norm(r.positions[:, 0] - r.positions[:, 1], axis=1))) for r in ctx.gradient_runs]
    return {"R_at_P2": float(thesis_density(p2)[0]),
            "weight_at_P2_with_neighbour_there": float(thesis_density(p2)[0] * (1 - detection_probability(p2, p2[0], sensing)[0])),
            "min_robot_distance": distances, "overlap_distance": 2 * sensing.radius, "D": sensing.radius,
            "replay_matches_experiment": [len(r.cells) == c["iterations"] for r, c in
                                          zip(ctx.gradient_runs, ctx.cov["gradient"]["configurations"])],
            "starts": [list(map(list, s)) for s in P.GRADIENT_STARTS],
            "figure": ctx.cov.get("attenuation"),
            "figure_drawn": (ctx.out / C / "weight_attenuated.png").is_file()}


def judge_56b(n: dict) -> Finding:
    ours = (f"R(P2) = {n['R_at_P2']:.2f}; with a neighbour on P2 the weight R (1 - p_k) there is "
            f"{number(n['weight_at_P2_with_neighbour_there'], 2)} (p0 = 1): the peak becomes a minimum; in our two runs the robots "
            "come no closer than " + " / ".join(f"{d:.2f}" for d in n["min_robot_distance"])
            + f" m (disks overlap below {n['overlap_distance']:.1f} m)")
    f = n["figure"]
    if f:
        ours += (f"; our figure: robot 1 at ({f['robot'][0]:.3f}, {f['robot'][1]:.3f}) after the first run, neighbour "
                 f"placed on P2 {f['distance']:.3f} m away (< D = {f['D']}): R-hat at P2 {f['rhat_at_peak']:.3f} (disk "
                 f"max {f['rhat_disk_max']:.3f}), weight at P2 {number(f['weight_at_peak'], 2)} (disk min "
                 f"{number(f['weight_disk_min'], 2)}, max {f['weight_disk_max']:.3f})")
    acted = min(n["min_robot_distance"]) < n["overlap_distance"]
    computed = n["weight_at_P2_with_neighbour_there"] < 0.01 * n["R_at_P2"]
    drawn = bool(f) and n["figure_drawn"]
    shown = drawn and (f["distance"] < f["D"] and f["rhat_at_peak"] >= (1 - SAME) * f["rhat_disk_max"]
                       and f["weight_at_peak"] <= f["weight_disk_min"] + 0.01 * f["rhat_at_peak"])
    runs = (" In our runs the robots never come within D of each other by themselves (closest "
            + " / ".join(f"{d:.2f}" for d in n["min_robot_distance"]) + " m"
            + ("; the disks overlap in at least one run, so the attenuation acts there at the disks' rim)" if acted else
               "; the disks never overlap, so it never acts)")
            + ", so the figure places the neighbour on P2 at robot 1's last position.")
    if computed and shown:
        return Finding("reproduced", ours,
                       "test: R(P2) (1 - p_k(P2)) < 1 % of R(P2) with a neighbour on P2, and in our figure (weight_attenuated.png) "
                       "P2 is the maximum of robot 1's R-hat on its disk (within 10 %) and the minimum of the weight R-hat "
                       "(1 - p_k) there (within 1 % of R-hat(P2))." + runs)
    if not drawn:
        why = "the figure is missing (weight_attenuated.png not drawn in this run)"
    elif not computed:
        why = "the weight at P2 with a neighbour there is not attenuated below 1 % of R(P2)"
    else:
        why = "in our figure P2 is not both the peak of R-hat and the minimum of the weight on robot 1's disk"
    return Finding("differs", ours, why + ("; the statement checks out as computed" if computed else "") + "." + runs)


def measure_57a(ctx: Context) -> dict:
    c = ctx.cov["gradient"]["configurations"][0]
    return {"converged_to": c["converged_to"], "distance_to_local_maximum": c["distance_to_it"],
            "reached_global": c["reached_global"], "stopped": c["stopped"], "iterations": c["iterations"],
            "D": ctx.cov["parameters"]["D"]}


def judge_57a(n: dict) -> Finding:
    ends = ", ".join(f"({x:.2f}, {y:.2f})" for x, y in n["converged_to"])
    ours = (f"D = {n['D']} m; first starts: both robots stop after {n['iterations']} iterations at {ends}, within "
            + " / ".join(f"{d:.3f}" for d in n["distance_to_local_maximum"]) + " m of a local maximum of F; "
            f"global maximum P1 reached: {n['reached_global']}")
    if n["stopped"] and not any(n["reached_global"]) and max(n["distance_to_local_maximum"]) < NEAR:
        return Finding("reproduced", ours, "test: both converge to local maxima and neither reaches P1")
    return Finding("differs", ours, "the robots do not both stop at local maxima away from P1")


def measure_57b(ctx: Context) -> dict:
    confs = ctx.cov["gradient"]["configurations"]
    ends = [sorted(map(tuple, c["nearest_local_maximum"])) for c in confs]
    return {"starts": [c["starts"] for c in confs], "local_maxima_reached": ends, "different": ends[0] != ends[1],
            "reached_global": [c["reached_global"] for c in confs]}


def judge_57b(n: dict) -> Finding:
    ours = "; ".join(f"starts {s} -> maxima " + ", ".join(f"({x:.2f}, {y:.2f})" for x, y in e)
                     for s, e in zip(n["starts"], n["local_maxima_reached"]))
    if n["different"]:
        return Finding("reproduced", ours, "test: other starts, other convergence points")
    return Finding("differs", ours, "both pairs of starts end at the same maxima")


def visits_rank(ctx: Context, name: str) -> float:
    return spearman(ctx.cov[name]["visits"], ctx.coverage_setup["centroid_R"])


def measure_58a(ctx: Context) -> dict:
    return {"iterations": ctx.cov["parameters"]["iterations"],
            **{k: {"visited": ctx.cov[k]["visited_cells"], "cells": ctx.cov[k]["cells"], "all_visited_at": ctx.cov[k]["all_visited_at"]}
               for k in ("F2", "F3")}}


def judge_58a(n: dict) -> Finding:
    ours = "; ".join(f"{k}: {n[k]['visited']} of {n[k]['cells']} cells in {n['iterations']} iterations"
                     + (f" (all at {n[k]['all_visited_at']})" if n[k]["all_visited_at"] is not None else "") for k in ("F2", "F3"))
    if all(n[k]["visited"] == n[k]["cells"] for k in ("F2", "F3")):
        return Finding("reproduced", ours, "test: every Voronoi cell visited at least once "
                       "with F2 (the caption's Eq. 58) and F3 (the text's Eq. 59)")
    return Finding("differs", ours, f"not every cell is visited within {n['iterations']} iterations")


def measure_58b(ctx: Context) -> dict:
    return {"rank_visits_R": {k: visits_rank(ctx, k) for k in ("F2", "F3")},
            "rank_dwell_R": {k: spearman(ctx.cov[k]["iterations_in_cell"], ctx.coverage_setup["centroid_R"]) for k in ("F2", "F3")},
            "visits_range": {k: [min(ctx.cov[k]["visits"]), max(ctx.cov[k]["visits"])] for k in ("F2", "F3")},
            "same_cells_as_experiment": ctx.coverage_setup["same_cells"]}


def judge_58b(n: dict) -> Finding:
    rv, rd, vr = n["rank_visits_R"], n["rank_dwell_R"], n["visits_range"]
    ours = (f"Spearman rho(visits per cell, R at its centroid): F2 {rv['F2']:.2f}, F3 {rv['F3']:.2f} (visits per cell "
            f"{vr['F2'][0]}-{vr['F2'][1]} / {vr['F3'][0]}-{vr['F3'][1]}); rho(iterations spent in the cell, R): "
            f"{rd['F2']:.2f} / {rd['F3']:.2f}")
    if min(rv.values()) >= STRONG_RANK:
        return Finding("reproduced", ours, f"test: rho >= {STRONG_RANK} for both")
    return Finding("differs", ours,
                   f"peaks are not visited clearly more often (rho < {STRONG_RANK}): in Eqs. 58-59 a cell's interest is "
                   "|V_j| rho(t - k) (F3: over the distance), which does not depend on R, so the next cell does not favour "
                   "the peaks; R acts only through the robot's own coverage term, which holds it longer at rich spots (dwell).")


def measure_59(ctx: Context) -> dict:
    f3 = ctx.cov["F3"]
    first = ctx.explorations["F3"]["first_visit"]  # a prefix of the experiment's run
    if ctx.cov["parameters"]["iterations"] < 100:
        first = ctx.exploration("F3", 100)["first_visit"]
    return {"visited_at_100": int(np.sum(first < 100)), "cells": f3["cells"], "all_visited_at": f3["all_visited_at"],
            "travel_until_all": f3["travel"], "max_step": ctx.cov["parameters"]["max_step"],
            "visited_90_at": float(np.sort(first)[int(np.ceil(ALMOST_ALL * f3["cells"])) - 1])}


def judge_59(n: dict) -> Finding:
    t90 = n["visited_90_at"]
    t_all = n["all_visited_at"]
    ours = (f"F3: {n['visited_at_100']} of {n['cells']} cells visited by iteration 100; 90 % "
            + ("never reached" if t90 is None else f"at {int(t90)}") + ", all "
            + ("never" if t_all is None else f"at {t_all}")
            + (f" after {n['travel_until_all']:.2f} m of travel" if n["travel_until_all"] else ""))
    if n["visited_at_100"] >= ALMOST_ALL * n["cells"]:
        return Finding("reproduced", ours, "test: >= 90 % of the cells by iteration 100")
    return Finding("differs", ours,
                   f"our robot moves at most {n['max_step']} m per iteration (our choice, coverage params: the thesis gives "
                   f"no speed), so 100 iterations are at most {100 * n['max_step']:.1f} m of travel"
                   + (f", less than the {n['travel_until_all']:.2f} m the tour of all cells takes" if n["travel_until_all"] else ""))


def measure_60(ctx: Context) -> dict:
    return {"distinct_edges": {k: ctx.cov[k]["distinct_edges"] for k in ("F2", "F3")},
            "rank_visits_R": {k: visits_rank(ctx, k) for k in ("F2", "F3")}}


def judge_60(n: dict) -> Finding:
    e, r = n["distinct_edges"], n["rank_visits_R"]
    ours = (f"distinct edges of the visit graph: F2 {e['F2']}, F3 {e['F3']}; rho(visits, R): F2 {r['F2']:.2f}, F3 {r['F3']:.2f}")
    connected = e["F2"] > e["F3"]
    informative = r["F3"] >= STRONG_RANK and r["F3"] > r["F2"] + SAME
    if connected and informative:
        return Finding("reproduced", ours, "test: F2's graph has more edges, and F3's visits follow R more")
    return Finding("differs", ours,
                   f"F2's graph more connected: {'yes' if connected else 'no'}; F3 visiting the informative cells more "
                   f"often: no (needs rho >= {STRONG_RANK} and above F2's by {SAME}): the interest terms do not depend on R (58b)")


def measure_61(ctx: Context) -> dict:
    R = ctx.coverage_setup["centroid_R"]
    top = np.argsort(-R)[:5]
    out = {}
    for k in ("F2", "F3"):
        first = ctx.explorations[k]["first_visit"]
        seen = np.isfinite(first)
        out[k] = {"all_visited_at": ctx.cov[k]["all_visited_at"], "travel": ctx.cov[k]["travel"],
                  "rank_first_visit_R": spearman(first[seen], R[seen]) if seen.sum() > 2 else None,
                  "first_visit_of_5_richest": float(np.mean(first[top])) if np.all(seen[top]) else None}
    return out


def judge_61(n: dict) -> Finding:
    f2, f3 = n["F2"], n["F3"]
    ours = (f"all cells visited at F2 {f2['all_visited_at'] or 'never'} / F3 {f3['all_visited_at'] or 'never'}, after "
            f"{number(f2['travel'])} / {number(f3['travel'])} m; the 5 richest cells first visited on average at "
            f"{number(f2['first_visit_of_5_richest'])} / {number(f3['first_visit_of_5_richest'])}; rho(first visit, R) "
            f"{number(f2['rank_first_visit_R'], 2)} / {number(f3['rank_first_visit_R'], 2)} (negative: rich cells first)")
    big = float("inf")
    slower = (f2["all_visited_at"] or big) > (f3["all_visited_at"] or big)
    farther = (f2["travel"] or big) > (f3["travel"] or big)
    earlier = (None not in (f2["first_visit_of_5_richest"], f3["first_visit_of_5_richest"])
               and f2["first_visit_of_5_richest"] < f3["first_visit_of_5_richest"])
    if slower and farther and earlier:
        return Finding("reproduced", ours, "test: F2 takes longer and travels farther, but reaches the rich cells first")
    return Finding("differs", ours,
                   f"F2 slower to visit all: {'yes' if slower else 'no'}; F2 travelling farther: {'yes' if farther else 'no'}; "
                   f"F2 reaching the interesting cells earlier: {'yes' if earlier else 'no'} - with interest terms "
                   "that ignore R (58b) nothing steers F2 to the rich cells first")


def measure_37(ctx: Context) -> dict:
    it = ctx.cov["iterative"]
    return {"model_error": [e["model_error"] for e in it], "known_fraction": [e["known_fraction"] for e in it],
            "F_updated": [e["F_updated"] for e in it], "F_stale": [e["F_stale"] for e in it]}


def judge_37(n: dict) -> Finding:
    pairs = [(u, s) for u, s in zip(n["F_updated"], n["F_stale"]) if s is not None]
    ours = ("F under the true R(., t) per phase, updated vs stale model: "
            + ", ".join(f"{u:.3f} vs {s:.3f}" for u, s in pairs)
            + "; model error " + ", ".join(f"{e:g}" for e in n["model_error"]))
    zero = all(e == 0 for e in n["model_error"])
    note = (" Note: the model-error metric is 0 by construction (noise-free samples of R, frozen within a phase, every "
            "cell re-sensed: known fraction " + ", ".join(f"{k:g}" for k in n["known_fraction"]) + "), so it shows nothing;"
            " the benefit of updating shows in F only.") if zero else ""
    if pairs and all(u > s for u, s in pairs):
        return Finding("reproduced", "ch. 5 - " + ours,
                       "test: every phase's updated placement covers the drifted R better than the stale one." + note)
    return Finding("differs", "ch. 5 - " + ours, "updating the model does not improve the coverage." + note)
