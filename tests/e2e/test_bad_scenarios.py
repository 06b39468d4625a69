"""A bad scenario is refused by a real ``swarm run`` process before it starts any other: file, key,
reason, exit 2, nothing left behind. Three cases of ``tests/launcher/test_bad_scenarios.py`` (which
runs them all in one interpreter): a schema error, a bound checked before the file is read, and a
bad override."""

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

CASES = [
    ("unknown_key", BASE + "colour = 'red'\n", [], "colour", "unknown key"),
    ("a_million_agents", 'name = "bad"\nbeacons = [' + ", ".join(f'{{id = "b{i}", position = [0.5, 0.5]}}' for i in range(10**6)) + "]\n",
     [], "MiB of TOML", "more than the 4 MiB a scenario may be"),
    ("seed_past_toml", BASE, ["--seed", str(2**64)], "--seed", "must be an integer from 0 to 9223372036854775807"),
]


@pytest.mark.parametrize("name, text, options, key, reason", CASES, ids=[c[0] for c in CASES])
def test_a_real_swarm_refuses_a_bad_scenario_before_any_process(swarm, tmp_path, name, text, options, key, reason):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / "never.mcap"
    result = swarm.run("run", str(path), *options, "--out", str(out), timeout=60)  # asserts no process is left
    assert result.returncode == 2, result.stderr[-2000:]
    assert key in result.stderr and reason in result.stderr and (options or str(path) in result.stderr)
    assert "Traceback" not in result.stderr and len(result.stderr) < 2000
    assert not re.search(r"^tick \d+/\d+", result.stderr, re.M) and not out.exists()
