"""Loading and validating scenario files: every way in names the file, the dotted key and the reason.

:func:`loads` (bytes/str) and :func:`load` (a file) parse TOML into :class:`~agents.scenario.schema.Scenario`
and run :func:`validate`, the semantic checks beyond the schema (behaviours are resolved by
:mod:`agents.scenario.resolve`, a derived scenario made by :mod:`agents.scenario.edit`). Errors are
:class:`ScenarioError` (a ``ValueError``):
``"<file>: <dotted.key>: <reason>"``.

Every input is bounded (the ``MAX_*`` constants of :mod:`agents.scenario.schema`) and checked in
the order that keeps each check cheap: the file's size before it is read, its nesting before
tomllib (which recurses) sees it, the number of agents before anything is built per agent, and
the sizes of polygons and point sets before the geometry runs. Whatever the input, the outcome
is a :class:`~agents.scenario.schema.Scenario` or a :class:`ScenarioError` (fuzzed:
``tests/agents/test_scenario_fuzz.py``).
"""

from __future__ import annotations

import math
import os
import re
import stat
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from beaconswarm.agents import polygon
from beaconswarm.agents.scenario.schema import (
    _INFINITE_OK,
    MAX_AGENTS,
    MAX_COORDINATE,
    MAX_DENSITY_FILE_BYTES,
    MAX_DURATION,
    MAX_FILE_BYTES,
    MAX_GRID_CELLS,
    MAX_ID_LENGTH,
    MAX_KEY_PARTS,
    MAX_NAME_LENGTH,
    MAX_NESTING,
    MAX_POINT_TESTS,
    MAX_TICKS,
    MAX_TIME_NS,
    MAX_VERTICES,
    MIN_DT,
    RESERVED_IDS,
    GridDensity,
    Scenario,
    deployment_separation,
    n_ticks,
    tick_time_ns,
    WaypointPath,
)
from beaconswarm.agents.scenario.errors import ScenarioError
from beaconswarm.agents.scenario.errors import clip as _clip
from beaconswarm.agents.scenario.errors import translate as _translate
from beaconswarm.agents.scenario.resolve import with_behaviours
from beaconswarm.bus.keys import check_name


# --------------------------------------------------------------------------- the raw text

#: TOML strings and comments (possessive, so that no input makes them backtrack): what the
#: nesting pre-check blanks out before it counts brackets and dots.
_STRINGS_AND_COMMENTS = re.compile(
    r'"""(?:[^"\\]++|\\.|"(?!""))*+"{0,2}"""'  # multi-line basic string
    r"|'''(?:[^']++|'(?!''))*+'{0,2}'''"  # multi-line literal string
    r'|"(?:[^"\\\n]++|\\.)*+"'  # basic string
    r"|'[^'\n]*+'"  # literal string
    r"|#[^\n]*+",  # comment
    re.S,
)
#: A dotted key (or table header) of more than MAX_KEY_PARTS parts, strings blanked to ``s...``;
#: the look-behind starts a match only where a part starts, so a long run is scanned once.
_LONG_DOTTED = re.compile(r"(?<![A-Za-z0-9_-])(?:[A-Za-z0-9_-]++[ \t]*+\.[ \t]*+){%d}[A-Za-z0-9_-]" % MAX_KEY_PARTS)
_ASSIGNMENT = re.compile(r"(?m)^[ \t]*([^=\[\]{}\n]+?)[ \t]*=")
_HEADER = re.compile(r"(?m)^[ \t]*\[\[?[ \t]*([^\[\]\n]+?)[ \t]*\]")
_BARE_PART = re.compile(r'"([A-Za-z0-9_-]+)"|\'([A-Za-z0-9_-]+)\'')
_BRACKETS = np.zeros(256, dtype=np.int8)
_BRACKETS[[ord("["), ord("{")]] = 1
_BRACKETS[[ord("]"), ord("}")]] = -1


