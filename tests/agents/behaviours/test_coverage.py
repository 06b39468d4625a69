"""The ``coverage`` robot behaviour on the in-process runtime (the same protocol cores as processes).

Checked from the recordings: with perfect localization on a lossless radio the robots' true
paths are the pure library's (``agents.coverage.simulate``) to 1e-9 m; the shipped scenarios
visit every reachable cell, send deltas far smaller than full maps and end with identical
maps after a partition under 30 % loss; walls are never crossed; the local gradient (Eq. 37)
stops at local maxima (Fig. 57); mixed coverage meets C_th where it claims; same digest twice.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.coverage import params as P
from beaconswarm.agents.scenario import coverage as cov
from beaconswarm.bus import keys, messages
from beaconswarm.bus.codec import decoder
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import inspect, reader

SCENARIOS = Path(__file__).parents[3] / "launcher" / "scenarios"

FOUR = """
name = "four"
seed = 3
dt = 0.1
duration = {duration}

[[robots]]
id = "r1"
pose = [0.1, 0.1, 0.0]
[[robots]]
id = "r2"
pose = [0.9, 0.9, 0.0]
[[robots]]
id = "r3"
pose = [0.1, 0.9, 0.0]
[[robots]]
id = "r4"
pose = [0.9, 0.1, 0.0]

