"""Loading and validating scenario files: every way in names the file, the dotted key and the reason.

:func:`loads` (bytes/str) and :func:`load` (a file) parse TOML into :class:`~agents.scenario.schema.Scenario`
and run :func:`validate`, the semantic checks beyond the schema; :func:`with_overrides` applies the
CLI's ``--seed`` / ``--duration``. Errors are :class:`ScenarioError` (a ``ValueError``):
``"<file>: <dotted.key>: <reason>"``.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, get_args

import msgspec
import numpy as np

from agents import polygon
from agents.scenario.schema import (
    _INFINITE_OK,
    RESERVED_IDS,
    Loss,
    RobotPath,
    GridDensity,
    Scenario,
    deployment_separation,
    WaypointPath,
)
from bus.keys import check_name


class ScenarioError(ValueError):
    """A scenario that cannot be used: the message names the file, the dotted key and the reason."""


_AT = re.compile(r"^(?P<reason>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)
_FIELD = re.compile(r"(unknown|missing required) field `(?P<field>[^`]+)`")
#: The tag values of each tagged union, by tag key (for "expected one of" in error messages).
_TAGS = {
    "model": tuple(kind.__struct_config__.tag for kind in get_args(Loss)),
    "kind": tuple(kind.__struct_config__.tag for kind in get_args(RobotPath)),
}


def _translate(error: msgspec.ValidationError) -> tuple[str, str]:
    """``(dotted key, reason)`` from msgspec's ``"... - at `$.radio.loss.p`"`` message."""
    match = _AT.match(str(error))
    assert match is not None  # the pattern matches any string
    reason, path = match["reason"], (match["path"] or "").lstrip(".")
    field = _FIELD.search(reason)
    if field is not None:
        path = f"{path}.{field['field']}" if path else field["field"]
        reason = "unknown key" if field.group(1) == "unknown" else "required key is missing"
    elif reason.startswith("Invalid value") and path.rsplit(".", 1)[-1] in _TAGS:
        choices = ", ".join(repr(t) for t in _TAGS[path.rsplit(".", 1)[-1]])
        reason = f"{reason[0].lower()}{reason[1:]} (expected one of {choices})"
    return path or "<top level>", reason


def loads(data: bytes | str, source: str = "<string>", search: str | None = None) -> Scenario:
    """Parse and validate scenario TOML; ``source`` names the file in error messages, ``search``
    is a folder searched first for the scenario's plugin modules (its file's)."""
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        raw = tomllib.loads(data)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
    try:
        scenario = msgspec.convert(raw, Scenario)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise ScenarioError(f"{source}: {key}: {reason}") from None
    scenario = _resolve_files(scenario, source, search)
    return validate(with_behaviours(scenario, source, search), source)


def _resolve_files(s: Scenario, source: str, search: str | None) -> Scenario:
    """A ``[coverage]`` grid density file made absolute (relative to ``search``, the scenario's
    folder) and pinned by its sha256, so the scenario means the same bytes in every process."""
    if s.coverage is None or not isinstance(s.coverage.density, GridDensity):
        return s
    from agents.scenario.coverage import file_sha256, load_grid_file

    spec = s.coverage.density
    path = Path(spec.file)
    if not path.is_absolute():
        path = Path(search or ".") / path
    try:
        load_grid_file(path)
    except ValueError as exc:
        raise ScenarioError(f"{source}: coverage.density.file: {exc}") from None
    digest = file_sha256(path)
    if spec.sha256 and spec.sha256 != digest:
        raise ScenarioError(f"{source}: coverage.density.sha256: file {str(path)!r} has sha256 {digest}, not {spec.sha256}")
    density = msgspec.structs.replace(spec, file=str(path.resolve()), sha256=digest)
    return msgspec.structs.replace(s, coverage=msgspec.structs.replace(s.coverage, density=density))


