"""Angle wrapping: the float version is the array version, bit for bit."""

from __future__ import annotations

import math

import numpy as np

from beaconswarm.agents.localization.geometry import wrap, wrap_angle


def test_wrap_of_a_float_is_wrap_angle_bit_for_bit():
    rng = np.random.default_rng(2)
    angles = np.concatenate([rng.uniform(-3 * math.pi, 3 * math.pi, 20000), rng.uniform(-50.0, 50.0, 5000),
                             [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, np.nextafter(3 * math.pi, 10), 2 * math.pi,
                              -2 * math.pi, 0.0, -0.0, 1e-300, 1e9, -1e9]])
    for a in angles:
        assert wrap(float(a)) == float(wrap_angle(a)), a
        assert math.copysign(1.0, wrap(float(a))) == math.copysign(1.0, float(wrap_angle(a)))  # even a zero's sign
    assert wrap(-math.pi) == math.pi  # (-pi, pi]
    assert math.isnan(wrap(float("nan")))


def test_wrap_lands_in_the_half_open_interval():
    for a in np.linspace(-40.0, 40.0, 4001):
        w = wrap(float(a))
        assert -math.pi < w <= math.pi
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9) and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
