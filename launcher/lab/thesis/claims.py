"""Every claim the report judges, in its order: ch. 6's figures, then the section claims."""

from __future__ import annotations

from beaconswarm.launcher.lab.thesis.claim import C, D, L, Claim
from beaconswarm.launcher.lab.thesis.coverage import judge_37, judge_56, judge_56b, judge_57a, judge_57b, judge_58a, judge_58b, judge_59, judge_60, judge_61, measure_37, measure_56, measure_56b, measure_57a, measure_57b, measure_58a, measure_58b, measure_59, measure_60, measure_61
from beaconswarm.launcher.lab.thesis.deployment import judge_50, judge_51, judge_52, judge_53, judge_54, judge_55, measure_50, measure_51, measure_52, measure_53, measure_54, measure_55
from beaconswarm.launcher.lab.thesis.localization import judge_40, judge_41, judge_42a, judge_42b, judge_42c, judge_43, judge_44, judge_45, judge_46, judge_47a, judge_47b, judge_48, judge_49, measure_40, measure_41, measure_42a, measure_42b, measure_42c, measure_43, measure_44, measure_45, measure_46, measure_47a, measure_47b, measure_48, measure_49
from beaconswarm.launcher.lab.thesis.sections import judge_adaptive, judge_patterns, judge_quadrotor, judge_residual, judge_tradeoff, measure_adaptive, measure_patterns, measure_quadrotor, measure_residual, measure_tradeoff


