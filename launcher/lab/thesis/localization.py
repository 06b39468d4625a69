"""The claims of Sec. 6.1, localization: Figs. 40-49: ``measure_<figure>(ctx)`` and ``judge_<figure>(numbers)``."""

from __future__ import annotations

import numpy as np

from beaconswarm.launcher.lab.thesis.claim import CIRCLE_MARGIN, Finding, NEAR, ORDER_OF_MAGNITUDE, SAME, number, spearman, steps_text
from beaconswarm.launcher.lab.thesis.context import Context


# Fig. 40 -------------------------------------------------------------------------------------


def measure_40(ctx: Context) -> dict:
    rms = ctx.no_slip_dead_reckoning
    return {"runs": ctx.no_slip_runs, "rms_step1": rms[0], "rms_step10": rms[9], "rms_step30": rms[-1],
            "rank_correlation_with_step": spearman(np.arange(rms.size), rms)}


def judge_40(n: dict) -> Finding:
    ours = (f"dead reckoning without slip, RMS error over {n['runs']} runs: {number(n['rms_step1'])} m (step 1), "
            f"{number(n['rms_step10'])} (10), {number(n['rms_step30'])} m (30); rank correlation with the step "
            f"{n['rank_correlation_with_step']:.2f}")
    if n["rank_correlation_with_step"] >= 0.9 and n["rms_step30"] > 2 * n["rms_step1"]:
        return Finding("reproduced", ours, "test: the RMS error rises with the step (rank correlation >= 0.9) "
                       "and more than doubles over the 30 steps. (Our errors.png includes the slip of Fig. 41.)")
    return Finding("differs", ours, "the dead-reckoning error does not grow steadily with the step")


# Fig. 41 -------------------------------------------------------------------------------------


def measure_41(ctx: Context) -> dict:
    dr = ctx.rms("dead_reckoning")
    return {"rms_step22": dr[21], "rms_step24": dr[23], "rms_step24_no_slip": ctx.no_slip_dead_reckoning[23]}


def judge_41(n: dict) -> Finding:
    ours = (f"dead-reckoning RMS error {number(n['rms_step22'])} m at step 22, {number(n['rms_step24'])} m at step 24 "
            f"(without slip: {number(n['rms_step24_no_slip'])} m)")
    if n["rms_step24"] > 2 * n["rms_step22"] and n["rms_step24"] > 2 * n["rms_step24_no_slip"]:
        return Finding("reproduced", ours, "test: the slip at t = 23, 24 more than doubles the error, "
                       "against both the step before and the run without slip")
    return Finding("differs", ours, "the slip does not make the dead-reckoning error jump")


# Fig. 42 -------------------------------------------------------------------------------------


def measure_42a(ctx: Context) -> dict:
    from beaconswarm.agents.localization import params

    vm = ctx.beacon_maps[0]
    high = vm > 1.0
    band = ctx.circle_band(params.beacons_table1(), CIRCLE_MARGIN)
    return {"sigma_B2": params.BEACON_VAR, "median": float(np.median(vm)), "fraction_above_1": float(np.mean(high)),
            "above_1_near_circle": float(np.mean(band[high])),
            "max_on_lines": ctx.line_variance(np.eye(3)[0] * params.BEACON_VAR, 0.0)}


def judge_42a(n: dict) -> Finding:
    ours = (f"B1 map (1 mm grid): median {number(n['median'])} m^2; {n['fraction_above_1']:.1%} of the square "
            f"above 1 m^2, {n['above_1_near_circle']:.0%} of that within {CIRCLE_MARGIN} m of the circle; "
            f"on the lines through two beacons at most {number(n['max_on_lines'])} m^2")
    same_order = 1 / ORDER_OF_MAGNITUDE <= n["median"] / n["sigma_B2"] <= ORDER_OF_MAGNITUDE
    if not same_order:
        return Finding("differs", ours, f"the variance is not of the order of sigma_B^2 = {n['sigma_B2']} m^2")
    if n["max_on_lines"] < 1.0:
        return Finding("corrected", ours,
                       f"same order as sigma_B^2: reproduced (median / sigma_B^2 = {n['median'] / n['sigma_B2']:.2f}). "
                       f"But the lines through two beacons are not singular: the exact ToTal covariance stays below "
                       f"{number(n['max_on_lines'])} m^2 on them (>= {CIRCLE_MARGIN} m from the circle); only the circle "
                       "diverges. The thesis's line artefacts come from its variance derivation (design.md errata: "
                       "Eqs. 20-21 drop terms; README, Covariance).")
    return Finding("reproduced", ours, "test: median within a factor 10 of sigma_B^2 and > 1 m^2 on the lines")