def _blank(match: re.Match[str]) -> str:
    """A string or comment replaced by as many characters (newlines kept, so offsets and line
    numbers still point into the original): ``s`` for a string (one key part), space for a comment."""
    text = match.group()
    if text.startswith("#"):
        return " " * len(text)
    if "\n" not in text:
        return "s" * len(text)
    return re.sub(r"[^\n]", "s", text)


def _key_at(text: str, code: str, at: int) -> str:
    """The dotted key being assigned at offset ``at`` (after its table header's name), for an
    error message; ``code`` is ``text`` with strings and comments blanked (same offsets)."""
    assignment = header = None
    for assignment in _ASSIGNMENT.finditer(code, 0, at):
        pass  # keep the last one before ``at``
    for header in _HEADER.finditer(code, 0, at):
        pass

    def name(match: re.Match[str]) -> str:
        # Quotes off the parts that need none ("mission" -> mission), as msgspec names keys.
        raw = re.sub(r"[ \t]*\.[ \t]*", ".", text[match.start(1):match.end(1)].strip())
        return _BARE_PART.sub(lambda m: m.group(1) or m.group(2), raw)

    if header is not None and (assignment is None or header.start() > assignment.start()):
        return _clip(name(header), 80)
    return _clip(".".join(name(m) for m in (header, assignment) if m is not None), 80) or "<top level>"


def _structure_problem(text: str) -> tuple[str, str] | None:
    """``(key, reason)`` if ``text`` nests arrays / inline tables deeper than MAX_NESTING or has a
    dotted key of more than MAX_KEY_PARTS parts: what would make tomllib recurse until a
    RecursionError, or take memory growing with the square of a key's length. Linear time."""
    code = _STRINGS_AND_COMMENTS.sub(_blank, text)
    if not code:
        return None
    # One byte per character (anything non-ASCII becomes "?"), so offsets stay the text's.
    depth = np.cumsum(_BRACKETS[np.frombuffer(code.encode("ascii", "replace"), dtype=np.uint8)], dtype=np.int64)
    if int(depth.max()) > MAX_NESTING:
        at = int(np.argmax(depth > MAX_NESTING))
        line = text.count("\n", 0, at) + 1
        return _key_at(text, code, at), f"arrays and inline tables nested more than {MAX_NESTING} deep (line {line})"
    dotted = _LONG_DOTTED.search(code)
    if dotted is not None:
        line = text.count("\n", 0, dotted.start()) + 1
        return f"line {line}", f"a dotted key or table header of more than {MAX_KEY_PARTS} parts ({_clip(text[dotted.start():dotted.end()], 40)}...)"
    return None


def _agent_count_problem(raw: dict[str, Any]) -> tuple[str, str] | None:
    """``(key, reason)`` if the parsed TOML lists more than MAX_AGENTS agents: checked before
    msgspec or anything per agent runs, so 10^6 agents cost what parsing them did."""
    beacons, robots = raw.get("beacons"), raw.get("robots")
    n_beacons = len(beacons) if isinstance(beacons, list) else 0
    n_robots = len(robots) if isinstance(robots, list) else 0
    if n_beacons > MAX_AGENTS:
        return "beacons", f"{n_beacons} beacons: a run holds at most {MAX_AGENTS} agents"
    if n_beacons + n_robots > MAX_AGENTS:
        return "robots", f"{n_robots} robots and {n_beacons} beacons are {n_robots + n_beacons} agents: a run holds at most {MAX_AGENTS}"
    return None


def loads(data: bytes | str, source: str = "<string>", search: str | None = None) -> Scenario:
    """Parse and validate scenario TOML; ``source`` names the file in error messages, ``search``
    is a folder searched first for the scenario's plugin modules (its file's)."""
    try:
        return _loads(data, source, search)
    except RecursionError:
        # The nesting pre-check should make this unreachable; the safety net names the file.
        raise ScenarioError(f"{source}: nested too deeply to parse (Python's recursion limit)") from None
    except MemoryError:
        raise ScenarioError(f"{source}: too large to parse (out of memory)") from None


