"""``swarm bench localization``: batched ToTal and the variance map, each beside a baseline.

Baselines measured in the same run: the same ToTal algorithm as a compiled C loop (-O3 -march=native, built with
the system C compiler into a temporary folder, if one is available) and the same numpy code
without blocking (one pass over the whole batch: the "straightforward numpy" version); for the
variance map, a direct per-point evaluation of ``total_covariance`` at the grid's bearings.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


from beaconswarm.agents.localization.covariance import predicted_bearings, total_covariance, variance_map
from beaconswarm.agents.localization.geometry import bearings_to
from beaconswarm.agents.localization.params import beacons_table1
from beaconswarm.agents.localization.total import _total_block, total

_C_SOURCE = r"""
#include <math.h>
/* ToTal written the fast way: each cot as cos/sin of one sincos (one division, no tan), the third
   cot from the other two (T31 = (1 - T12 T23) / (T12 + T23), Eq. 8), one reciprocal of the determinant for both
   coordinates and the 1/|D| output. */
void total_c(long n, const double *b, const double *a, double *out) {
  for (long i = 0; i < n; i++) {
    const double *bb = b + 6 * i, *aa = a + 3 * i;
    double x1 = bb[0] - bb[2], y1 = bb[1] - bb[3], x3 = bb[4] - bb[2], y3 = bb[5] - bb[3];
    double s12, c12, s23, c23;
    sincos(aa[1] - aa[0], &s12, &c12);
    sincos(aa[2] - aa[1], &s23, &c23);
    double t12 = c12 / s12, t23 = c23 / s23;
    double t31 = (1.0 - t12 * t23) / (t12 + t23);
    double x12 = x1 + t12 * y1, y12 = y1 - t12 * x1;
    double x23 = x3 - t23 * y3, y23 = y3 + t23 * x3;
    double x31 = (x3 + x1) + t31 * (y3 - y1), y31 = (y3 + y1) - t31 * (x3 - x1);
    double k31 = x1 * x3 + y1 * y3 + t31 * (x1 * y3 - x3 * y1);
    double inv = 1.0 / ((x12 - x23) * (y23 - y31) - (y12 - y23) * (x23 - x31));
    double xr = bb[2] + k31 * (y12 - y23) * inv, yr = bb[3] + k31 * (x23 - x12) * inv;
    double th = atan2(bb[1] - yr, bb[0] - xr) - aa[0];
    if (th > M_PI) th -= 2 * M_PI; else if (th <= -M_PI) th += 2 * M_PI;
    out[4 * i] = xr; out[4 * i + 1] = yr; out[4 * i + 2] = th; out[4 * i + 3] = fabs(inv);
  }
}
"""


def _compile_c(folder: Path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    src, lib = folder / "total.c", folder / "libtotal.so"
    src.write_text(_C_SOURCE)
    done = subprocess.run([cc, "-O3", "-march=native", "-D_GNU_SOURCE", "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"], capture_output=True)
    if done.returncode != 0:
        return None
    fn = ctypes.CDLL(str(lib)).total_c
    fn.argtypes = [ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    return fn


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run(quick: bool = False) -> dict:
    """Measure; returns seconds per 10^6 triangulations and per 10^6-point variance map, with ratios."""
    n = 100_000 if quick else 1_000_000
    repeats = 2 if quick else 5
    rng = np.random.default_rng(0)
    beacons = rng.uniform(-5, 5, (n, 3, 2))
    pose = np.concatenate([rng.uniform(-10, 10, (n, 2)), rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)
    bearings = bearings_to(pose, beacons)
    per_million = 1e6 / n
    result: dict = {"n": n}
    result["total_numpy_blocked_s"] = _best_of(lambda: total(beacons, bearings), repeats) * per_million

    def unblocked():
        out = np.empty((n, 5))
        _total_block(beacons.reshape(n, 6), bearings, out)

    result["total_numpy_unblocked_s"] = _best_of(unblocked, repeats) * per_million
    with tempfile.TemporaryDirectory() as tmp:
        fn = _compile_c(Path(tmp))
        if fn is not None:
            out = np.empty((n, 4))
            result["total_c_loop_s"] = _best_of(lambda: fn(n, beacons.ctypes.data, bearings.ctypes.data, out.ctypes.data), repeats) * per_million
            result["total_ratio_to_c"] = result["total_numpy_blocked_s"] / result["total_c_loop_s"]
        else:
            result["total_c_loop_s"] = None
            result["total_ratio_to_c"] = None
    result["total_ratio_unblocked_to_blocked"] = result["total_numpy_unblocked_s"] / result["total_numpy_blocked_s"]

    side = 300 if quick else 1000
    xs = np.linspace(0.0, 1.0, side)
    b = beacons_table1()
    result["variance_map_points"] = side * side
    result["variance_map_s"] = _best_of(lambda: variance_map(b, xs, xs, 0.01, 0.001), repeats)
    # Baseline: ToTal + total_covariance at every grid point's bearings (what a naive map does).
    sub = xs[:: max(1, side // 100)]
    bear = predicted_bearings(b, sub, sub)
    t_ref = _best_of(lambda: total_covariance(np.broadcast_to(b, bear.shape[:2] + (3, 2)), bear, 0.01, 0.001), repeats)
    result["variance_map_baseline_s"] = t_ref * (side * side) / (sub.size * sub.size)
    result["variance_map_ratio_baseline_to_map"] = result["variance_map_baseline_s"] / result["variance_map_s"]
    return result


def format_table(result: dict) -> str:
    lines = [f"localization benchmark ({result['n']} triangulations per batch; seconds per 10^6)"]
    lines.append(f"  ToTal numpy, blocked         {result['total_numpy_blocked_s']:.4f} s")
    lines.append(f"  ToTal numpy, one pass        {result['total_numpy_unblocked_s']:.4f} s   ratio {result['total_ratio_unblocked_to_blocked']:.2f}x")
    if result["total_c_loop_s"] is not None:
        lines.append(f"  ToTal compiled C loop        {result['total_c_loop_s']:.4f} s   numpy/C ratio {result['total_ratio_to_c']:.2f}x (target <= 1.5)")
    else:
        lines.append("  ToTal compiled C loop        (no C compiler found)")
    lines.append(f"variance map, {result['variance_map_points']} points: {result['variance_map_s']:.4f} s (target <= 1 s for 10^6)")
    lines.append(f"  baseline ToTal + total_covariance per point: {result['variance_map_baseline_s']:.4f} s "
                 f"({result['variance_map_ratio_baseline_to_map']:.1f}x slower)")
    return "\n".join(lines)
