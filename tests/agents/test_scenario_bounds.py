"""The scenario bounds (``agents.scenario.schema.MAX_*``): each one admits its limit and refuses
one step past it, before anything expensive runs, naming the file and the key."""

from __future__ import annotations

import importlib
import math
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.scenario import ScenarioError

#: The loader module itself (``agents.scenario.load`` the attribute is the ``load`` function).
L = importlib.import_module("beaconswarm.agents.scenario.load")

BASE = """\
name = "bounds"
[[beacons]]
id = "b1"
position = [0.45, 0.45]
[[beacons]]
id = "b2"
position = [0.55, 0.45]
[[beacons]]
id = "b3"
position = [0.5, 0.55]
[[robots]]
id = "r1"
pose = [0.5, 0.5, 0.0]
"""


def refused(text: str, key: str, reason: str = "", source: str = "s.toml") -> str:
    """Assert that ``text`` is refused naming ``source`` and ``key`` (and ``reason``); the message."""
    with pytest.raises(ScenarioError) as caught:
        sc.loads(text, source)
    message = str(caught.value)
    assert message.startswith(f"{source}: {key}: "), message
    assert reason in message, message
    return message


def star(n: int, centre: float = 0.5, radius: float = 0.4, seed: int = 0) -> list[tuple[float, float]]:
    """A simple star-shaped polygon of ``n`` vertices; the disc of ``radius / 2`` is inside it."""
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = radius * rng.uniform(0.5, 1.0, n)
    return [(centre + float(ri * math.cos(ai)), centre + float(ri * math.sin(ai))) for ai, ri in zip(a, r)]


def mission(vertices: list[tuple[float, float]]) -> str:
    return "mission = [" + ", ".join(f"[{x!r}, {y!r}]" for x, y in vertices) + "]\n"


def beacons(n: int, prefix: str = "b") -> str:
    return "beacons = [" + ", ".join(f'{{id = "{prefix}{i}", position = [0.5, 0.5]}}' for i in range(n)) + "]\n"


def test_base_is_valid():
    assert sc.agent_ids(sc.loads(BASE)) == ["b1", "b2", "b3", "r1"]


# --------------------------------------------------------------------------- ids and names


def test_an_id_of_max_length_is_accepted_one_more_is_refused():
    ok = sc.loads(BASE.replace('id = "b1"', f'id = "{"b" * sc.MAX_ID_LENGTH}"'))
    assert len(ok.beacons[0].id) == sc.MAX_ID_LENGTH
    refused(BASE.replace('id = "b1"', f'id = "{"b" * (sc.MAX_ID_LENGTH + 1)}"'), "beacons[0].id", f"length <= {sc.MAX_ID_LENGTH}")


def test_a_huge_id_is_refused_without_quoting_it():
    message = refused(BASE.replace('id = "r1"', f'id = "{"r" * 100_000}"'), "robots[0].id", "length <=")
    assert len(message) < 200


def test_a_name_of_max_length_is_accepted_one_more_is_refused():
    assert len(sc.loads(BASE.replace('"bounds"', '"' + "n" * sc.MAX_NAME_LENGTH + '"')).name) == sc.MAX_NAME_LENGTH
    message = refused(BASE.replace('"bounds"', '"' + "n" * 10**6 + '"'), "name", f"length <= {sc.MAX_NAME_LENGTH}")
    assert len(message) < 200


def test_partition_members_and_deployers_are_ids_too():
    long = "x" * (sc.MAX_ID_LENGTH + 1)
    refused(BASE + f'[[radio.partitions]]\nstart = 0.0\nend = 1.0\ngroups = [["{long}"]]\n', "radio.partitions[0].groups[0][0]", "length <=")
    refused(BASE + f'[deployment]\nplacement = "carried"\ndeployers = [{{id = "{long}"}}]\n', "deployment.deployers[0].id", "length <=")