def _agent_behaviour(agent: Any, kind: str, where: str, source: str, default: str | None = None,
                     scenario: Scenario | None = None) -> Any:
    """``agent`` with its ``behaviour`` table validated into its behaviour's params Struct (and a
    robot's ``body`` resolved); raises :class:`ScenarioError` naming the dotted key."""
    from agents import behaviours

    raw = agent.behaviour
    if isinstance(raw, msgspec.Struct) and (kind == "beacon" or agent.body is not None):
        # Resolved already (every layer may resolve a scenario it was handed): nothing to redo.
        return agent
    if raw is None:
        raw = {"kind": default or behaviours.default(kind)}
    if isinstance(raw, msgspec.Struct):
        name = raw.__struct_config__.tag
        raw = msgspec.to_builtins(raw)
    elif isinstance(raw, dict):
        name = raw.get("kind")
    else:
        raise ScenarioError(f"{source}: {where}.behaviour: expected a table {{kind = \"...\"}}, got {type(raw).__name__}")
    if not isinstance(name, str):
        raise ScenarioError(f"{source}: {where}.behaviour.kind: required key is missing (known: {', '.join(behaviours.names())})")
    try:
        spec = behaviours.get(name)
    except KeyError as exc:
        raise ScenarioError(f"{source}: {where}.behaviour.kind: {exc.args[0]}") from None
    if kind not in spec.kinds:
        raise ScenarioError(f"{source}: {where}.behaviour.kind: behaviour {name!r} is for {' or '.join(spec.kinds)} agents, not a {kind}")
    try:
        params = msgspec.convert(raw, spec.params)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise ScenarioError(f"{source}: {where}.behaviour.{key}: {reason}") from None
    changes: dict[str, Any] = {"behaviour": params}
    if kind == "robot":
        from agents.world import bodies

        body = agent.body or (spec.body if spec.body != "static" else "unicycle")
        if body not in bodies.MODELS or body == "static":
            known = ", ".join(repr(b) for b in bodies.MODELS if b != "static")
            raise ScenarioError(f"{source}: {where}.body: unknown body model {body!r} for a robot (known: {known})")
        sensors = spec.sensors_of(agent, scenario) if scenario is not None else spec.sensors
        if "odometry" in sensors and body != "unicycle":
            raise ScenarioError(f"{source}: {where}.body: behaviour {name!r} reads odometry, which needs body = \"unicycle\", got {body!r}")
        changes["body"] = body
    return msgspec.structs.replace(agent, **changes)


def with_behaviours(s: Scenario, source: str = "<scenario>", search: str | None = None) -> Scenario:
    """``s`` after importing its plugins, with every agent's behaviour resolved (see
    :func:`_agent_behaviour`)."""
    from agents import behaviours

    try:
        behaviours.load_plugins(s.plugins, search)
    except ImportError as exc:
        raise ScenarioError(f"{source}: plugins: {exc}") from None
    # With a [deployment] table the beacons design and the deployers carry, unless they say otherwise.
    beacon_default = "designer" if s.deployment is not None else None
    deployers = {d.id for d in s.deployment.deployers} if s.deployment is not None else set()
    # With a [coverage] table the robots cover: on a holonomic body when they know their true
    # position, on a unicycle (odometry for the EKF) when they localize.
    robot_default = "coverage" if s.coverage is not None else None
    beacons = tuple(_agent_behaviour(b, "beacon", f"beacons[{i}]", source, beacon_default) for i, b in enumerate(s.beacons))
    robots = tuple(
        _agent_behaviour(_coverage_body(r, s), "robot", f"robots[{i}]", source, "deployer" if r.id in deployers else robot_default, s)
        for i, r in enumerate(s.robots)
    )
    return msgspec.structs.replace(s, beacons=beacons, robots=robots)


def _coverage_body(r: Any, s: Scenario) -> Any:
    """A coverage robot without a ``body``: holonomic with perfect localization, else unicycle."""
    if s.coverage is None or r.body is not None:
        return r
    raw = r.behaviour
    if raw is None:
        name = "coverage"
    elif isinstance(raw, msgspec.Struct):
        name = raw.__struct_config__.tag
    else:
        name = raw.get("kind") if isinstance(raw, dict) else None
    if name != "coverage":
        return r
    return msgspec.structs.replace(r, body="holonomic" if s.coverage.localization == "perfect" else "unicycle")


def agent(kind: str, spec: dict[str, Any], source: str = "<spawn>") -> Any:
    """One agent's scenario Struct (``Beacon`` / ``Robot``) from its table, behaviour resolved:
    how a spawn request becomes an agent. Raises :class:`ScenarioError`."""
    from agents.scenario.schema import Beacon, Robot

    struct = {"beacon": Beacon, "robot": Robot}.get(kind)
    if struct is None:
        raise ScenarioError(f"{source}: kind: expected 'beacon' or 'robot', got {kind!r}")
    try:
        value = msgspec.convert(spec, struct)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise ScenarioError(f"{source}: {key}: {reason}") from None
    return _agent_behaviour(value, kind, kind, source)


