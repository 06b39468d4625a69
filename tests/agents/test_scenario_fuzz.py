"""Fuzzing the scenario loader: whatever the input, the outcome is a Scenario or a ScenarioError.

Inputs start from the shipped scenarios (``launcher/scenarios/*.toml``) and are mutated as data
(values, keys, types, nesting, duplication) and as text (characters, lines), or are random
bytes; special cases aim at the bounds (deep nesting, huge numbers, NaN / inf, unicode and
huge ids). Any other exception escaping the loader (or ``swarm run``'s path to it) is a bug.
Reproducible in CI: ``derandomize=True`` and no example database.
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import tempfile
import tomllib
from pathlib import Path
from typing import Any
from unittest import mock

import msgspec
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.scenario import ScenarioError
from beaconswarm.launcher import cli
from beaconswarm.launcher import scenarios as shipped

SCENARIOS = sorted(Path(shipped.__file__).parent.glob("*.toml"))
TEXTS = {p.stem: p.read_text() for p in SCENARIOS}
DOCS = {name: tomllib.loads(text) for name, text in TEXTS.items()}
SOURCE = "fuzz.toml"

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _field_names(struct: type, seen: set[type]) -> set[str]:
    """Every field name of ``struct`` and the Structs it holds (to mutate keys that mean something)."""
    if struct in seen:
        return set()
    seen.add(struct)
    names: set[str] = set()
    for field in msgspec.structs.fields(struct):
        names.add(field.encode_name)
        for inner in _structs_in(field.type):
            names |= _field_names(inner, seen)
    return names


def _structs_in(tp: Any) -> list[type]:
    """The msgspec Struct types inside a type annotation (unions, tuples, Annotated, Optional)."""
    if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
        return [tp]
    return [s for arg in getattr(tp, "__args__", ()) for s in _structs_in(arg)]


KNOWN_KEYS = sorted(_field_names(sc.Scenario, set()) | {"kind", "model", "drops", "strategy", "every"})
TAG_VALUES = ["thesis", "waypoints", "none", "bernoulli", "gilbert_elliott", "uniform", "bumps", "grid",
              "coverage", "designer", "deployer", "path_follower", "position_server", "holonomic", "unicycle",
              "static", "carried", "direct", "covered", "duration", "perfect", "estimated", "best", "lsq", "F3"]

# --------------------------------------------------------------------------- values

numbers = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, 1, -1, 3, 2**31, 2**63 - 1, 2**63, 2**64, -(2**63) - 1, 10**30, 10**4000]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e-320, 1e-12, 1e-6, 0.1, 0.5, 1e6, 1e9, 1e10, 1e300, 1.7e308,
                     math.nan, math.inf, -math.inf]),
)
strings = st.one_of(
    st.text(max_size=30),
    st.sampled_from(TAG_VALUES + ["", "b1", "r1", "world", "a/b", "x" * 64, "x" * 65, "é", "😀", "\x00", "\x7f"]),
    st.sampled_from([65, 1000, 100_000]).map(lambda n: "x" * n),  # past MAX_ID_LENGTH, and far past
)
scalars = st.one_of(numbers, strings, st.booleans())
keys = st.one_of(st.sampled_from(KNOWN_KEYS), st.text(max_size=12))
values = st.recursive(
    scalars,
    lambda children: st.one_of(st.lists(children, max_size=6), st.dictionaries(keys, children, max_size=5)),
    max_leaves=25,
)


# --------------------------------------------------------------------------- TOML out


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch < " " or ch == "\x7f":
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any) -> str:
    """Any tree of dicts, lists and scalars as one inline TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value) if abs(value) < 10**4000 else "1" + "0" * 4400  # past int()'s digit limit
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_string(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(type(value))


def to_toml(doc: dict[str, Any]) -> str:
    """A document as TOML: one ``key = inline value`` line per top-level key."""
    return "".join(f"{_toml_string(str(k))} = {_toml_value(v)}\n" for k, v in doc.items())


# --------------------------------------------------------------------------- the property


def outcome(data: bytes | str) -> sc.Scenario | ScenarioError:
    """What the loader makes of ``data``: a Scenario or a ScenarioError naming the source; any
    other exception propagates (and fails the test)."""
    try:
        s = sc.loads(data, SOURCE)
    except ScenarioError as exc:
        assert str(exc).startswith(f"{SOURCE}: "), str(exc)
        assert len(str(exc)) < 2000, len(str(exc))  # a hostile value is never quoted whole
        event(f"refused: {str(exc)[len(SOURCE) + 2:].split(':')[0][:30]}")  # --hypothesis-show-statistics
        return exc
    assert isinstance(s, sc.Scenario)
    event("accepted")
    # What a recording attaches must load back as the same scenario.
    assert sc.loads(sc.to_toml_bytes(s), "canonical") == s
    return s


def _nodes(tree: Any) -> list[tuple[Any, Any]]:
    """``(container, key)`` of every value in ``tree`` (dict keys, list indices)."""
    out: list[tuple[Any, Any]] = []
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else ()
    for key, value in list(items):
        out.append((tree, key))
        out.extend(_nodes(value))
    return out


def _no_real_plugins(doc: dict[str, Any]) -> None:
    """A mutated ``plugins`` list must not import real modules (the fuzz could name ``antigravity``)."""
    plugins = doc.get("plugins")
    if isinstance(plugins, list):
        doc["plugins"] = [f"no_such_plugin_{abs(hash(p)) % 1000}" if isinstance(p, str) else p for p in plugins]


def mutate(doc: dict[str, Any], data: st.DataObject) -> dict[str, Any]:
    """``doc`` after 1-4 random mutations (values, keys, types, nesting, duplication)."""
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        nodes = _nodes(doc)
        op = data.draw(st.sampled_from(["replace", "delete", "add", "wrap", "nest", "stringify", "multiply"]), label="op")
        if op == "add" or not nodes:
            target = data.draw(st.sampled_from([doc] + [c[k] for c, k in nodes if isinstance(c[k], (dict, list))]), label="into")
            if isinstance(target, dict):
                target[data.draw(keys, label="key")] = data.draw(values, label="value")
            else:
                target.append(data.draw(values, label="value"))
            continue
        container, key = data.draw(st.sampled_from(nodes), label="node")
        if op == "replace":
            container[key] = data.draw(values, label="value")
        elif op == "delete":
            del container[key]
        elif op == "wrap":
            container[key] = [container[key]]
        elif op == "nest":
            depth = data.draw(st.sampled_from([2, 31, 33, 200]), label="depth")
            for _ in range(depth):
                container[key] = [container[key]]
        elif op == "stringify":
            container[key] = str(container[key])[:200]
        elif op == "multiply" and isinstance(container[key], list) and container[key]:
            container[key] = container[key] * data.draw(st.sampled_from([2, 10, 500, 5000]), label="times")
    _no_real_plugins(doc)
    return doc


@FUZZ
@given(name=st.sampled_from(sorted(DOCS)), data=st.data())
def test_mutated_shipped_scenarios_load_or_are_refused(name, data):
    outcome(to_toml(mutate(DOCS[name], data)))


@FUZZ
@given(name=st.sampled_from(sorted(TEXTS)), data=st.data())
def test_text_mutations_of_shipped_scenarios_load_or_are_refused(name, data):
    text = TEXTS[name]
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        at = data.draw(st.integers(0, len(text)), label="at")
        kind = data.draw(st.sampled_from(["insert", "delete", "line"]), label="kind")
        if kind == "insert":
            text = text[:at] + data.draw(st.text(alphabet="[]{}\"'#=.,\n 0123456789abexyz_-+\\:", max_size=12), label="chars") + text[at:]
        elif kind == "delete":
            text = text[:at] + text[at + data.draw(st.integers(1, 40), label="length"):]
        else:
            lines = text.splitlines(keepends=True)
            i = data.draw(st.integers(0, max(len(lines) - 1, 0)), label="line")
            lines.insert(i, lines[i] if lines and data.draw(st.booleans(), label="copy") else data.draw(st.text(max_size=30), label="new") + "\n")
            text = "".join(lines)
    if "plugins" not in text:  # a random edit that spells a plugins key could import anything
        outcome(text)


@FUZZ
@given(st.binary(max_size=3000))
def test_random_bytes_load_or_are_refused(data):
    outcome(data)


@FUZZ
@given(
    name=st.sampled_from(sorted(DOCS)),
    field=st.sampled_from(["seed", "dt", "duration", "name", "mission", "beacons", "robots", "sensors", "radio"]),
    value=st.one_of(
        numbers,
        strings,
        st.integers(0, 200_000).map(lambda n: "b" * n),  # ids and names of every length
        st.integers(0, 100_000).map(lambda d: {"deep": "[" * d + "]" * d}),  # nesting, as raw text
        st.lists(st.tuples(numbers, numbers), min_size=0, max_size=8),  # polygons of odd numbers
    ),
)
def test_extreme_values_in_every_top_level_field_load_or_are_refused(name, field, value):
    doc = copy.deepcopy(DOCS[name])
    if isinstance(value, dict):  # raw nesting: spliced in as text (a tree that deep cannot be built)
        outcome(to_toml({k: v for k, v in doc.items() if k != field}) + f"{field} = {value['deep'] or '1'}\n")
        return
    doc[field] = value
    outcome(to_toml(doc))


@FUZZ
@given(
    ident=st.one_of(st.text(max_size=80), st.integers(0, 100_000).map(lambda n: "r" * n)),
    x=numbers,
    kind=st.sampled_from(["beacon", "robot"]),
)
def test_spawned_agents_are_an_agent_or_a_scenario_error(ident, x, kind):
    spec = {"id": ident, "position": [x, 0.5]} if kind == "beacon" else {"id": ident, "pose": [x, 0.5, 0.0]}
    try:
        agent = sc.agent(kind, spec, source="spawn")
    except ScenarioError as exc:
        assert str(exc).startswith("spawn: ") and len(str(exc)) < 2000
    else:
        assert agent.id == ident and len(ident) <= sc.MAX_ID_LENGTH


def _cli_run(path: Path, *options: str) -> tuple[int, str]:
    """``swarm run PATH OPTIONS`` in this process, with nothing launched: the scenario is loaded
    and the overrides applied (what ``launch`` does first), then the run is skipped."""

    def launch(s: sc.Scenario, args: Any) -> int:
        sc.with_overrides(s, seed=args.seed, duration=args.duration)
        return 0

    err = io.StringIO()
    with mock.patch("beaconswarm.launcher.commands.run.launch", launch), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(["run", str(path), *options])
        except SystemExit as exc:  # argparse refusing an option's format
            code = int(exc.code or 0)
    return code, err.getvalue()


@settings(FUZZ, max_examples=40)
@given(
    name=st.sampled_from(sorted(DOCS)),
    data=st.data(),
    seed=st.one_of(st.none(), st.sampled_from(["0", "7", str(2**63 - 1), str(2**63), "-1", "1" + "0" * 30, "x"])),
    duration=st.one_of(st.none(), st.sampled_from(["1", "0.5", "1e300", "1e9", "nan", "inf", "-1", "0"])),
)
def test_the_cli_maps_every_bad_scenario_to_exit_2(name, data, seed, duration):
    options = [*(["--seed", seed] if seed is not None else []), *(["--duration", duration] if duration is not None else [])]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.toml"
        path.write_text(to_toml(mutate(DOCS[name], data)))
        code, err = _cli_run(path, *options)
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err
    if code == 2:  # the file, an option, or the scenario after the options (with_overrides names it so)
        assert str(path) in err or "--seed" in err or "--duration" in err or "(with overrides)" in err, err


def test_the_cli_refuses_the_issues_cases_with_exit_2(tmp_path):
    base = TEXTS["demo"]
    cases = {
        "huge_id.toml": base.replace('id = "r1"', 'id = "' + "r" * 100_000 + '"', 1),
        "deep.toml": "x = " + "[" * 100_000 + "]" * 100_000 + "\n" + base,
        "tiny_dt.toml": "dt = 1e-12\n" + base.replace("dt = ", "# dt = "),
    }
    assert 'id = "r1"' in base
    for file, text in cases.items():
        path = tmp_path / file
        path.write_text(text)
        code, err = _cli_run(path)
        assert code == 2 and f"swarm run: error: {path}: " in err and len(err) < 2000, err
    code, err = _cli_run(SCENARIOS[0], "--seed", str(2**64))
    assert code == 2 and "--seed: must be an integer from 0 to 9223372036854775807" in err
    assert _cli_run(SCENARIOS[0].with_name("demo.toml"), "--seed", "5", "--duration", "1")[0] == 0  # the stub "launched" it


@settings(FUZZ, max_examples=100)
@given(file=st.one_of(st.text(max_size=40), st.sampled_from(["/dev/zero", "/dev/null", "/", ".", "..", "/etc/passwd/x", "a" * 300, "a/" * 2100])))
def test_any_density_file_name_loads_or_is_refused(file):
    doc = copy.deepcopy(DOCS["coverage"])
    doc["coverage"]["density"] = {"kind": "grid", "file": file}
    assert isinstance(outcome(to_toml(doc)), ScenarioError)  # no such .npy exists among these