def test_a_struct_built_in_code_is_held_to_the_same_id_and_name_lengths():
    s = sc.loads(BASE)
    with pytest.raises(ScenarioError, match=r"beacons\[0\]\.id: 65 characters, more than 64"):
        sc.validate(msgspec.structs.replace(s, beacons=(msgspec.structs.replace(s.beacons[0], id="b" * 65),) + s.beacons[1:]))
    with pytest.raises(ScenarioError, match=r"name: 1000000 characters, more than 64"):
        sc.validate(msgspec.structs.replace(s, name="n" * 10**6))


def test_a_spawned_agent_is_held_to_the_id_rules():
    assert sc.agent("beacon", {"id": "b" * sc.MAX_ID_LENGTH, "position": [0.5, 0.5]}).id == "b" * sc.MAX_ID_LENGTH
    for bad, reason in [("b" * (sc.MAX_ID_LENGTH + 1), "length <="), ("a/b", "valid key chunk"), ("", "valid key chunk"), ("world", "reserved")]:
        with pytest.raises(ScenarioError, match="spawn: id: ") as caught:
            sc.agent("beacon", {"id": bad, "position": [0.5, 0.5]}, source="spawn")
        assert reason in str(caught.value)


# --------------------------------------------------------------------------- agents


def test_max_agents_are_accepted_one_more_is_refused():
    s = sc.loads('name = "many"\n' + beacons(sc.MAX_AGENTS))
    assert len(s.beacons) == sc.MAX_AGENTS
    refused('name = "many"\n' + beacons(sc.MAX_AGENTS + 1), "beacons", f"at most {sc.MAX_AGENTS} agents")
    robots = "robots = [" + ", ".join(f'{{id = "r{i}", pose = [0.5, 0.5, 0.0]}}' for i in range(10)) + "]\n"
    refused('name = "many"\n' + beacons(sc.MAX_AGENTS - 5) + robots, "robots", f"{sc.MAX_AGENTS + 5} agents")


def test_the_agent_count_is_checked_before_any_agent_is_looked_at():
    # The last beacon is broken; the count is what is reported, so no agent was converted.
    text = 'name = "many"\n' + beacons(sc.MAX_AGENTS).replace("]\n", ', {id = "bad", colour = "red"}]\n')
    start = time.perf_counter()
    refused(text, "beacons", f"{sc.MAX_AGENTS + 1} beacons")
    assert time.perf_counter() - start < 5.0


def test_a_deployment_budget_counts_towards_the_agents():
    deploy = BASE.replace('pose = [0.5, 0.5, 0.0]\n', 'pose = [0.5, 0.5, 0.0]\nlocalize = false\n') + "[deployment]\n"
    assert sc.loads(deploy + f"budget = {sc.MAX_AGENTS - 4}\n").deployment.budget == sc.MAX_AGENTS - 4
    refused(deploy + f"budget = {sc.MAX_AGENTS - 3}\n", "deployment.budget", f"at most {sc.MAX_AGENTS - 4}")


# --------------------------------------------------------------------------- numbers and time


def test_seed_fits_int64():
    assert sc.loads(f"seed = {sc.MAX_SEED}\n" + BASE).seed == 2**63 - 1
    refused(f"seed = {sc.MAX_SEED + 1}\n" + BASE, "seed", "<= 9223372036854775807")
    refused(BASE + f"[deployment]\nbudget = {2**64}\n", "deployment.budget", "<= 9223372036854775807")  # every integer


def test_an_integer_past_pythons_digit_limit_is_invalid_toml_not_a_traceback():
    refused("seed = " + "9" * 5000 + "\n" + BASE, "invalid TOML", "integer too long")


@pytest.mark.parametrize("dt, duration, key, reason", [
    (1e-12, 1.0, "dt", f">= {sc.MIN_DT}"),
    (1e10, 1e10, "dt", "<= 1000000000.0"),
    (0.1, 1e300, "duration", "<= 1000000000.0"),
    (1e-6, 100.0, "duration", "100000000 ticks, more than 1e+07"),
    (0.1, float(sc.MAX_TICKS) * 0.1 + 1.0, "duration", "ticks, more than"),
])
def test_time_bounds_are_refused(dt, duration, key, reason):
    refused(f"dt = {dt!r}\nduration = {duration!r}\n" + BASE, key, reason)