def load(path: Path | str) -> Scenario:
    """Load and validate a scenario file; raises :class:`ScenarioError` naming file, key and reason."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario file: {exc.strerror or exc}") from None
    return loads(data, source=str(path), search=str(path.resolve().parent))


# --------------------------------------------------------------------------- validation


def _floats(obj: Any, path: str) -> Iterator[tuple[str, float]]:
    """Every float leaf of a builtins tree with its dotted key."""
    if isinstance(obj, float):
        yield path, obj
    elif isinstance(obj, dict):
        for key, value in obj.items():
            yield from _floats(value, f"{path}.{key}" if path else key)
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            yield from _floats(value, f"{path}[{i}]")


def _problems(s: Scenario) -> Iterator[tuple[str, str]]:
    """``(dotted key, reason)`` for each semantic error, in file order (first is reported)."""
    for key, value in _floats(msgspec.to_builtins(s), ""):
        if math.isnan(value) or (math.isinf(value) and key not in _INFINITE_OK):
            yield key, f"must be a finite number, got {value}"
            return
    try:
        check_name(s.name, "scenario name")
    except ValueError as exc:
        yield "name", str(exc)

    mission = np.asarray(s.mission, dtype=float).reshape(-1, 2)
    try:
        polygon.validate_polygon(mission, "polygon")
        mission_ok = True
    except ValueError as exc:
        mission_ok = False
        yield "mission", str(exc)

    seen: dict[str, str] = {}
    agents = [(f"beacons[{i}]", b.id) for i, b in enumerate(s.beacons)]
    agents += [(f"robots[{i}]", r.id) for i, r in enumerate(s.robots)]
    if not agents:
        yield "robots", "scenario has no agents (give at least one beacon or robot)"
    for where, agent_id in agents:
        try:
            check_name(agent_id, "agent id")
        except ValueError as exc:
            yield f"{where}.id", str(exc)
            continue
        if agent_id in RESERVED_IDS:
            yield f"{where}.id", f"agent id {agent_id!r} is reserved for a process ({', '.join(sorted(RESERVED_IDS))})"
        elif agent_id in seen:
            yield f"{where}.id", f"duplicate agent id {agent_id!r} (also {seen[agent_id]}.id)"
        else:
            seen[agent_id] = where

    if mission_ok:
        for i, b in enumerate(s.beacons):
            if not polygon.contains(mission, np.asarray(b.position)):
                yield f"beacons[{i}].position", f"{list(b.position)} is outside the mission polygon"
        for i, r in enumerate(s.robots):
            if not polygon.contains(mission, np.asarray(r.pose[:2])):
                yield f"robots[{i}].pose", f"{list(r.pose[:2])} is outside the mission polygon"
            if isinstance(r.path, WaypointPath):
                if not r.path.points:
                    yield f"robots[{i}].path.points", "needs at least one waypoint"
                for j, p in enumerate(r.path.points):
                    if not polygon.contains(mission, np.asarray(p)):
                        yield f"robots[{i}].path.points[{j}]", f"{list(p)} is outside the mission polygon"

    perfect = set()
    if s.coverage is not None and s.coverage.localization == "perfect":
        from agents.scenario.coverage import coverage_robots

        perfect = set(coverage_robots(s))  # they read the truth: their localize flag is moot
    localizing = [r.id for r in s.robots if r.localize and r.id not in perfect]
    if localizing and len(s.beacons) < 3:
        yield "beacons", (
            f"robot {localizing[0]!r} localizes, which needs at least 3 beacons (ToTal); "
            f"got {len(s.beacons)} (or set localize = false)"
        )

    if s.deployment is not None:
        yield from _deployment_problems(s, seen, mission if mission_ok else None)

    if s.coverage is not None:
        yield from _coverage_problems(s, mission if mission_ok else None)

    if s.duration < s.dt:
        yield "duration", f"{s.duration} s is shorter than one tick (dt = {s.dt} s)"

    for i, part in enumerate(s.radio.partitions):
        where = f"radio.partitions[{i}]"
        if not part.end > part.start:
            yield f"{where}.end", f"must be after start ({part.start} s), got {part.end} s"
        if not part.groups:
            yield f"{where}.groups", "needs at least one group"
        member: dict[str, str] = {}
        for g, group in enumerate(part.groups):
            if not group:
                yield f"{where}.groups[{g}]", "group is empty"
            for m, agent_id in enumerate(group):
                key = f"{where}.groups[{g}][{m}]"
                if agent_id not in seen:
                    yield key, f"unknown agent id {agent_id!r}"
                elif agent_id in member:
                    yield key, f"agent {agent_id!r} is already in {member[agent_id]}"
                else:
                    member[agent_id] = f"{where}.groups[{g}]"


def _deployment_problems(s: Scenario, seen: dict[str, str], mission: np.ndarray | None) -> Iterator[tuple[str, str]]:
    """The ``[deployment]`` table's checks beyond the schema (anchors, deployers, radii)."""
    d = s.deployment
    assert d is not None
    if len(s.beacons) < 3:
        yield "beacons", f"[deployment] grows the network from the scenario's beacons (the anchors): needs at least 3, got {len(s.beacons)}"
    separation = deployment_separation(d)
    if separation > d.d_max:
        yield "deployment.separation", f"{separation} m exceeds d_max ({d.d_max} m): no candidate could ever be acceptable"
    robots = {r.id: r for r in s.robots}
    ids: set[str] = set()
    for i, deployer in enumerate(d.deployers):
        key = f"deployment.deployers[{i}].id"
        if deployer.id not in robots:
            yield key, f"unknown robot id {deployer.id!r} (robots: {', '.join(robots) or 'none'})"
        elif deployer.id in ids:
            yield key, f"robot {deployer.id!r} is listed twice"
        ids.add(deployer.id)
    if d.placement == "carried" and not d.deployers:
        yield "deployment.deployers", 'placement = "carried" needs at least one deployer robot'
    if d.placement == "direct" and d.deployers:
        yield "deployment.deployers", 'deployers carry beacons only with placement = "carried"'