CLAIMS: tuple[Claim, ...] = (
    Claim("40", "6.1.1", "Dead reckoning with casual errors R_w = 0.01 m^2: the localization error keeps growing as the "
          "errors integrate (40b); the estimated trajectory deviates ever more from the actual one (40a).",
          measure_40, judge_40, (L + "errors.png", L + "trajectory.png")),
    Claim("41", "6.1.1", "Wheel slip at t = 23 and 24: the dead-reckoning estimate drastically gets worse.",
          measure_41, judge_41, (L + "errors.png",)),
    Claim("42a", "6.1.2.1", "B1 uncertain (sigma_B^2 = 0.01 m^2): the variance is flat, of the order of sigma_B^2 almost "
          "everywhere, and diverges (> 1 m^2) on the lines joining beacons and on the circle through them.",
          measure_42a, judge_42a, (L + "variance_beacon_B1.png",)),
    Claim("42b", "6.1.2.1", "B2 uncertain: greater uncertainty than with B1 or B3 - B2 plays a key role (the frame is "
          "translated to B2), so B2 should be the most precise beacon.",
          measure_42b, judge_42b, (L + "variance_beacon_B2.png",)),
    Claim("42c", "6.1.2.1", "B3 uncertain: similar to Fig. 42a (B1).", measure_42c, judge_42c, (L + "variance_beacon_B3.png",)),
    Claim("43", "6.1.2.1", "Only the centres of two triangulation circles (C12, C23) are involved in Eqs. 53-54; "
          "B1's uncertainty affects C12 only.", measure_43, judge_43),
    Claim("44", "6.1.2.2", "Bearing noise sigma_A^2 = 0.01 rad^2: compared with Fig. 42 the high-uncertainty regions grow "
          "and the rest has higher variance (bearing noise is like uncertainty on all three beacons).",
          measure_44, judge_44, (L + "variance_bearing_0.01.png", L + "variance_beacon_B1.png")),
    Claim("45", "6.1.2.2", "sigma_A^2 = 0.001 rad^2: the uncertain regions remain but are smaller than in Fig. 44; "
          "better localization everywhere.", measure_45, judge_45, (L + "variance_bearing_0.001.png",)),
    Claim("46", "6.1.2.3", "Typical trajectory among the Table 2 beacons: the straight leg crosses the beacons' circle "
          "(steps 3-6); the circular part stays inside the circle and crosses the lines joining beacons "
          "(steps 17-20, 25-27).", measure_46, judge_46, (L + "trajectory.png", L + "variance_table2.png")),
    Claim("47a", "6.1.2.3", "ToTal's error is high at steps 3-6 (circle crossing) and grows at 13-14 (near the circle); "
          "elsewhere it is low and does not drift.", measure_47a, judge_47a, (L + "errors.png",)),
    Claim("47b", "6.1.2.3", "ToTal's variance is high where the robot crosses the lines joining beacons (steps 17-20, "
          "25-27), while the error stays low there.", measure_47b, judge_47b, (L + "variance_table2.png",)),
    Claim("48", "6.1.3", "The intermittent Kalman filter (threshold 0.02) beats both dead reckoning and ToTal; its "
          "measurement updates (steps 7, 24, 29) cut the error, also after the slip.", measure_48, judge_48, (L + "errors.png",)),
    Claim("49", "6.1.3", "Actual and estimated trajectories: near the beacons' circle (iteration 7) triangulation is "
          "inaccurate and dead reckoning is preferred.", measure_49, judge_49, (L + "trajectory.png",), illustration=True),
    Claim("50", "6.2.1", "Equilateral-triangle grid, d_max = 0.25 m: variance below 0.1 m^2 for most of the space except "
          "on the lines joining beacons, no circle artefacts; the pattern is both the minimum-uncertainty and the "
          "minimum-density one.", measure_50, judge_50, (D + "selection.png", D + "variance_maps.png")),
    Claim("51", "6.2.1", "A bounded space needs extra border beacons (d_MAX); with the common three-closest selection, "
          "asymmetric peaks appear and the variance on the lines grows: the selection criterion is fundamental.",
          measure_51, judge_51, (D + "selection.png",)),
    Claim("52", "6.2.2", "A new beacon's location arises from the cooperation of a pair of existing beacons (nodes 1 and "
          "3 design an exact equilateral triangle).", measure_52, judge_52,
          (D + "algorithm5_steps.png", D + "consensus_traces.png"), illustration=True),
    Claim("53", "6.2.2", "Deployment by cooperating pairs covers the whole space; the result is exactly the "
          "equilateral-triangle grid of Sec. 6.2.1.", measure_53, judge_53, (D + "variance_maps.png",)),
    Claim("54", "6.2.3", "The equilateral vertex can lie on a line joining two beacons, a high-uncertainty location; "
          "the optimization moves the candidate off it.", measure_54, judge_54, (D + "algorithm5_steps.png",)),
    Claim("55", "6.2.3", "Algorithm 5 (variance weighted by distance) gives the minimal-uncertainty deployment; where "
          "the map shows unacceptable variance the candidate moves closer to the cooperating nodes.",
          measure_55, judge_55, (D + "algorithm5_steps.png", D + "quality_vs_beacons.png", D + "variance_maps.png"), illustration=True),
    Claim("56", "6.3", "Event density R(x): the mean of three Gaussians at P1 (0.8, 0.8), P2 (0.4, 0.5), P3 (0.8, 0.2) "
          "(Eqs. 55-56); P1 is the global maximum.", measure_56, judge_56, (C + "gradient_paths.png",), illustration=True),
    Claim("56 (2nd)", "6.3.1", "Robot 1's R-hat and weight F: when the robots come within sensing range, R is "
          "attenuated by the neighbour's sensing; the peak at P2 turns into a minimum of F and robot 1 heads for "
          "other peaks.", measure_56b, judge_56b, (C + "weight_attenuated.png", C + "rhat_gradient_robot1.png")),
    Claim("57a", "6.3.2", "Two robots with local knowledge only (D = 0.2 m): both converge to local maxima of F while the "
          "global maximum at P1 is neglected.", measure_57a, judge_57a, (C + "gradient_paths.png",), illustration=True),
    Claim("57b", "6.3.2", "Other initial positions lead to other convergence points.",
          measure_57b, judge_57b, (C + "gradient_paths.png",), illustration=True),
    Claim("58a", "6.3.2", "One robot with F2 (caption: Eq. 58; text: Eq. 59) for 1000 iterations visits every Voronoi cell "
          "at least once.", measure_58a, judge_58a, (C + "exploration_paths.png",), illustration=True),
    Claim("58b", "6.3.2", "Its visit graph: cells and edges at the peaks of R are visited more often than the rest.",
          measure_58b, judge_58b, (C + "visit_graph.png",)),
    Claim("59", "6.3.2", "With Eq. 59 (F3) the robot visits almost all partitions in about 100 iterations.",
          measure_59, judge_59, (C + "visited_cells.png",)),
    Claim("60", "6.3.2", "F2's visit graph is highly connected (long trips to far cells); with F3 the robot visits the "
          "high-informativeness regions more often.", measure_60, judge_60, (C + "visit_graph.png",)),
    Claim("61", "6.3.2", "With F2 the robot travels farther to reach the more interesting partitions first; although "
          "they are visited earlier, visiting all partitions takes longer than with F3.",
          measure_61, judge_61, (C + "visited_cells.png", C + "exploration_paths.png")),
    Claim("37", "5.4.2", "Iterative update (chapter 5): alternating exploration and coverage keeps the model of a slowly "
          "changing R(x, t) fresh, so coverage stays good.", measure_37, judge_37),
)

#: Results the thesis discusses in other sections (no ch. 6 figure); their labels name the section.
SECTION_CLAIMS: tuple[Claim, ...] = (
    Claim("§3.5.3", "3.5.3", "Quadrotor model (and the localization of Sec. 3.5): fusing intermittent ToTal fixes with the "
          "model's prediction in an EKF localizes better than dead reckoning or triangulation alone.",
          measure_quadrotor, judge_quadrotor),
    Claim("App. A", "App. A", "J(s) = w1 F(s) - w2 G(s): weighting the communication cost G more (larger w2) trades "
          "detection F for communication energy.", measure_tradeoff, judge_tradeoff),
    Claim("§4.3.1", "4.3.1", "Example 4.3.1: the triangle pattern needs the minimum beacon density to give every point three "
          "beacons within d_max, and is the minimum-uncertainty pattern.", measure_patterns, judge_patterns),
    Claim("§5.4", "5.4", "Exploration over a shared tessellation (Eqs. 41-47); Example 5.4.1: P_v ~ N(mu, sigma), central "
          "points examined more often; the partition approximates R where not yet visited.", measure_adaptive, judge_adaptive),
    Claim("§5.5.2", "5.5.2", "Mixed networks: static sensors on the highly informative region, robots cover the rest of "
          "the mission space.", measure_residual, judge_residual),
)