def _loads(data: bytes | str, source: str, search: str | None) -> Scenario:
    """:func:`loads` without its safety net."""
    size = len(data) if isinstance(data, bytes) else len(data.encode("utf-8", "surrogatepass"))
    if size > MAX_FILE_BYTES:
        raise _too_large(source, size)
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    problem = _structure_problem(data)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem[0]}: {problem[1]}")
    try:
        raw = tomllib.loads(data)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {_clip(str(exc))}") from None
    except ValueError:  # tomllib lets int()'s own error out: more than 4300 digits
        raise ScenarioError(f"{source}: invalid TOML: an integer too long to read (more than {sys.get_int_max_str_digits()} digits)") from None
    problem = _agent_count_problem(raw)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem[0]}: {problem[1]}")
    try:
        scenario = msgspec.convert(raw, Scenario)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise ScenarioError(f"{source}: {key}: {reason}") from None
    scenario = _resolve_files(scenario, source, search)
    scenario = validate(with_behaviours(scenario, source, search), source)
    if size > MAX_FILE_BYTES // 8:
        _check_canonical_size(scenario, source)
    return scenario


def _too_large(source: str, size: int) -> ScenarioError:
    """The error for ``size`` bytes of TOML, over MAX_FILE_BYTES."""
    return ScenarioError(f"{source}: {size / 2**20:.1f} MiB of TOML, more than the {MAX_FILE_BYTES // 2**20} MiB a scenario may be")


def _check_canonical_size(s: Scenario, source: str) -> None:
    """Refuse a scenario whose canonical TOML (every default written out: what a recording
    attaches and reloads) would exceed MAX_FILE_BYTES. Only a file over an eighth of the limit
    can get there (the defaults add < 3 MiB at MAX_AGENTS, and a value's text at most triples: a
    non-ASCII character is written as a 6-byte escape), so only those pay for the encoding."""
    from beaconswarm.agents.scenario.canonical import to_toml_bytes

    size = len(to_toml_bytes(s))
    if size > MAX_FILE_BYTES:
        raise ScenarioError(
            f"{source}: its canonical TOML (what a recording attaches) would be {size / 2**20:.1f} MiB, "
            f"more than the {MAX_FILE_BYTES // 2**20} MiB a scenario may be"
        )


def _resolve_files(s: Scenario, source: str, search: str | None) -> Scenario:
    """A ``[coverage]`` grid density file made absolute (relative to ``search``, the scenario's
    folder) and pinned by its sha256, so the scenario means the same bytes in every process."""
    if s.coverage is None or not isinstance(s.coverage.density, GridDensity):
        return s
    from beaconswarm.agents.scenario.coverage import file_sha256, load_grid_file

    spec = s.coverage.density
    path = Path(spec.file)
    if not path.is_absolute():
        path = Path(search or ".") / path
    try:
        # A regular file of bounded size only: /dev/zero or a FIFO would never end (np.load, sha256).
        try:
            info: os.stat_result | None = path.stat()
        except FileNotFoundError:
            info = None  # load_grid_file names the missing file
        except OSError as exc:  # a name too long, a file where a folder should be, no permission
            raise ValueError(f"cannot read density file {_clip(str(path), 200)!r}: {exc.strerror or exc}") from None
        if info is not None and not stat.S_ISREG(info.st_mode):
            raise ValueError(f"density file {str(path)!r} is not a regular file")
        if info is not None and info.st_size > MAX_DENSITY_FILE_BYTES:
            raise ValueError(f"density file {str(path)!r} is {info.st_size / 2**20:.1f} MiB, more than {MAX_DENSITY_FILE_BYTES / 2**20:.0f} MiB")
        load_grid_file(path)
    except ValueError as exc:  # also Path's own, for a name holding a NUL
        raise ScenarioError(f"{source}: coverage.density.file: {exc}") from None
    digest = file_sha256(path)
    if spec.sha256 and spec.sha256 != digest:
        raise ScenarioError(f"{source}: coverage.density.sha256: file {str(path)!r} has sha256 {digest}, not {spec.sha256}")
    density = msgspec.structs.replace(spec, file=str(path.resolve()), sha256=digest)
    return msgspec.structs.replace(s, coverage=msgspec.structs.replace(s.coverage, density=density))