def _coverage_problems(s: Scenario, mission: np.ndarray | None) -> Iterator[tuple[str, str]]:
    """The ``[coverage]`` table's checks beyond the schema (obstacles, starts, density, timing)."""
    from agents.scenario.coverage import coverage_robots, obstacle_problems, space_of

    c = s.coverage
    assert c is not None
    if mission is None:
        return
    yield from obstacle_problems(s)
    if obstacle_problems(s):
        return
    space = space_of(s)
    robots = set(coverage_robots(s))
    if not robots:
        yield "robots", "[coverage] needs at least one robot with the coverage behaviour"
    for i, r in enumerate(s.robots):
        if r.id in robots and not space.contains(np.asarray(r.pose[:2], dtype=float))[0]:
            yield f"robots[{i}].pose", f"{list(r.pose[:2])} is inside an obstacle"
        if r.id in robots and c.localization == "estimated" and not r.localize:
            yield f"robots[{i}].localize", 'a coverage robot with localization = "estimated" must localize (or set [coverage] localization = "perfect")'
        if r.id in robots and c.localization == "estimated" and r.body != "unicycle":
            yield f"robots[{i}].body", f'a coverage robot that localizes reads odometry, which needs body = "unicycle", got {r.body!r}'
    if c.speed * s.dt >= c.radius:
        yield "coverage.speed", f"{c.speed} m/s moves {c.speed * s.dt:g} m per tick, not less than the sensing radius ({c.radius} m)"
    if c.grid > c.radius:
        yield "coverage.grid", f"{c.grid} m cells are coarser than the sensing radius ({c.radius} m)"
    x0, y0, x1, y1 = space.bounds
    cells = round((x1 - x0) / c.grid) * round((y1 - y0) / c.grid)
    if cells > 4_000_000:
        yield "coverage.grid", f"{c.grid} m gives {cells} grid cells over the mission; use a coarser grid"
    elif cells and round((x1 - x0) / c.grid) * round((y1 - y0) / c.grid) < c.cells:
        yield "coverage.cells", f"{c.cells} Voronoi cells need at least as many grid cells, the grid has {cells}"
    if c.settle >= s.duration:
        yield "coverage.settle", f"{c.settle} s is not shorter than the run ({s.duration} s)"
    density = c.density
    for j, bump in enumerate(getattr(density, "bumps", ())):
        if bump.end is not None and not bump.end > bump.start:
            yield f"coverage.density.bumps[{j}].end", f"must be after start ({bump.start} s), got {bump.end} s"
    if getattr(density, "bumps", None) == ():
        yield "coverage.density.bumps", "needs at least one bump"


def validate(s: Scenario, source: str = "<scenario>") -> Scenario:
    """Return ``s`` if it is meaningful; else raise ``ScenarioError("<source>: <key>: <reason>")``.

    Checks beyond the schema: finite numbers, valid/unique/unreserved ids, a simple mission
    polygon with >= 3 vertices, agents and waypoints inside it, >= 3 beacons if a robot
    localizes, at least one tick, partitions with end > start naming known ids once.
    """
    for key, reason in _problems(s):
        raise ScenarioError(f"{source}: {key}: {reason}")
    return s


def with_overrides(s: Scenario, seed: int | None = None, duration: float | None = None) -> Scenario:
    """``s`` with the CLI's ``--seed`` / ``--duration`` applied (None keeps the scenario's)."""
    changes: dict[str, Any] = {}
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(f"--seed: must be an integer >= 0, got {seed!r}")
        changes["seed"] = seed
    if duration is not None:
        if not (isinstance(duration, (int, float)) and 0 < duration < math.inf):
            raise ScenarioError(f"--duration: must be a positive finite number of seconds, got {duration!r}")
        changes["duration"] = float(duration)
    return validate(msgspec.structs.replace(s, **changes), f"{s.name} (with overrides)")