[coverage]
localization = "perfect"
strategy = "{strategy}"
"""


def run(s: scn.Scenario, tmp_path: Path, name: str = "run") -> Path:
    out = tmp_path / f"{name}.mcap"
    result = execute_inproc(s, out)
    assert result.stopped == "completed" and result.completed_ticks == scn.n_ticks(s)
    return out


def truths(path: Path) -> dict[tuple[str, int], tuple[float, float]]:
    """True (x, y) of every agent at every tick it has a truth."""
    decode = decoder(messages.Truths).decode
    out = {}
    for record in reader.records(path):
        if keys.split(record.key)[1] == keys.TRUTHS:
            for t in decode(record.data).each():
                out[(t.id, t.tick)] = t.pose[:2]
    return out


def events(path: Path, kind: str) -> list[messages.Event]:
    decode = decoder(messages.Event).decode
    out = []
    for record in reader.records(path):
        if keys.split(record.key)[1] == keys.EVENT:
            e = decode(record.data)
            if e.kind == kind:
                out.append(e)
    return out


def max_deviation(path: Path, s: scn.Scenario) -> float:
    """Largest distance between a robot's recorded true position and the library's, any tick."""
    library = cov.library_run(s)
    robots = cov.setup(s).robots
    recorded = truths(path)
    worst, compared = 0.0, 0
    for t in range(scn.n_ticks(s) + 1):
        for i, robot in enumerate(robots):
            if (robot, t) in recorded:
                worst = max(worst, float(np.linalg.norm(np.asarray(recorded[(robot, t)]) - library.positions[t, i])))
                compared += 1
    assert compared >= scn.n_ticks(s) * len(robots)
    return worst


@pytest.mark.parametrize("strategy", ["F3", "F2", "gradient"])
def test_processes_reproduce_the_library_to_1e_9_m(strategy, tmp_path):
    s = scn.loads(FOUR.format(duration=20.0, strategy=strategy))
    path = run(s, tmp_path)
    assert max_deviation(path, s) <= 1e-9
    section = inspect.summarize(path)["coverage"]
    assert section["map_messages"] > 0 and section["acks"] > 0  # they did merge over the radio
    moved = [section["travel"][r] for r in ("r1", "r2", "r3", "r4")]
    assert min(moved) > 0.1


def test_the_shipped_coverage_run_visits_everything_with_small_deltas(tmp_path):
    s = scn.load(SCENARIOS / "coverage.toml")
    path = run(s, tmp_path)
    summary = inspect.summarize(path)
    c = summary["coverage"]
    assert c["visited"]["fraction"] == 1.0 and c["all_visited_at"] is not None
    assert c["map_bytes"] <= 0.2 * c["full_map_bytes"]
    assert c["maps_agree"]["all"] is True  # the settle phase: robots that met last agree
    assert summary["localization"]["rmse"] < 0.1  # they covered on their EKF estimates
    assert summary["radio"]["dropped"].get("loss", 0) > 0
    assert sum(c["energy_j"].values()) > 0


def test_after_a_partition_under_30_percent_loss_the_maps_become_identical(tmp_path):
    s = scn.load(SCENARIOS / "explore_partition.toml")
    path = run(s, tmp_path)
    c = inspect.summarize(path)["coverage"]
    assert c["maps_agree"]["all"] is True
    assert len(c["maps_agree"]["pairs"]) == 6
    # bounded: from the start of the settle phase, the ticks until every robot's latest map digest is the same
    settle_from = scn.n_ticks(s) - round(s.coverage.settle / s.dt)
    latest: dict[str, str] = {}
    agreed_at = None
    for e in sorted(events(path, "map"), key=lambda e: (e.tick, e.agent)):
        latest[e.agent] = e.data["digest"]
        if e.tick >= settle_from and len(latest) == 4 and len(set(latest.values())) == 1:
            agreed_at = e.tick if agreed_at is None else agreed_at
        elif e.tick >= settle_from:
            agreed_at = None
    assert agreed_at is not None and agreed_at - settle_from <= 15


def test_the_non_convex_room_is_covered_without_crossing_a_wall(tmp_path):
    s = scn.load(SCENARIOS / "coverage_obstacles.toml")
    path = run(s, tmp_path)
    c = inspect.summarize(path)["coverage"]
    assert c["reachable"] == c["cells"]
    assert c["visited"]["fraction"] == 1.0
    assert c["verified"]["through_obstacles"] == 0 and c["verified"]["segments"] >= 3 * scn.n_ticks(s)
    # and the path itself, sampled every 0.5 mm, never enters a wall
    space = cov.setup(s).space
    recorded = truths(path)
    for robot in ("r1", "r2", "r3"):
        path_xy = np.array([recorded[(robot, t)] for t in range(scn.n_ticks(s) + 1)])
        for a, b in zip(path_xy[:-1], path_xy[1:]):
            n = max(2, int(np.linalg.norm(b - a) / 5e-4) + 2)
            samples = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            assert space.contains(samples).all()


def test_without_routes_planning_the_walls_would_trap_robots():
    """Routes are on by default for a non-convex mission (off, F3 visits only a few cells)."""
    s = scn.load(SCENARIOS / "coverage_obstacles.toml")
    st = cov.setup(s)
    assert st.routes is not None and not cov.is_convex(st.space)
    assert cov.is_convex(cov.space_of(scn.loads(FOUR.format(duration=1.0, strategy="F3"))))


def test_the_local_gradient_stops_at_local_maxima_over_the_bus(tmp_path):
    """Fig. 57: from the first starts both robots stop at local maxima of F, the global one (P1)
    neglected; from the second starts one of them reaches P1."""
    reached = []
    for k, starts in enumerate(P.GRADIENT_STARTS):
        text = f"""
name = "fig57_{k}"
seed = 0
dt = 0.1
duration = 40.0
[[robots]]
id = "r1"
pose = [{starts[0][0]}, {starts[0][1]}, 0.0]
[[robots]]
id = "r2"
pose = [{starts[1][0]}, {starts[1][1]}, 0.0]
[coverage]
localization = "perfect"
strategy = "gradient"
"""
        s = scn.loads(text)
        path = run(s, tmp_path, f"fig57_{k}")
        assert max_deviation(path, s) <= 1e-9
        recorded = truths(path)
        end = scn.n_ticks(s)
        final = np.array([recorded[("r1", end)], recorded[("r2", end)]])
        before = np.array([recorded[("r1", end - 20)], recorded[("r2", end - 20)]])
        assert np.max(np.linalg.norm(final - before, axis=1)) < 2e-3  # they stopped
        reached.append([bool(np.linalg.norm(p - np.array(P.GLOBAL_MAXIMUM)) < 0.06) for p in final])
    assert reached[0] == [False, False]
    assert any(reached[1])


def test_mixed_coverage_meets_c_th_where_it_claims(tmp_path):
    text = FOUR.format(duration=25.0, strategy="F3") + """