def measure_42b(ctx: Context) -> dict:
    maps = ctx.beacon_maps
    ok = np.all([np.isfinite(m) for m in maps], axis=0)
    return {"medians": [float(np.median(m)) for m in maps],
            "max_relative_difference": float(max(np.max(np.abs(maps[1][ok] - maps[i][ok]) / maps[i][ok]) for i in (0, 2))),
            "table2_proportionality_spread": ctx.proportional_to_opposite_side}


def judge_42b(n: dict) -> Finding:
    m1, m2, m3 = n["medians"]
    ours = (f"medians B1 / B2 / B3: {number(m1, 4)} / {number(m2, 4)} / {number(m3, 4)} m^2; the maps agree point by point "
            f"to {number(n['max_relative_difference'], 2)} (relative)")
    if m2 > (1 + SAME) * max(m1, m3):
        return Finding("reproduced", ours, "test: B2's median exceeds the others' by more than 10 %")
    return Finding("corrected", ours,
                   "no beacon is special: beacon i's contribution is proportional to the squared length of the "
                   "opposite side (on the non-equilateral Table 2 triangle V_i / |B_j B_k|^2 agree across i to "
                   f"{number(n['table2_proportionality_spread'], 2)}), so on the equilateral Table 1 triangle the three maps "
                   "are identical. The thesis's larger B2 map is an artefact of its derivation, which puts the origin "
                   "on B2 and drops terms (design.md errata); the advice to make B2 the most precise beacon does not hold.")


def measure_42c(ctx: Context) -> dict:
    med = [float(np.median(m)) for m in ctx.beacon_maps]
    return {"median_B1": med[0], "median_B3": med[2]}


def judge_42c(n: dict) -> Finding:
    ratio = n["median_B3"] / n["median_B1"]
    ours = f"median B3 / B1 = {ratio:.4f} ({number(n['median_B3'], 4)} vs {number(n['median_B1'], 4)} m^2)"
    if abs(ratio - 1) < SAME:
        return Finding("reproduced", ours, "test: medians within 10 %; (B2 is the same too, see 42b)")
    return Finding("differs", ours, "the B3 and B1 maps differ")


# Fig. 43 -------------------------------------------------------------------------------------


def measure_43(ctx: Context) -> dict:
    return {}


def judge_43(n: dict) -> Finding:
    return Finding("not applicable", "-",
                   "a diagram of the thesis's variance derivation (which circle centres enter Eqs. 53-54); we do not "
                   "use that derivation but the exact Jacobian of ToTal (design.md errata), so there is nothing "
                   "to compare. Its consequence, B2 being special, is tested under 42b.")


# Figs. 44-45 ---------------------------------------------------------------------------------


def measure_44(ctx: Context) -> dict:
    from beaconswarm.agents.localization import params

    b44, b42 = ctx.bearing_maps[0.01], ctx.beacon_maps[0]
    gx, gy = np.meshgrid(ctx.grid_1mm, ctx.grid_1mm)
    r = np.percentile(np.hypot(gx - params.beacons_table1()[0, 0], gy - params.beacons_table1()[0, 1]), [10, 90])
    return {"median_44": float(np.median(b44)), "median_42a": float(np.median(b42)),
            "above_1_44": float(np.mean(b44 > 1)), "above_1_42a": float(np.mean(b42 > 1)),
            "distance_to_B1_p10_p90": r.tolist(), "equivalent_bearing_var": (params.BEACON_VAR / r[::-1] ** 2).tolist()}