@pytest.mark.parametrize("dt, duration", [
    (sc.MIN_DT, sc.MIN_DT * sc.MAX_TICKS),  # the shortest tick, as many ticks as allowed
    (sc.MAX_DURATION, sc.MAX_DURATION),  # one tick of the longest run
    (sc.MAX_DURATION / sc.MAX_TICKS, sc.MAX_DURATION),  # the longest run in as many ticks as allowed
])
def test_time_at_the_bounds_is_accepted_and_its_last_tick_fits_int64_ns(dt, duration):
    s = sc.loads(f"dt = {dt!r}\nduration = {duration!r}\n" + BASE)
    last = sc.tick_time_ns(s, sc.n_ticks(s))
    assert sc.n_ticks(s) <= sc.MAX_TICKS and 0 < last < 2**63 and last <= sc.MAX_TIME_NS


def test_a_struct_built_in_code_with_unbounded_time_is_refused_not_overflowed():
    s = sc.loads(BASE)
    for changes, key in [({"dt": 1e-300}, "dt"), ({"duration": 1e300}, "duration"), ({"dt": 1e-6, "duration": 1e9}, "duration")]:
        with pytest.raises(ScenarioError, match=f"<scenario>: {key}: "):
            sc.validate(msgspec.structs.replace(s, **changes))


def test_overrides_are_bounded():
    s = sc.loads(BASE)
    assert sc.with_overrides(s, seed=sc.MAX_SEED).seed == sc.MAX_SEED
    for seed in (sc.MAX_SEED + 1, -1, 10**5000):
        with pytest.raises(ScenarioError, match="--seed: must be an integer from 0 to 9223372036854775807"):
            sc.with_overrides(s, seed=seed)
    for duration in (1e300, 10**5000, math.inf, 0.0):
        with pytest.raises(ScenarioError, match="--duration: "):
            sc.with_overrides(s, duration=duration)
    with pytest.raises(ScenarioError, match=r"\(with overrides\): duration: .* ticks, more than"):
        sc.with_overrides(s, duration=1e8)  # within MAX_DURATION, but 10^9 ticks of 0.1 s


# --------------------------------------------------------------------------- geometry


def test_a_6000_vertex_mission_is_accepted_quickly():
    text = mission(star(6000)) + BASE
    start = time.perf_counter()
    s = sc.loads(text)
    assert len(s.mission) == 6000 and time.perf_counter() - start < 5.0  # ~0.4 s; 65 s before


def test_max_vertices_are_accepted_one_more_is_refused():
    assert len(sc.loads(mission(star(sc.MAX_VERTICES)) + BASE).mission) == sc.MAX_VERTICES
    refused(mission(star(sc.MAX_VERTICES + 1)) + BASE, "mission", f"length <= {sc.MAX_VERTICES}")


COVERAGE = 'name = "c"\n[[robots]]\nid = "r1"\npose = [0.5, 0.5, 0.0]\n[coverage]\nlocalization = "perfect"\n'


def test_obstacles_share_the_vertex_budget_and_are_counted():
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    obstacle = "[" + ", ".join(f"[{x!r}, {y!r}]" for x, y in star(sc.MAX_VERTICES - 4, 0.2, 0.1)) + "]"
    assert len(sc.loads(mission(square) + COVERAGE + f"obstacles = [{obstacle}]\n").coverage.obstacles[0]) == sc.MAX_VERTICES - 4
    five = square + [(0.0, 0.5)]  # one more mission vertex (on the left side) is one too many
    refused(mission(five) + COVERAGE + f"obstacles = [{obstacle}]\n", "coverage.obstacles", f"{sc.MAX_VERTICES + 1} polygon vertices")
    small = "[[0.1, 0.1], [0.12, 0.1], [0.1, 0.12]]"
    refused(COVERAGE + f"obstacles = [{', '.join([small] * (sc.MAX_OBSTACLES + 1))}]\n", "coverage.obstacles", f"length <= {sc.MAX_OBSTACLES}")