[coverage.static]
count = 20
threshold = 0.9
r_min = 1.5
"""
    s = scn.loads(text)
    path = run(s, tmp_path)
    c = inspect.summarize(path)["coverage"]
    static = c["static"]
    assert static is not None and static["sites"] >= 1 and static["claimed_cells"] > 0
    assert static["joined"] == static["sites"]  # every site became a beacon process
    assert static["met"] is True and static["claimed_min"] >= 0.9
    # the robots heard them and covered the residual: no robot sits on a static sensor at the end
    claim = events(path, "static_claim")[0]
    assert claim.data["complete"] is True and len(claim.data["region"]) == claim.data["informative"] > 100
    sites = np.array(claim.data["sites"])
    recorded = truths(path)
    end = scn.n_ticks(s)
    for robot in ("r1", "r2", "r3", "r4"):
        assert np.min(np.linalg.norm(sites - np.asarray(recorded[(robot, end)]), axis=1)) > 0.01


def test_same_scenario_and_seed_give_the_same_digest(tmp_path):
    s = scn.with_overrides(scn.load(SCENARIOS / "coverage.toml"), duration=6.0)
    a = inspect.summarize(run(s, tmp_path, "a"))["digest"]
    b = inspect.summarize(run(s, tmp_path, "b"))["digest"]
    assert a == b
    other = inspect.summarize(run(scn.with_overrides(s, seed=2), tmp_path, "c"))["digest"]
    assert other != a


def test_a_grid_density_file_is_sensed_and_travels_inside_the_recording(tmp_path):
    """``density = {kind = "grid"}``: the world senses the file's values; the recording carries the
    file, so inspect needs nothing outside it (the file is gone by then)."""
    values = np.zeros((20, 20))
    values[14:18, 2:6] = 5.0  # one hot block in the top-left corner
    values += 0.01
    folder = tmp_path / "scenario"
    folder.mkdir()
    np.save(folder / "hot.npy", values)
    text = FOUR.format(duration=6.0, strategy="gradient").replace(
        'strategy = "gradient"', 'strategy = "gradient"\n[coverage.density]\nkind = "grid"\nfile = "hot.npy"')
    (folder / "s.toml").write_text(text)
    s = scn.load(folder / "s.toml")
    assert s.coverage.density.sha256 and Path(s.coverage.density.file).is_absolute()
    path = run(s, tmp_path)
    (folder / "hot.npy").unlink()
    c = inspect.summarize(path)["coverage"]
    assert "error" not in c and c["F_final"] > 0
    # r3 starts at (0.1, 0.9), inside the block's reach: the local gradient takes it up into the block
    recorded = truths(path)
    end = np.asarray(recorded[("r3", scn.n_ticks(s))])
    assert 0.1 <= end[0] <= 0.3 and 0.7 <= end[1] <= 0.9
    # swarm verify runs it again from the recording alone (the file restored from it)
    from beaconswarm.launcher.verify import verify

    assert verify(path)["identical"]


def test_a_moving_bump_is_followed_by_the_gradient(tmp_path):
    """A moving target (``velocity``): the robot's map keeps the newest samples, so the local
    gradient follows the bump across the square; a still bump keeps the robot where it was."""
    ends = {}
    for speed in (0.0, 0.01):
        text = f"""