def load(path: Path | str) -> Scenario:
    """Load and validate a scenario file; raises :class:`ScenarioError` naming file, key and reason."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            # One byte past the limit is enough to refuse: a huge file (or /dev/zero) is not read.
            data = file.read(MAX_FILE_BYTES + 1)
            if len(data) > MAX_FILE_BYTES:
                raise _too_large(str(path), max(os.fstat(file.fileno()).st_size, len(data)))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario file: {exc.strerror or exc}") from None
    return loads(data, source=str(path), search=str(path.resolve().parent))


# --------------------------------------------------------------------------- validation


def _floats(obj: Any, path: str) -> Iterator[tuple[str, float]]:
    """Every float leaf of a builtins tree with its dotted key, except inside long arrays of
    finite numbers (vertices, waypoints: thousands of leaves), which one numpy test skips."""
    if isinstance(obj, float):
        yield path, obj
    elif isinstance(obj, dict):
        for key, value in obj.items():
            yield from _floats(value, f"{path}.{key}" if path else key)
    elif isinstance(obj, (list, tuple)):
        if len(obj) > 16 and _all_finite(obj):
            return
        for i, value in enumerate(obj):
            yield from _floats(value, f"{path}[{i}]")


def _all_finite(values: list[Any] | tuple[Any, ...]) -> bool:
    """Whether ``values`` is a rectangular array of numbers, all finite (False: look closer)."""
    try:
        array = np.asarray(values, dtype=float)
    except (ValueError, TypeError, OverflowError):  # ragged, strings, tables, a huge int
        return False
    return bool(np.isfinite(array).all())


def _problems(s: Scenario) -> Iterator[tuple[str, str]]:
    """``(dotted key, reason)`` for each semantic error, in file order (first is reported).

    :func:`validate` stops at the first, so the cheap bounds come before the work they bound:
    lengths and counts, then the time axis, then the geometry (whose cost they cap).
    """
    if len(s.name) > MAX_NAME_LENGTH:  # before check_name, whose message would quote it all
        yield "name", f"{len(s.name)} characters, more than {MAX_NAME_LENGTH}"
        return
    n_agents = len(s.beacons) + len(s.robots)
    if n_agents > MAX_AGENTS:  # the loader counted the TOML already; this is for built Structs
        yield "robots", f"{len(s.robots)} robots and {len(s.beacons)} beacons are {n_agents} agents: a run holds at most {MAX_AGENTS}"
        return
    for key, value in _floats(msgspec.to_builtins(s), ""):
        if math.isnan(value) or (math.isinf(value) and key not in _INFINITE_OK):
            yield key, f"must be a finite number, got {value}"
            return
    try:
        check_name(s.name, "scenario name")
    except ValueError as exc:
        yield "name", str(exc)
    yield from _time_problems(s)

    mission = np.asarray(s.mission, dtype=float).reshape(-1, 2)
    mission_ok = True
    obstacles = s.coverage.obstacles if s.coverage is not None else ()
    polygons = ([("mission", s.mission)] + [(f"coverage.obstacles[{i}]", o) for i, o in enumerate(obstacles)]
                + [(f"sensors.occluders[{i}]", o) for i, o in enumerate(s.sensors.occluders)])
    for where, vertices in polygons:
        far = next(((j, c, v) for j, point in enumerate(vertices) for c, v in enumerate(point) if abs(v) > MAX_COORDINATE), None)
        if far is not None:
            mission_ok = False
            yield f"{where}[{far[0]}][{far[1]}]", f"must be within +-{MAX_COORDINATE:g} m, got {far[2]}"
    n_vertices = sum(len(vertices) for _, vertices in polygons)
    if n_vertices > MAX_VERTICES:
        mission_ok = False
        yield ("coverage.obstacles" if obstacles else "sensors.occluders" if s.sensors.occluders else "mission"), (
            f"{n_vertices} polygon vertices (mission, obstacles and occluders together), more than {MAX_VERTICES}")
    if mission_ok:
        try:
            polygon.validate_polygon(mission, "polygon")
        except ValueError as exc:
            mission_ok = False
            yield "mission", str(exc)

    seen: dict[str, str] = {}
    agents = [(f"beacons[{i}]", b.id) for i, b in enumerate(s.beacons)]
    agents += [(f"robots[{i}]", r.id) for i, r in enumerate(s.robots)]
    if not agents:
        yield "robots", "scenario has no agents (give at least one beacon or robot)"
    for where, agent_id in agents:
        if len(agent_id) > MAX_ID_LENGTH:  # the schema bounds a loaded id; this, a built one
            yield f"{where}.id", f"{len(agent_id)} characters, more than {MAX_ID_LENGTH}"
            continue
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
        # Every position inside the mission, each tested against every edge: bound the pairs first.
        n_points = len(s.beacons) + len(s.robots) + sum(len(o) for o in obstacles)
        n_points += sum(len(r.path.points) for r in s.robots if isinstance(r.path, WaypointPath))
        if n_points * len(mission) > MAX_POINT_TESTS:
            yield "mission", (
                f"{len(mission)} vertices and {n_points} positions to test inside it (agents, waypoints, obstacle "
                f"vertices): more than {MAX_POINT_TESTS:.0e} vertex-position pairs; simplify the mission or use fewer positions")
            return
        yield from _outside_problems(s, mission)

    perfect = set()
    if s.coverage is not None and s.coverage.localization == "perfect":
        from beaconswarm.agents.scenario.coverage import coverage_robots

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
    if mission_ok and s.sensors.occluders:
        from beaconswarm.agents.scenario.coverage import polygons_inside_problems

        yield from polygons_inside_problems(mission, s.sensors.occluders, "sensors.occluders", "occluder")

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

    for i, override in enumerate(s.radio.links or ()):
        for end in ("src", "dst"):
            ids = getattr(override, end)
            if not ids:
                yield f"radio.links[{i}].{end}", "needs at least one agent id"
            for m, agent_id in enumerate(ids):
                if agent_id not in seen:
                    yield f"radio.links[{i}].{end}[{m}]", f"unknown agent id {agent_id!r}"

    if s.faults:
        from beaconswarm.agents.scenario import faults

        kinds = {b.id: "beacon" for b in s.beacons} | {r.id: "robot" for r in s.robots}
        yield from faults.problems(s, kinds, mission if mission_ok else None)


def _time_problems(s: Scenario) -> Iterator[tuple[str, str]]:
    """The time axis: dt and duration within bounds, at least one and at most MAX_TICKS ticks,
    and the last tick's time (MCAP log_time, ns) within MAX_TIME_NS. The schema bounds dt and
    duration for a loaded file; they are checked again for Structs built in code and for
    :func:`with_overrides`, since ``n_ticks`` of an unbounded pair can overflow."""
    if not MIN_DT <= s.dt <= MAX_DURATION:
        yield "dt", f"must be between {MIN_DT:g} s and {MAX_DURATION:g} s (time is counted in integer ns), got {s.dt} s"
        return
    if not 0 < s.duration <= MAX_DURATION:
        yield "duration", f"must be more than 0 s and at most {MAX_DURATION:g} s, got {s.duration} s"
        return
    if s.duration < s.dt:
        yield "duration", f"{s.duration} s is shorter than one tick (dt = {s.dt} s)"
        return
    ticks = n_ticks(s)
    if ticks > MAX_TICKS:
        yield "duration", f"{s.duration} s of {s.dt} s ticks is {ticks} ticks, more than {MAX_TICKS:.0e}; use a longer dt or a shorter run"
    elif tick_time_ns(s, ticks) > MAX_TIME_NS:  # unreachable within the bounds above; the invariant they keep
        yield "duration", f"the last tick's time, {tick_time_ns(s, ticks)} ns, does not fit the recording's int64 ns"


def _inside(mission: np.ndarray, points: list[Any]) -> np.ndarray:
    """``polygon.contains(mission, p)`` for each point, in chunks of ~2^16 vertex-point pairs:
    the same answers as one call per point, without one numpy round per point."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.zeros(len(pts), dtype=bool)
    step = max(1, 2**16 // len(mission))
    with np.errstate(over="ignore", invalid="ignore"):  # a far point (< 1e308) is simply outside
        for first in range(0, len(pts), step):
            out[first:first + step] = polygon.contains(mission, pts[first:first + step])
    return out


def _outside_problems(s: Scenario, mission: np.ndarray) -> Iterator[tuple[str, str]]:
    """Beacons, robots and waypoints outside the (valid) mission polygon, in file order."""
    points: list[Any] = [b.position for b in s.beacons]
    for r in s.robots:
        points.append(r.pose[:2])
        if isinstance(r.path, WaypointPath):
            points.extend(r.path.points)
    if not points:
        return
    inside = iter(_inside(mission, points).tolist())
    for i, b in enumerate(s.beacons):
        if not next(inside):
            yield f"beacons[{i}].position", f"{list(b.position)} is outside the mission polygon"
    for i, r in enumerate(s.robots):
        if not next(inside):
            yield f"robots[{i}].pose", f"{list(r.pose[:2])} is outside the mission polygon"
        if isinstance(r.path, WaypointPath):
            if not r.path.points:
                yield f"robots[{i}].path.points", "needs at least one waypoint"
            for j, p in enumerate(r.path.points):
                if not next(inside):
                    yield f"robots[{i}].path.points[{j}]", f"{list(p)} is outside the mission polygon"


def _deployment_problems(s: Scenario, seen: dict[str, str], mission: np.ndarray | None) -> Iterator[tuple[str, str]]:
    """The ``[deployment]`` table's checks beyond the schema (anchors, deployers, radii)."""
    d = s.deployment
    assert d is not None
    if len(s.beacons) < 3:
        yield "beacons", f"[deployment] grows the network from the scenario's beacons (the anchors): needs at least 3, got {len(s.beacons)}"
    n_agents = len(s.beacons) + len(s.robots)
    if n_agents + d.budget > MAX_AGENTS:  # every deployed beacon is one more agent process
        yield "deployment.budget", f"{d.budget} more beacons on top of {n_agents} agents would exceed the {MAX_AGENTS} agents a run holds (at most {MAX_AGENTS - n_agents})"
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
    from beaconswarm.agents.scenario.coverage import coverage_robots, obstacle_problems, space_of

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
    # One membership test for all the starts (per robot and obstacle, it would be a numpy round each).
    free = space.contains(np.asarray([r.pose[:2] for r in s.robots], dtype=float).reshape(-1, 2)).tolist()
    for i, r in enumerate(s.robots):
        if r.id in robots and not free[i]:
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
    across, up = (x1 - x0) / c.grid, (y1 - y0) / c.grid
    # In floats first: a tiny grid makes these inf (round() would raise) or too large to count.
    if not across * up <= 2 * MAX_GRID_CELLS:
        yield "coverage.grid", f"{c.grid} m gives about {across * up:.3g} grid cells over the mission (at most {MAX_GRID_CELLS}); use a coarser grid"
    elif (cells := round(across) * round(up)) > MAX_GRID_CELLS:
        yield "coverage.grid", f"{c.grid} m gives {cells} grid cells over the mission (at most {MAX_GRID_CELLS}); use a coarser grid"
    elif cells and cells < c.cells:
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
    localizes, at least one tick, partitions with end > start naming known ids once; and the
    schema's bounds that span fields (agents, ticks, vertices, coordinates, point tests).
    """
    for key, reason in _problems(s):
        # Clipped: a reason may list every robot id, or quote a value.
        raise ScenarioError(f"{source}: {key}: {_clip(reason, 1000)}")
    return s