def judge_44(n: dict) -> Finding:
    ours = (f"sigma_A^2 = 0.01 rad^2: median {number(n['median_44'])} m^2, {n['above_1_44']:.1%} above 1 m^2; "
            f"Fig. 42a (sigma_B^2 = 0.01 m^2 on B1): median {number(n['median_42a'])} m^2, {n['above_1_42a']:.1%} above 1 m^2")
    worse = n["median_44"] > (1 + SAME) * n["median_42a"] and n["above_1_44"] > n["above_1_42a"]
    if worse:
        return Finding("reproduced", ours, "test: higher median and a larger area above 1 m^2 than Fig. 42a")
    return Finding("differs", ours,
                   f"not worse than Fig. 42: the medians agree ({n['median_44'] / n['median_42a']:.2f}x) and the area "
                   "above 1 m^2 is smaller. A beacon's position variance enters ToTal's covariance as a bearing variance "
                   "sigma_B^2 / r^2 (covariance.py): with B1 at r = {:.2f}-{:.2f} m from most of the square (10-90 %), "
                   "sigma_B^2 on B1 weighs like {:.2g}-{:.2g} rad^2 on one bearing, comparable with 0.01 rad^2 on all "
                   "three; which is worse depends on these numbers, not on the kind of error."
                   .format(*n["distance_to_B1_p10_p90"], *n["equivalent_bearing_var"]))


def measure_45(ctx: Context) -> dict:
    b44, b45 = ctx.bearing_maps[0.01], ctx.bearing_maps[0.001]
    ok = np.isfinite(b44)
    return {"median_45": float(np.median(b45)), "median_44": float(np.median(b44)),
            "above_0.1_45": float(np.mean(b45 > 0.1)), "above_0.1_44": float(np.mean(b44 > 0.1)),
            "ratio_deviation": float(np.max(np.abs(b45[ok] / b44[ok] - 0.1)))}


def judge_45(n: dict) -> Finding:
    ours = (f"sigma_A^2 = 0.001 rad^2: median {number(n['median_45'])} m^2 (Fig. 44: {number(n['median_44'])}); area above "
            f"0.1 m^2 {n['above_0.1_45']:.1%} (Fig. 44: {n['above_0.1_44']:.1%}); the map is Fig. 44's / 10 "
            f"to {number(n['ratio_deviation'], 2)}")
    if n["median_45"] < n["median_44"] and n["above_0.1_45"] < n["above_0.1_44"]:
        return Finding("reproduced", ours, "test: lower everywhere (first order: variance proportional to "
                       "sigma_A^2) and a smaller high-variance area")
    return Finding("differs", ours, "a smaller bearing variance does not shrink the high-variance regions")


# Figs. 46-49 ---------------------------------------------------------------------------------


def measure_46(ctx: Context) -> dict:
    geo = ctx.trajectory_geometry
    straight = geo["circle"][:10]
    pts = ctx.truth[1:, :2]
    from beaconswarm.agents.localization import params

    return {
        "dt": params.DT, "straight_step": params.STRAIGHT_SPEED * params.DT, "turn_step": params.TURN_SPEED * params.DT,
        "turn_radius": params.TURN_SPEED * params.DT / params.TURN_DTHETA,
        "straight_min_circle_distance": float(straight.min()), "straight_min_step": int(np.argmin(straight)) + 1,
        "line_y0_to_circle": float(abs(geo["centre"][1]) - geo["radius"]),
        "circle_steps": (np.flatnonzero(geo["circle"] < 2 * NEAR) + 1).tolist(),
        "nearest_circle_step": int(np.argmin(geo["circle"])) + 1, "nearest_circle_distance": float(geo["circle"].min()),
        "line_steps": (np.flatnonzero(geo["line"] < NEAR) + 1).tolist(),
        "turn_inside_circle": float(np.mean(geo["inside"][10:])),
        "max_x": float(pts[:, 0].max()), "outside_square": int(np.sum(np.any((pts < 0) | (pts > 1), axis=1))),
    }