name = "moving"
seed = 0
dt = 0.1
duration = 40.0
[[robots]]
id = "r1"
pose = [0.3, 0.5, 0.0]
[coverage]
localization = "perfect"
strategy = "gradient"
[coverage.density]
kind = "bumps"
[[coverage.density.bumps]]
centre = [0.3, 0.5]
spread = 0.1
velocity = [{speed}, 0.0]
"""
        s = scn.loads(text)
        recorded = truths(run(s, tmp_path, f"moving{speed}"))
        ends[speed] = np.asarray(recorded[("r1", scn.n_ticks(s))])
    assert np.linalg.norm(ends[0.0] - [0.3, 0.5]) < 0.03
    assert np.linalg.norm(ends[0.01] - [0.7, 0.5]) < 0.1  # the bump is at x = 0.3 + 0.01 * 40


def test_a_robot_that_cannot_move_says_so_once_per_episode():
    """The world holds the robot (its pose never changes) while its step keeps commanding moves:
    after STALL_TICKS ticks it records ``stalled``, once, and again only after it moved."""
    from beaconswarm.agents.behaviours import coverage as behaviour
    from beaconswarm.agents.coverage.robot import sensing_margin
    from beaconswarm.agents.world import sensors
    from beaconswarm.bus.messages import Sense

    s = scn.loads(FOUR.format(duration=10.0, strategy="F3"))
    st = cov.setup(s)
    robot = behaviour.CoverageBehaviour(s.robots[0], s)
    pose = (0.1, 0.1, 0.0)

    def sense(tick, at):
        cells = st.grid.cells_within(np.asarray(at[:2]), st.params.sensing.radius + sensing_margin(st.grid))
        reading = sensors.density_reading(cells, st.density(st.grid.centres[cells], tick * s.dt))
        return Sense(sim_ns=0, tick=tick, agent="r1", pose=at, readings={"density": reading})

    stalls = []
    for tick in range(3 * behaviour.STALL_TICKS):
        result = robot.step(tick, 0, sense(tick, pose), [])
        assert result.actuation is not None and np.hypot(*result.actuation) > 0  # it keeps trying
        stalls += [(tick, data) for kind, data in result.events if kind == "stalled"]
    assert [t for t, _ in stalls] == [behaviour.STALL_TICKS]
    assert stalls[0][1]["position"] == [0.1, 0.1] and stalls[0][1]["ticks"] == behaviour.STALL_TICKS
    # it moves (the world lets it), then is held again: a second episode
    moved = (0.12, 0.11, 0.0)
    robot.step(100, 0, sense(100, moved), [])
    again = []
    for tick in range(101, 101 + behaviour.STALL_TICKS + 2):
        again += [tick for kind, _ in robot.step(tick, 0, sense(tick, moved), []).events if kind == "stalled"]
    assert len(again) == 1


def test_a_robot_s_own_strategy_overrides_the_table_s(tmp_path):
    """r1 says ``strategy = "gradient"`` in its behaviour: it climbs to a maximum and stops, while
    r2 (the table's F3) explores cell after cell. Out of radio range of each other."""
    text = """
name = "own_strategy"
seed = 3
dt = 0.1
duration = 20.0
[[robots]]
id = "r1"
pose = [0.1, 0.1, 0.0]
behaviour = {kind = "coverage", strategy = "gradient"}
[[robots]]
id = "r2"
pose = [0.9, 0.9, 0.0]
[radio]
range = 0.05
[coverage]
localization = "perfect"
strategy = "F3"
"""
    s = scn.loads(text)
    assert s.robots[0].behaviour.strategy == "gradient" and s.robots[1].behaviour.strategy is None
    path = run(s, tmp_path)
    recorded = truths(path)
    end = scn.n_ticks(s)
    assert np.linalg.norm(np.asarray(recorded[("r1", end)]) - np.asarray(recorded[("r1", end - 20)])) < 2e-3
    cells = {r: {e.data["cell"] for e in events(path, "visit") if e.agent == r} for r in ("r1", "r2")}
    assert len(cells["r1"]) <= 3 and len(cells["r2"]) >= 10
