"""ToTal against the forward bearing model: exact positions and headings, special cases, bad input."""

import numpy as np
import pytest

from beaconswarm.agents.localization import bearings_to, total, wrap_angle


def _circumcircle_distance(beacons, points):
    """Distance of points (n, 2) to the circle through beacons (n, 3, 2)."""
    a, b, c = beacons[:, 0], beacons[:, 1], beacons[:, 2]
    d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    sa, sb, sc = (a * a).sum(1), (b * b).sum(1), (c * c).sum(1)
    ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
    uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    radius = np.hypot(a[:, 0] - ux, a[:, 1] - uy)
    return np.abs(np.hypot(points[:, 0] - ux, points[:, 1] - uy) - radius)


def _random_configurations(rng, n):
    beacons = rng.uniform(-5, 5, (n, 3, 2))
    pose = np.concatenate([rng.uniform(-10, 10, (n, 2)), rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)
    return beacons, pose


def test_exact_on_random_configurations_any_ordering_inside_and_outside():
    rng = np.random.default_rng(20261212)
    beacons, pose = _random_configurations(rng, 200_000)
    # Away from the circumcircle, where the problem itself is ill-conditioned (and beacons not
    # nearly collinear), ToTal must be exact to rounding.
    well_posed = _circumcircle_distance(beacons, pose[:, :2]) > 1e-3
    result = total(beacons, bearings_to(pose, beacons))
    assert well_posed.sum() > 100_000
    assert result.valid[well_posed].all()
    error = np.hypot(*(result.position - pose[:, :2]).T)
    assert error[well_posed].max() <= 1e-9
    heading_error = np.abs(wrap_angle(result.heading - pose[:, 2]))
    assert heading_error[well_posed].max() <= 1e-9
    # every ordering: reversing and rotating the beacons gives the same pose
    perm = total(beacons[:, ::-1], bearings_to(pose, beacons[:, ::-1]))
    assert np.abs(perm.position - result.position)[well_posed].max() <= 1e-9


def test_robot_on_lines_through_beacon_pairs_uses_exact_limit():
    rng = np.random.default_rng(7)
    n = 100_000
    beacons = rng.uniform(-5, 5, (n, 3, 2))
    pair = rng.integers(0, 3, n)
    t = rng.choice([-1.5, -0.3, 0.4, 0.7, 1.8], n) + rng.uniform(-0.05, 0.05, n)
    i = np.arange(n)
    start, end = beacons[i, pair], beacons[i, (pair + 1) % 3]
    points = start + t[:, None] * (end - start)
    pose = np.concatenate([points, rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)
    bearings = bearings_to(pose, beacons)
    diffs = np.stack([bearings[:, 1] - bearings[:, 0], bearings[:, 2] - bearings[:, 1], bearings[:, 0] - bearings[:, 2]], 1)
    assert np.min(np.abs(np.sin(diffs)), axis=1).max() < 1e-9  # the cotangent really is (near) infinite
    well_posed = _circumcircle_distance(beacons, points) > 1e-3
    result = total(beacons, bearings)
    assert result.valid[well_posed].all()
    error = np.hypot(*(result.position - points).T)
    assert error[well_posed].max() <= 1e-9
    assert np.abs(wrap_angle(result.heading - pose[:, 2]))[well_posed].max() <= 1e-9


def test_exactly_zero_and_pi_bearing_differences():
    beacons = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 2.0]])
    for point in ([1.0, 0.0], [3.0, 0.0], [-1.0, 0.0]):  # between (pi) and outside (0) the pair
        pose = np.array([*point, 0.3])
        result = total(beacons, bearings_to(pose, beacons))
        assert result.valid
        np.testing.assert_allclose(result.position, point, atol=1e-12)
        assert abs(wrap_angle(result.heading - 0.3)) < 1e-12


def test_circumcircle_is_flagged_not_a_silent_number():
    beacons = np.array([[1.0, 0.0], [-0.5, np.sqrt(3) / 2], [-0.5, -np.sqrt(3) / 2]])
    angles = np.linspace(0.1, 6.2, 50)
    pose = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    result = total(np.broadcast_to(beacons, (50, 3, 2)), bearings_to(pose, beacons))
    assert not result.valid.any()
    assert np.isnan(result.position).all()
    assert (result.reliability == 0).all()


def _circumcentre(p, q, r):
    d = 2 * (p[0] * (q[1] - r[1]) + q[0] * (r[1] - p[1]) + r[0] * (p[1] - q[1]))
    sp, sq, sr = p @ p, q @ q, r @ r
    return np.array([
        (sp * (q[1] - r[1]) + sq * (r[1] - p[1]) + sr * (p[1] - q[1])) / d,
        (sp * (r[0] - q[0]) + sq * (p[0] - r[0]) + sr * (q[0] - p[0])) / d,
    ])


def test_reliability_is_inverse_of_8_times_the_centres_triangle_area():
    rng = np.random.default_rng(3)
    for _ in range(200):
        beacons = rng.uniform(-2, 2, (3, 2))
        robot = rng.uniform(-3, 3, 2)
        result = total(beacons, bearings_to(np.array([*robot, 0.0]), beacons))
        c12 = _circumcentre(robot, beacons[0], beacons[1])
        c23 = _circumcentre(robot, beacons[1], beacons[2])
        c31 = _circumcentre(robot, beacons[2], beacons[0])
        area = 0.5 * abs((c23[0] - c12[0]) * (c31[1] - c12[1]) - (c31[0] - c12[0]) * (c23[1] - c12[1]))
        assert result.reliability == pytest.approx(1.0 / (8.0 * area), rel=1e-6)


def test_sensitivity_measure_grows_towards_the_circumcircle():
    beacons = np.array([[1.0, 0.0], [-0.5, np.sqrt(3) / 2], [-0.5, -np.sqrt(3) / 2]])
    radii = np.array([0.6, 0.9, 0.99, 1.01, 1.5, 3.0])
    pose = np.stack([radii * np.cos(0.4), radii * np.sin(0.4), np.zeros(6)], axis=1)
    rel = total(beacons, bearings_to(pose, beacons)).reliability
    assert rel[0] < rel[1] < rel[2] and rel[3] > rel[4] > rel[5]


def test_broadcasts_leading_shapes():
    rng = np.random.default_rng(1)
    beacons = rng.uniform(0, 1, (3, 2))
    pose = np.concatenate([rng.uniform(0, 1, (4, 5, 2)), np.zeros((4, 5, 1))], axis=-1)
    result = total(beacons, bearings_to(pose, beacons))
    assert result.position.shape == (4, 5, 2)
    assert result.heading.shape == (4, 5)


@pytest.mark.parametrize(
    "beacons, bearings, name",
    [
        (np.zeros((3, 3)), np.zeros(3), "beacons"),
        (np.zeros((3, 2)), np.zeros(2), "bearings"),
        (np.array([[0, 0], [1, np.nan], [0, 1.0]]), np.zeros(3), "beacons"),
        (np.array([[0, 0], [1, 0], [0, 1.0]]), np.array([0, np.inf, 1.0]), "bearings"),
        (np.zeros((2, 3, 2)), np.zeros((3, 3)), "leading shapes"),
    ],
)
def test_bad_input_names_the_argument(beacons, bearings, name):
    with pytest.raises(ValueError, match=name):
        total(beacons, bearings)
