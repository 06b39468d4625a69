"""A bad scenario is refused by `swarm run` before any process starts: file, key, reason; exit 2.

Every case runs through ``beaconswarm.launcher.cli.main`` in this interpreter, with process start-up
made to fail the test (:func:`no_process`): a refusal that came after a router, the world or an
agent had started would fail here, not pass. ``tests/e2e/test_bad_scenarios.py`` runs three of
them through a real ``swarm`` process (and shows that none is left behind).
"""

import re

import _posixsubprocess
import multiprocessing.process
import subprocess

import pytest

from beaconswarm.launcher.cli import main


@pytest.fixture
def no_process(monkeypatch):
    """Starting any process (subprocess, multiprocessing, the forkserver) fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("a process was started before the scenario was refused")

    monkeypatch.setattr(subprocess.Popen, "_execute_child", refuse)
    monkeypatch.setattr(_posixsubprocess, "fork_exec", refuse)  # multiprocessing's spawn and forkserver
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)


def swarm_run(capsys, *argv: str) -> tuple[int, str]:
    """``swarm ARGV`` in this interpreter: (exit code, stderr)."""
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    return code, capsys.readouterr().err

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
    # the radio models of bus.radio: each bad value names its key
    ("radio_negative_power", BASE + "[radio.propagation]\ntx_power = -1.0\n", "radio.propagation.tx_power", "> 0"),
    ("radio_exponent_zero", BASE + "[radio.propagation]\nexponent = 0\n", "radio.propagation.exponent", "> 0"),
    ("radio_unknown_curve", BASE + "[radio.propagation]\ncurve = 'qam'\n", "radio.propagation.curve", "Invalid enum value 'qam'"),
    ("radio_unknown_link_id", BASE + "[[radio.links]]\nsrc = ['r1']\ndst = ['zz']\nlatency = 2\n", "radio.links[0].dst[0]", "unknown agent id 'zz'"),
    ("radio_capacity_zero", BASE + "[radio.capacity]\nbits_per_tick = 0\n", "radio.capacity.bits_per_tick", ">= 1"),
    ("radio_negative_budget", BASE + "[radio.energy]\nbudget = -5.0\n", "radio.energy.budget", "> 0"),
    ("radio_jitter_unknown", BASE + "[radio.jitter]\ndistribution = 'pareto'\n", "radio.jitter.distribution", "Invalid enum value 'pareto'"),
]


@pytest.mark.parametrize("name, text, key, reason", CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_exit_2_names_file_and_key_no_process(no_process, capsys, tmp_path, monkeypatch, name, text, key, reason):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / "never.mcap"
    code, stderr = swarm_run(capsys, "run", str(path), "--out", str(out))
    assert code == 2
    assert str(path) in stderr and key in stderr and reason in stderr
    assert "Traceback" not in stderr
    assert not re.search(r"^tick \d+/\d+", stderr, re.M)  # nothing ran (no progress line; a reason may say "per tick")
    assert not out.exists() and not out.parent.joinpath("out").exists()


def test_coverage_bases_are_valid():
    """The [coverage] cases above are one bad key away from a scenario that loads."""
    from beaconswarm.agents.scenario.load import loads

    assert loads(COVERAGE).coverage.localization == "perfect"
    assert loads(COVERAGE_ESTIMATED).robots[0].body == "unicycle"
    assert loads(COVERAGE + "speed = 1.9\n").coverage.speed == 1.9  # 0.19 m per tick < D = 0.2 m
    assert loads("duration = 5.0\n" + COVERAGE + "settle = 4.9\n").coverage.settle == 4.9


def test_missing_scenario_file(no_process, capsys, tmp_path):
    code, stderr = swarm_run(capsys, "run", str(tmp_path / "nope.toml"))
    assert code == 2 and "nope.toml" in stderr


# --------------------------------------------------------------------------- bounds (issue 11)
# The hostile tester's inputs: each refused before any process starts, exit 2, file and key named,
# in well under a second each (before the bounds, some took 65-87 s).

import math  # noqa: E402 - the bounds' section of the file


def _star(n: int) -> str:
    """A simple ``n``-vertex mission around (0.5, 0.5) holding every position of BASE."""
    angles = [2 * math.pi * (i + 0.5) / n for i in range(n)]
    radii = [0.5 + 0.2 * ((i * 7919) % 101) / 100 for i in range(n)]  # 0.5 .. 0.7, deterministic
    points = ", ".join(f"[{0.5 + r * math.cos(a)!r}, {0.5 + r * math.sin(a)!r}]" for a, r in zip(angles, radii))
    return f"mission = [{points}]\n"


def _beacons(n: int) -> str:
    return 'name = "bad"\nbeacons = [' + ", ".join(f'{{id = "b{i}", position = [0.5, 0.5]}}' for i in range(n)) + "]\n"


PARTITION_BACKWARDS = "[[radio.partitions]]\nstart = 2.0\nend = 1.0\ngroups = [[\"r1\"]]\n"

BOUNDS = [
    ("id_of_100000_chars", BASE.replace('id = "b1"', 'id = "' + "b" * 100_000 + '"'), "beacons[0].id", "length <= 64"),
    ("name_of_a_million_chars", BASE.replace('name = "bad"', 'name = "' + "n" * 10**6 + '"'), "name", "length <= 64"),
    ("a_million_agents", _beacons(10**6), "MiB of TOML", "more than the 4 MiB a scenario may be"),  # ~32 MiB: unread
    ("5000_agents", _beacons(5000), "beacons", "a run holds at most 4096 agents"),  # counted before any is built
    ("duration_1e300", "duration = 1e300\n" + BASE, "duration", "<= 1000000000.0"),
    ("dt_1e-12", "dt = 1e-12\n" + BASE, "dt", ">= 1e-06"),
    ("dt_1e10", "dt = 1e10\nduration = 1e10\n" + BASE, "dt", "<= 1000000000.0"),
    ("10^8_ticks", "dt = 1e-6\nduration = 100.0\n" + BASE, "duration", "100000000 ticks, more than 1e+07"),
    ("array_100000_deep", BASE + "[coverage]\nobstacles = " + "[" * 100_000 + "]" * 100_000 + "\n", "coverage.obstacles", "nested more than 32 deep"),
    ("dotted_key_100000_parts", BASE + ".".join(["a"] * 100_000) + " = 1\n", "line 15", "more than 8 parts"),
    # A valid 6000-vertex mission is accepted (quickly): the refusal is the partition's, checked after it.
    ("mission_of_6000_vertices_passes", _star(6000) + BASE + PARTITION_BACKWARDS, "radio.partitions[0].end", "must be after start"),
    ("mission_far_away", "mission = [[0, 0], [1e300, 0], [0, 1e300]]\n" + BASE, "mission[1][0]", "must be within +-1e+06 m"),
]


@pytest.mark.parametrize("name, text, key, reason", BOUNDS, ids=[c[0] for c in BOUNDS])
def test_bounds_refused_fast_exit_2_naming_file_and_key(no_process, capsys, tmp_path, name, text, key, reason):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / "never.mcap"
    code, stderr = swarm_run(capsys, "run", str(path), "--out", str(out))
    assert code == 2, stderr[-2000:]
    assert str(path) in stderr and key in stderr and reason in stderr, stderr[-2000:]
    assert "Traceback" not in stderr and len(stderr) < 2000  # no value quoted whole
    assert not re.search(r"^tick \d+/\d+", stderr, re.M) and not out.exists()


def test_the_bounds_bases_are_valid():
    """The 6000-vertex case is refused only for its partition: without it, it loads."""
    from beaconswarm.agents.scenario.load import loads

    assert len(loads(_star(6000) + BASE).mission) == 6000
    assert len(loads(_beacons(4096)).beacons) == 4096


@pytest.mark.parametrize("option, value, reason", [
    ("--duration", "1e300", "--duration: must be a positive number of seconds, at most 1e+09"),
    ("--seed", str(2**64), "--seed: must be an integer from 0 to 9223372036854775807"),
    ("--duration", "1e8", "duration: 100000000.0 s of 0.1 s ticks is 1000000000 ticks, more than 1e+07"),
])
def test_overrides_out_of_bounds_exit_2(no_process, capsys, tmp_path, option, value, reason):
    path = tmp_path / "ok.toml"
    path.write_text(BASE)
    out = tmp_path / "never.mcap"
    code, stderr = swarm_run(capsys, "run", str(path), option, value, "--out", str(out))
    assert code == 2 and reason in stderr, stderr
    assert "Traceback" not in stderr and not out.exists()


def test_the_guard_catches_a_process(no_process):
    """What every case above relies on: with the guard on, a subprocess and a multiprocessing start fail."""
    with pytest.raises(AssertionError, match="a process was started"):
        subprocess.run(["true"])
    with pytest.raises(AssertionError, match="a process was started"):
        multiprocessing.get_context("spawn").Process(target=print).start()
