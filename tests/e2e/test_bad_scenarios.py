"""A bad scenario is refused by `swarm run` before any process starts: file, key, reason; exit 2."""

import re

import pytest

BASE = """
name = "bad"
[[beacons]]
id = "b1"
position = [0.2, 0.2]
[[beacons]]
id = "b2"
position = [0.8, 0.2]
[[beacons]]
id = "b3"
position = [0.5, 0.8]
[[robots]]
id = "r1"
pose = [0.5, 0.5, 0.0]
"""

DEPLOY = BASE.replace('[[robots]]\nid = "r1"\npose = [0.5, 0.5, 0.0]\n', '[[robots]]\nid = "r1"\npose = [0.5, 0.5, 0.0]\nlocalize = false\n') + "[deployment]\n"

#: A minimal valid coverage run: one robot, perfect localization (no beacons needed).
COVERAGE = """
name = "bad"
[[robots]]
id = "r1"
pose = [0.1, 0.1, 0.0]
[coverage]
localization = "perfect"
"""
#: The same robot localizing (on 3 beacons, so the beacon check passes) on a holonomic body.
COVERAGE_ESTIMATED = COVERAGE.replace("[[robots]]", BASE.split('name = "bad"\n')[1].split("[[robots]]")[0] + "[[robots]]").replace(
    'localization = "perfect"', 'localization = "estimated"'
)

CASES = [
    ("unknown_key", BASE + "colour = 'red'\n", "colour", "unknown key"),
    ("bad_probability", BASE + "[radio.loss]\nmodel = 'bernoulli'\np = 1.5\n", "radio.loss.p", ""),
    ("negative_variance", BASE.replace('position = [0.2, 0.2]', 'position = [0.2, 0.2]\nvariance = -1.0'), "beacons[0].variance", ""),
    ("duplicate_id", BASE.replace('id = "b2"', 'id = "b1"'), "beacons[1].id", "duplicate"),
    ("outside_mission", BASE.replace("[0.5, 0.8]", "[1.5, 0.8]"), "beacons[2].position", "outside"),
    ("zero_dt", "dt = 0.0\n" + BASE, "dt", ""),
    ("not_toml", "name = \n", "invalid TOML", ""),
    # [deployment]: refused before anything starts, naming the key
    ("deploy_negative_budget", DEPLOY + "budget = -1\n", "deployment.budget", ">= 0"),
    ("deploy_zero_d_max", DEPLOY + "d_max = 0.0\n", "deployment.d_max", "> 0"),
    ("deploy_unknown_deployer", DEPLOY + 'placement = "carried"\ndeployers = [{id = "r9"}]\n', "deployment.deployers[0].id", "unknown robot id 'r9'"),
    ("deploy_anchor_outside", DEPLOY.replace("[0.5, 0.8]", "[0.5, 1.8]"), "beacons[2].position", "outside"),
    ("deploy_two_anchors", DEPLOY.replace('[[beacons]]\nid = "b3"\nposition = [0.5, 0.8]\n', ""), "beacons", "at least 3"),
    ("deploy_bad_algorithm", DEPLOY + "algorithm = 3\n", "deployment.algorithm", ""),
    ("deploy_carried_without_deployers", DEPLOY + 'placement = "carried"\n', "deployment.deployers", "at least one deployer"),
    # [coverage]: refused before anything starts, naming the key
    ("coverage_unknown_strategy", COVERAGE + 'strategy = "F9"\n', "coverage.strategy", "Invalid enum value 'F9'"),
    ("coverage_speed_reaches_radius", COVERAGE + "speed = 2.0\n", "coverage.speed", "not less than the sensing radius (0.2 m)"),  # 2.0 x 0.1 s = D
    ("coverage_obstacle_outside", COVERAGE + "obstacles = [[[0.5, 0.5], [1.5, 0.5], [0.5, 0.7]]]\n", "coverage.obstacles[0]", "outside the mission"),
    ("coverage_start_in_obstacle", COVERAGE + "obstacles = [[[0.05, 0.05], [0.2, 0.05], [0.2, 0.2], [0.05, 0.2]]]\n", "robots[0].pose", "inside an obstacle"),
    ("coverage_bump_end_before_start", COVERAGE + '[coverage.density]\nkind = "bumps"\n[[coverage.density.bumps]]\ncentre = [0.5, 0.5]\nspread = 0.1\nstart = 2.0\nend = 1.0\n', "coverage.density.bumps[0].end", "must be after start"),
    ("coverage_grid_density_missing_file", COVERAGE + '[coverage.density]\nkind = "grid"\nfile = "no_such_density.npy"\n', "coverage.density.file", "no_such_density.npy"),
    ("coverage_settle_not_before_end", "duration = 5.0\n" + COVERAGE + "settle = 5.0\n", "coverage.settle", "not shorter than the run"),
    ("coverage_estimated_holonomic", COVERAGE_ESTIMATED.replace("pose = [0.1, 0.1, 0.0]\n", 'pose = [0.1, 0.1, 0.0]\nbody = "holonomic"\n'), "robots[0].body", 'needs body = "unicycle"'),
    ("coverage_unknown_key", COVERAGE + "foo = 1\n", "coverage.foo", "unknown key"),
    ("coverage_density_kind_missing", COVERAGE + '[coverage.density]\nfile = "density.npy"\n', "coverage.density.kind", "missing"),
]


@pytest.mark.parametrize("name, text, key, reason", CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_exit_2_names_file_and_key_no_process(swarm, tmp_path, name, text, key, reason):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / "never.mcap"
    result = swarm.run("run", str(path), "--out", str(out), timeout=60)
    assert result.returncode == 2
    assert str(path) in result.stderr and key in result.stderr and reason in result.stderr
    assert "Traceback" not in result.stderr
    assert not re.search(r"^tick \d+/\d+", result.stderr, re.M)  # nothing ran (no progress line; a reason may say "per tick")
    assert not out.exists() and not out.parent.joinpath("out").exists()


def test_coverage_bases_are_valid():
    """The [coverage] cases above are one bad key away from a scenario that loads."""
    from agents.scenario.load import loads

    assert loads(COVERAGE).coverage.localization == "perfect"
    assert loads(COVERAGE_ESTIMATED).robots[0].body == "unicycle"
    assert loads(COVERAGE + "speed = 1.9\n").coverage.speed == 1.9  # 0.19 m per tick < D = 0.2 m
    assert loads("duration = 5.0\n" + COVERAGE + "settle = 4.9\n").coverage.settle == 4.9


def test_missing_scenario_file(swarm, tmp_path):
    result = swarm.run("run", str(tmp_path / "nope.toml"), timeout=60)
    assert result.returncode == 2 and "nope.toml" in result.stderr
