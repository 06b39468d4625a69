"""MissionSpace.travel: straight moves that stop at the boundary and at obstacles."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.space import MissionSpace

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
#: A 1 mm wall from y = 0.1 to 0.9 at x = 0.5.
WALL = ((0.5, 0.1), (0.501, 0.1), (0.501, 0.9), (0.5, 0.9))


def along(start, end, spacing=2e-4):
    """Points of the segment start -> end at most ``spacing`` apart, ends included, (n, 2)."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    n = max(2, int(np.ceil(np.linalg.norm(end - start) / spacing)) + 1)
    return start + np.linspace(0.0, 1.0, n)[:, None] * (end - start)


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def test_a_thin_wall_stops_a_jump_whose_end_is_free():
    space = MissionSpace.polygon(SQUARE, [WALL])
    start, end = np.array([0.2, 0.5]), np.array([0.8, 0.5])
    assert space.contains(np.array([start, end])).all()  # both ends free: only the path can tell
    got = space.travel(start, end)
    assert got[1] == 0.5
    assert got[0] == pytest.approx(0.5 - 1e-9, abs=1e-12)  # just before the wall
    assert space.contains(along(start, got)).all()
    # A slanted jump over the wall stops on the wall's line too, on the segment.
    end = np.array([0.9, 0.7])
    got = space.travel(start, end)
    assert got[0] == pytest.approx(0.5 - 1e-9 * 0.7 / np.hypot(0.7, 0.2), abs=1e-12)
    assert abs(cross(got - start, end - start)) < 1e-12
    assert space.contains(along(start, got)).all()


def test_a_clear_move_returns_the_end_exactly():
    space = MissionSpace.polygon(SQUARE, [WALL])
    end = [0.1 + 0.2, 0.7000000000000001]  # values that no arithmetic on the segment would give back
    got = space.travel(np.array([0.2, 0.5]), np.array(end))
    assert got.shape == (2,) and got.tolist() == end
    # Passing beside the wall's end, and a move of length zero.
    assert space.travel([0.4, 0.95], [0.6, 0.95]).tolist() == [0.6, 0.95]
    assert space.travel([0.3, 0.3], [0.3, 0.3]).tolist() == [0.3, 0.3]


def test_a_move_leaving_the_boundary_stops_at_it():
    space = MissionSpace.polygon(SQUARE)
    got = space.travel([0.5, 0.5], [1.5, 0.5])
    assert got.tolist() == [pytest.approx(1.0 - 1e-9, abs=1e-12), 0.5]
    assert space.contains(got[None, :])[0]
    got = space.travel([0.5, 0.5], [-0.5, -0.5])  # out through the corner
    np.testing.assert_allclose(got, [1e-9 / np.sqrt(2)] * 2, atol=1e-12)
    assert space.contains(got[None, :])[0]
    # A non-convex mission: both ends in the L, the straight path crosses the notch.
    ell = MissionSpace.polygon(((0, 0), (1, 0), (1, 0.5), (0.5, 0.5), (0.5, 1), (0, 1)))
    start, end = np.array([0.25, 0.9]), np.array([0.9, 0.25])
    assert ell.contains(np.array([start, end])).all()
    got = ell.travel(start, end)
    assert got[0] == pytest.approx(0.5 - 1e-9 / np.sqrt(2), abs=1e-12)
    assert ell.contains(along(start, got)).all() and not ell.contains(along(got, end)).all()


def test_a_start_outside_omega_is_returned_unchanged():
    space = MissionSpace.polygon(SQUARE, [((0.2, 0.2), (0.4, 0.2), (0.4, 0.4), (0.2, 0.4))])
    assert space.travel([0.3, 0.3], [0.8, 0.8]).tolist() == [0.3, 0.3]  # inside the obstacle
    assert space.travel([1.5, 0.5], [0.5, 0.5]).tolist() == [1.5, 0.5]  # outside the boundary


def test_the_back_off_never_goes_behind_the_start_and_a_boundary_start_can_leave_inward():
    space = MissionSpace.polygon(SQUARE, [WALL])
    start = np.array([0.5 - 1e-10, 0.5])  # closer to the wall than the back-off
    assert space.travel(start, [0.8, 0.5]).tolist() == start.tolist()
    # A robot parked in a corner of the mission is not stuck there.
    assert space.contains(np.zeros((1, 2)))[0]
    assert space.travel([0.0, 0.0], [0.2, 0.1]).tolist() == [0.2, 0.1]


def test_random_moves_never_enter_an_obstacle_nor_leave_the_mission():
    room = ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0))
    box = ((1.3, 0.3), (1.6, 0.35), (1.55, 0.7), (1.35, 0.6))  # a tilted quadrilateral
    wall = ((0.8, 0.05), (0.805, 0.05), (0.805, 0.7), (0.8, 0.7))  # 5 mm thick
    space = MissionSpace.polygon(room, [wall, box])
    rng = np.random.default_rng(2024)
    starts = rng.uniform([0, 0], [2, 1], size=(20000, 2))
    starts = starts[space.contains(starts)][:2000]
    assert len(starts) == 2000
    ends = starts + rng.uniform(-0.6, 0.6, size=starts.shape)  # some leave the room
    clipped = 0
    for start, end in zip(starts, ends):
        got = space.travel(start, end)
        assert space.contains(along(start, got)).all(), (start, end, got)
        assert abs(cross(got - start, end - start)) <= 1e-12  # on the segment ...
        assert np.dot(got - start, end - start) >= 0 and np.linalg.norm(got - start) <= np.linalg.norm(end - start)
        if got.tolist() == end.tolist():
            continue
        # ... and stopped only where the rest of the way really leaves Omega.
        clipped += 1
        assert not space.contains(along(got, end)).all(), (start, end, got)
    assert 200 < clipped < 1800  # both kinds of moves were exercised


@pytest.mark.parametrize("start, inward, outward", [
    ((1.0, 0.5), (0.9, 0.5), (1.1, 0.5)),  # right side: ray casting calls it outside
    ((0.5, 1.0), (0.5, 0.9), (0.5, 1.2)),  # top side
    ((1.0, 1.0), (0.9, 0.9), (1.1, 1.0)),  # top-right corner
])
def test_a_start_on_any_side_moves_inward_and_is_stopped_outward(start, inward, outward):
    """A robot standing on the mission's edge (a valid scenario start) is never frozen there."""
    space = MissionSpace.unit_square()
    start = np.array(start)
    assert np.array_equal(space.travel(start, np.array(inward)), np.array(inward))
    assert np.array_equal(space.travel(start, np.array(outward)), start)