def test_coordinates_are_bounded():
    big = sc.MAX_COORDINATE
    square = [(-big, -big), (big, -big), (big, big), (-big, big)]
    assert sc.loads(mission(square) + BASE).mission[2] == (big, big)
    refused(mission([(0.0, 0.0), (1e300, 0.0), (0.0, 1e300)]) + BASE, "mission[1][0]", f"within +-{big:g} m")
    refused(COVERAGE + "obstacles = [[[0.1, 0.1], [2e6, 0.1], [0.1, 0.2]]]\n", "coverage.obstacles[0][1][0]", "within")


def test_waypoints_are_bounded():
    points = ", ".join(["[0.5, 0.5]"] * (sc.MAX_WAYPOINTS + 1))
    refused(BASE + f'[robots.path]\nkind = "waypoints"\npoints = [{points}]\n', "robots[0].path.points", f"length <= {sc.MAX_WAYPOINTS}")


def test_positions_times_mission_vertices_is_bounded():
    vertices = star(sc.MAX_VERTICES)
    room = sc.MAX_POINT_TESTS // sc.MAX_VERTICES  # positions a 10 000-vertex mission admits
    robots = "robots = [" + ", ".join(f'{{id = "r{i}", pose = [0.5, 0.5, 0.0], localize = false}}' for i in range(room)) + "]\n"
    assert len(sc.loads('name = "m"\n' + mission(vertices) + robots).robots) == room
    robots = robots.replace("]\n", ', {id = "one_more", pose = [0.5, 0.5, 0.0], localize = false}]\n')
    refused('name = "m"\n' + mission(vertices) + robots, "mission", "vertex-position pairs")


def test_a_grid_too_fine_to_count_is_refused_not_overflowed():
    refused(COVERAGE + "grid = 1e-320\nradius = 1.0\n", "coverage.grid", "grid cells")


def test_a_density_file_must_be_a_bounded_regular_file(tmp_path):
    refused(COVERAGE + f'[coverage.density]\nkind = "grid"\nfile = "{tmp_path}"\n', "coverage.density.file", "not a regular file")
    refused(COVERAGE + '[coverage.density]\nkind = "grid"\nfile = "/dev/zero"\n', "coverage.density.file", "not a regular file")
    huge = tmp_path / "huge.npy"
    with huge.open("wb") as f:
        f.truncate(sc.MAX_DENSITY_FILE_BYTES + 1)  # sparse: no disk used
    refused(COVERAGE + f'[coverage.density]\nkind = "grid"\nfile = "{huge}"\n', "coverage.density.file", "MiB, more than")


# --------------------------------------------------------------------------- the file itself


def test_file_size_limit(tmp_path):
    pad = sc.MAX_FILE_BYTES - len(BASE) - 1  # a comment line of this many "#" fills the limit exactly
    assert len(BASE + "#" * pad + "\n") == sc.MAX_FILE_BYTES
    assert sc.loads(BASE + "#" * pad + "\n").name == "bounds"
    with pytest.raises(ScenarioError, match=r"^s\.toml: 4\.0 MiB of TOML, more than the 4 MiB"):
        sc.loads(BASE + "#" * (pad + 1) + "\n", "s.toml")
    sparse = tmp_path / "huge.toml"
    with sparse.open("wb") as f:
        f.truncate(2**30)  # a 1 GiB file: refused after reading one byte past the limit
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"huge\.toml: 1024\.0 MiB of TOML"):
        sc.load(sparse)
    assert time.perf_counter() - start < 2.0


@pytest.mark.parametrize("depth", [100, 100_000])
def test_deep_nesting_is_refused_before_tomllib_recurses(depth):
    refused(BASE + "[coverage]\nobstacles = " + "[" * depth + "]" * depth + "\n", "coverage.obstacles", f"nested more than {sc.MAX_NESTING} deep (line {BASE.count(chr(10)) + 2})")
    refused("x = {a = " * depth + "1" + "}" * depth + "\n" + BASE, "x", "nested more than")