def judge_46(n: dict) -> Finding:
    ours = (f"straight leg: nearest the circle {number(n['straight_min_circle_distance'])} m (step {n['straight_min_step']}); "
            f"within {2 * NEAR} m of the circle at steps {steps_text(n['circle_steps'])} (nearest {number(n['nearest_circle_distance'], 2)} m, "
            f"step {n['nearest_circle_step']}); within {NEAR} m of a line at steps {steps_text(n['line_steps'])}; "
            f"{n['turn_inside_circle']:.0%} of the turn inside the circle; x up to {n['max_x']:.2f} m, "
            f"{n['outside_square']} of 30 positions outside the unit square")
    crosses = n["straight_min_circle_distance"] < NEAR
    lines = set(n["line_steps"]) & (set(range(17, 21)) | set(range(25, 28)))
    if crosses and lines:
        return Finding("reproduced", ours, "test: the straight leg meets the circle and the turn crosses lines at the thesis's steps")
    return Finding("differs", ours,
                   f"the straight leg runs along y = 0, which passes {number(n['line_y0_to_circle'], 2)} m below the Table 2 circle: "
                   f"no step length makes it cross the circle at steps 3-6. With our reading (dt = {n['dt']:g} s: "
                   f"{n['straight_step']:.2f} m, then {n['turn_step']:.2f} m steps on a {n['turn_radius']:.2f} m turn; "
                   "design.md) the robot meets the circle in the turn and leaves the unit square; the thesis's start "
                   "pose, Table 2 or its picture must differ from its text.")


def measure_47a(ctx: Context) -> dict:
    rms = ctx.rms("total")
    top = np.argsort(-rms)[:2] + 1
    return {"peak_steps": sorted(top.tolist()), "peak_rms": float(rms.max()), "rms_steps_3_6": float(np.mean(rms[2:6])),
            "median_rms": float(np.median(rms)), "nearest_circle_step": int(np.argmin(ctx.trajectory_geometry["circle"])) + 1,
            "circle_distance_steps_3_6": float(ctx.trajectory_geometry["circle"][2:6].min())}


def judge_47a(n: dict) -> Finding:
    ours = (f"ToTal RMS error peaks at steps {steps_text(n['peak_steps'])} ({number(n['peak_rms'], 2)} m); steps 3-6: "
            f"{number(n['rms_steps_3_6'], 2)} m (median over steps {number(n['median_rms'], 2)} m)")
    if set(n["peak_steps"]) & set(range(3, 7)):
        return Finding("reproduced", ours, "test: the error peaks at steps 3-6")
    mechanism = n["nearest_circle_step"] in n["peak_steps"]
    return Finding("differs", ours,
                   f"at steps 3-6 our robot is >= {number(n['circle_distance_steps_3_6'], 2)} m from the circle (Fig. 46); "
                   + ("the error peaks where our trajectory is nearest the circle "
                      f"(step {n['nearest_circle_step']}), so the thesis's mechanism holds, at other steps"
                      if mechanism else "and the error peak is not at the circle either"))


def measure_47b(ctx: Context) -> dict:
    var = ctx.trajectory_variance
    on_line = np.flatnonzero(ctx.trajectory_geometry["line"] < NEAR)
    k = int(np.argmin(ctx.trajectory_geometry["circle"]))
    return {"line_steps": (on_line + 1).tolist(), "max_variance_on_lines": float(var[on_line].max()) if on_line.size else None,
            "median_variance": float(np.median(var)), "variance_at_circle": float(var[k]), "circle_step": k + 1,
            "rms_error_on_lines": float(ctx.rms("total")[on_line].max()) if on_line.size else None}


