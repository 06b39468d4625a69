"""A claim of the thesis, its finding and verdicts, the tolerances and set-ups of the computed tests."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np


VERDICTS = ("reproduced", "corrected", "differs", "not applicable")
#: Where each experiment writes its figures, relative to the report's folder.
L = "localization/"
D = "deployment/"
C = "coverage/"

#: App. A's trade-off set-up (tests/agents/coverage/test_tradeoff.py): four robots, base (0, 0),
#: an energy model whose distance term matters on the unit square (relays beat hops > 0.28 m),
#: and faster motion than the thesis's 0.02 m per step so the ascents settle in ~100 steps.
TRADEOFF_START = ((0.3, 0.35), (0.55, 0.5), (0.7, 0.7), (0.25, 0.7))
TRADEOFF_ENERGY = {"gamma": 0.02, "beta": 1.0, "n": 2, "eta": 0.02}
TRADEOFF_MOTION = {"max_step": 0.04, "gain": 0.1}
PATTERN_DENSITY = 24.0  # beacons per m^2 for Sec. 4.3.1's equal-density comparison (all three cover)
PATTERN_SAMPLES = 40  # sample points per side of the unit square

# Tolerances of the computed tests (stated in the reasons).
ORDER_OF_MAGNITUDE = 10.0  # "same order": within this factor
SAME = 0.1  # relative difference below which two numbers count as equal
NEAR = 0.02  # m: "on" a circle or a line (crossing it)
CIRCLE_MARGIN = 0.05  # m: line samples at least this far from the circle (it is singular)
STRONG_RANK = 0.5  # Spearman rho for "visited more often" to count as shown
ALMOST_ALL = 0.9  # "almost all" cells
TRIANGLE_PATTERN = ("triangle_grid", "equilateral")  # deployment strategies that build the triangle grid
NO_SLIP_RUNS = 100  # at least this many Monte Carlo runs for Fig. 40 (cheap: 30 steps each)


class Finding(NamedTuple):
    """A claim's outcome: what we get (text with our numbers), the verdict and why."""

    verdict: str
    ours: str
    reason: str


@dataclass(frozen=True)
class Claim:
    """One thesis figure's statement and how we test it."""

    figure: str  # "42b"; "56 (2nd)" for the thesis's second caption 56
    section: str  # the thesis's section
    thesis: str  # the statement, quoted or paraphrased
    measure: Callable[[Any], dict]  # our numbers from a context.Context, computed now (JSON-able)
    judge: Callable[[dict], Finding]  # verdict from the numbers
    figures: tuple[str, ...] = ()  # our corresponding files, relative to ``out``
    illustration: bool = False  # a picture: "reproduced" also needs our figure drawn


def number(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}g}"


def steps_text(steps) -> str:
    """[3, 4, 5, 9] -> "3-5, 9"."""
    steps = sorted(int(s) for s in steps)
    if not steps:
        return "none"
    runs, start, prev = [], steps[0], steps[0]
    for s in steps[1:] + [None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        runs.append(f"{start}" if start == prev else f"{start}-{prev}")
        if s is not None:
            start = prev = s
    return ", ".join(runs)


def plain(value: Any) -> Any:
    """numpy scalars and arrays to JSON-able Python values (NaN/inf to None)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    return value


def circumcircle(tri: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (2,) and radius of the circle through the three points ``tri`` (3, 2)."""
    (ax, ay), (bx, by), (cx, cy) = np.asarray(tri, dtype=float)
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    centre = np.array([(a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d,
                       (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d])
    return centre, float(np.hypot(ax - centre[0], ay - centre[1]))


def spearman(a, b) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)
