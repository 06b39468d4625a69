"""A bad scenario is refused by `swarm run` before any process starts: file, key, reason; exit 2."""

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
    assert "tick" not in result.stderr  # nothing ran
    assert not out.exists() and not out.parent.joinpath("out").exists()


def test_missing_scenario_file(swarm, tmp_path):
    result = swarm.run("run", str(tmp_path / "nope.toml"), timeout=60)
    assert result.returncode == 2 and "nope.toml" in result.stderr