def test_nesting_at_the_limit_reaches_the_schema():
    # MAX_NESTING levels pass the pre-check (the schema then refuses the unknown key).
    refused("x = " + "[" * sc.MAX_NESTING + "]" * sc.MAX_NESTING + "\n" + BASE, "x", "unknown key")


def test_brackets_in_strings_and_comments_do_not_count():
    text = "# " + "{" * 100 + "\n" + BASE.replace('"bounds"', '"' + "[" * 50 + '"')
    refused(text, "name", "valid key chunk")  # the name's own problem, not nesting
    refused("x = '''\n" + "[" * 100 + "\n'''\n" + 'y = """' + "{" * 100 + '"""\n' + BASE, "x", "unknown key")


def test_long_dotted_keys_are_refused_before_tomllib_squares_them():
    refused(BASE + ".".join(["a"] * (sc.MAX_KEY_PARTS + 1)) + " = 1\n", f"line {BASE.count(chr(10)) + 1}", f"more than {sc.MAX_KEY_PARTS} parts")
    refused(BASE + "[" + ".".join(['"q"'] * 100_000) + "]\n", f"line {BASE.count(chr(10)) + 1}", "parts")
    refused(".".join(["a"] * sc.MAX_KEY_PARTS) + " = 1\n" + BASE, "a", "unknown key")  # at the limit: parsed


def test_recursion_and_memory_errors_are_a_scenario_error(monkeypatch):
    """The safety net under the pre-check: tomllib's own RecursionError, or running out of memory."""
    monkeypatch.setattr(L, "_structure_problem", lambda text: None)  # as if the pre-check missed it
    with pytest.raises(ScenarioError, match=r"^deep\.toml: nested too deeply to parse"):
        sc.loads("x = " + "[" * 100_000 + "]" * 100_000 + "\n", "deep.toml")

    def out_of_memory(text: str) -> dict:
        raise MemoryError

    monkeypatch.setattr(L.tomllib, "loads", out_of_memory)
    with pytest.raises(ScenarioError, match=r"^big\.toml: too large to parse"):
        sc.loads(BASE, "big.toml")


def test_a_scenario_whose_canonical_toml_would_not_fit_is_refused(monkeypatch):
    """What a recording attaches must reload: a big file whose defaults would push it past the limit."""
    monkeypatch.setattr(L, "MAX_FILE_BYTES", 16 * 1024)  # the same rule, at a size a test can afford

    def robots(n: int) -> str:
        return 'name = "m"\nrobots = [' + ", ".join(f'{{id = "r{i}", pose = [0.5, 0.5, 0.0], localize = false}}' for i in range(n)) + "]\n"

    text = robots(40)  # ~2.3 KiB of file, ~19 KiB of canonical TOML
    assert L.MAX_FILE_BYTES // 8 < len(text) < L.MAX_FILE_BYTES
    with pytest.raises(ScenarioError, match=r"^s\.toml: its canonical TOML \(what a recording attaches\) would be"):
        sc.loads(text, "s.toml")
    assert len(sc.loads(robots(20)).robots) == 20  # ~9.5 KiB of canonical TOML: fits


def test_loading_a_file_names_it(tmp_path: Path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ScenarioError, match=f"^{path}: x: arrays and inline tables nested"):
        sc.load(path)


@pytest.mark.parametrize("text, key", [
    ("k" * 100_000 + " = 1\n" + BASE, "k" * 300 + "... (100000 characters)"),  # an unknown key, clipped
    (BASE + 'behaviour = {kind = "' + "k" * 100_000 + '"}\n', "robots[0].behaviour.kind"),
    ('name = "m"\n' + beacons(3) + "robots = [" + ", ".join(f'{{id = "{"r" * 60}{i:04d}", pose = [0.5, 0.5, 0.0], localize = false}}' for i in range(2000))
     + ']\n[deployment]\nplacement = "carried"\ndeployers = [{id = "nobody"}]\n', "deployment.deployers[0].id"),  # lists 2000 robot ids
])
def test_messages_never_quote_a_huge_value(text, key):
    message = refused(text, key)
    assert len(message) < 1500, len(message)