def judge_47b(n: dict) -> Finding:
    ours = (f"predicted ToTal variance at our line crossings (steps {steps_text(n['line_steps'])}) at most "
            f"{number(n['max_variance_on_lines'], 2)} m^2 (median over the path {number(n['median_variance'], 2)}; at the circle, "
            f"step {n['circle_step']}: {number(n['variance_at_circle'], 2)} m^2); RMS error there <= {number(n['rms_error_on_lines'], 2)} m")
    if n["max_variance_on_lines"] is not None and n["max_variance_on_lines"] > ORDER_OF_MAGNITUDE * n["median_variance"]:
        return Finding("reproduced", ours, "test: the variance on the lines exceeds the path's median tenfold")
    return Finding("corrected", ours,
                   "low error on the lines: reproduced; high variance on the lines: no. The lines through two beacons "
                   "are not singular for ToTal: its exact covariance is small there and infinite only on the circle "
                   "(README, Covariance; design.md errata). The thesis's variance peaks on the lines come from its "
                   "cot clamping and its variance derivation.")


def measure_48(ctx: Context) -> dict:
    m = ctx.loc["methods"]
    err = ctx.rms("ekf_error_trigger")
    after = np.flatnonzero(err[24:] < 2 * err[21])
    return {
        "runs": ctx.loc["runs"],
        "rmse": {k: m[k]["rmse"] for k in ("dead_reckoning", "total", "ekf_error_trigger", "ekf_covariance_trigger")},
        "updates": {k: m[k]["updates"] for k in ("ekf_error_trigger", "ekf_covariance_trigger")},
        "replayed_rmse_dead_reckoning": float(np.sqrt(np.nanmean(ctx.errors["dead_reckoning"] ** 2))),
        "recovery_step": int(after[0]) + 25 if after.size else None,
    }


def judge_48(n: dict) -> Finding:
    r, u = n["rmse"], n["updates"]
    ours = (f"RMSE over {n['runs']} runs: dead reckoning {number(r['dead_reckoning'])}, ToTal {number(r['total'])}, EKF with the "
            f"thesis's true-error trigger {number(r['ekf_error_trigger'])}, with our covariance trigger "
            f"{number(r['ekf_covariance_trigger'])} m; updates per run {u['ekf_error_trigger']:.1f} / "
            f"{u['ekf_covariance_trigger']:.1f} (thesis: 3, at steps 7, 24, 29); after the slip the true-error "
            f"filter is back below twice its pre-slip error at step {n['recovery_step']} (thesis: 24)")
    best_single = min(r["dead_reckoning"], r["total"])
    if max(r["ekf_error_trigger"], r["ekf_covariance_trigger"]) < best_single:
        return Finding("reproduced", ours,
                       "test: both filters' RMSE is below dead reckoning's and ToTal's. The update count and steps differ "
                       "from the thesis's single run: our filter gates outliers (Mahalanobis) and re-initializes only "
                       "after three agreeing rejected fixes (README, EKF triggers), hence the later recovery.")
    return Finding("differs", ours, "the filter is not better than both dead reckoning and ToTal")


def measure_49(ctx: Context) -> dict:
    k = int(np.argmin(ctx.trajectory_geometry["circle"]))
    return {"circle_step": k + 1, "rms_total": float(ctx.rms("total")[k]),
            "rms_ekf": float(ctx.rms("ekf_covariance_trigger")[k]), "rms_dead_reckoning": float(ctx.rms("dead_reckoning")[k]),
            "worse_than_dr_before_slip": ctx.loc["methods"]["ekf_covariance_trigger"]["worse_than_dead_reckoning_before_slip"]}


def judge_49(n: dict) -> Finding:
    ours = (f"nearest the circle (step {n['circle_step']}; thesis: 7): RMS error ToTal {number(n['rms_total'], 2)}, "
            f"EKF (covariance trigger) {number(n['rms_ekf'], 2)}, dead reckoning {number(n['rms_dead_reckoning'], 2)} m; "
            f"EKF > 0.1 m worse than dead reckoning before the slip in {n['worse_than_dr_before_slip']:.0%} of runs")
    if n["rms_ekf"] < 0.5 * n["rms_total"] and n["worse_than_dr_before_slip"] <= 0.05:
        return Finding("reproduced", ours,
                       "test: near the circle the filter's error stays below half of ToTal's and "
                       "it is never much worse than dead reckoning, i.e. it keeps its odometry there. The step differs "
                       "because the trajectory does (Fig. 46).")
    return Finding("differs", ours, "near the circle the filter follows ToTal's bad fixes")
