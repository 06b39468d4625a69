"""Scenario files: the schema, its defaults, loading, validation and the canonical encoding.

This module is the ONE place that knows what a scenario holds and what its defaults are (the
defaults of the Structs below). Nothing else parses scenario TOML. A scenario file looks like::

    name = "demo"                 # run name; a valid key chunk (bus.keys.check_name)
    seed = 7                      # run seed (>= 0)
    dt = 0.1                      # tick length, s (> 0)
    duration = 15.0               # simulated seconds (> 0); n_ticks = ceil(duration / dt)
    mission = [[0, 0], [1, 0], [1, 1], [0, 1]]    # simple polygon, >= 3 vertices, m

    [[beacons]]
    id = "b1"
    position = [0.65, 0.76]       # m, inside the mission polygon
    variance = 0.0001             # isotropic position variance, m^2 (>= 0)
    [[beacons]]                   # >= 3 beacons when a robot localizes
    id = "b2"
    position = [0.65, 0.24]
    [[beacons]]
    id = "b3"
    position = [0.2, 0.5]

    [[robots]]
    id = "r1"
    pose = [0.0, 0.0, 0.0]        # x, y (m), theta (rad); inside the mission polygon
    speed_noise = 0.01            # odometry variance of measured v, (m/s)^2
    [robots.path]
    kind = "thesis"               # the thesis's typical trajectory (Sec. 6.1.1)

    [[robots]]
    id = "r2"
    pose = [0.9, 0.9, 3.14]
    [robots.path]
    kind = "waypoints"
    points = [[0.2, 0.8], [0.5, 0.2]]
    speed = 0.5

    [sensors]
    bearing_var = 0.001           # rad^2
    range = inf                   # m
    fov = 6.283185307179586       # rad, in (0, 2 pi]

    [radio]
    range = 0.8                   # m
    latency = 0                   # extra ticks (0: delivered at the next tick)
    duplicate = 0.0               # probability that a delivered message arrives twice
    [radio.loss]
    model = "gilbert_elliott"     # "none" | "bernoulli" (p) | "gilbert_elliott"
    p_gb = 0.05                   # P(good -> bad) per tick
    p_bg = 0.5                    # P(bad -> good) per tick
    loss_good = 0.0
    loss_bad = 1.0
    [[radio.partitions]]          # links between groups are cut while start <= t < end (s)
    start = 5.0
    end = 8.0
    groups = [["r1", "b1"], ["r2"]]   # agents in no group form one more, implicit group

    [localization]
    trigger = 0.02                # m: update when sqrt(P_xx + P_yy) exceeds it
    method = "best"               # "best" | "fused" | "lsq" (agents.localization.fusion)

Public API:

- :func:`load` (file), :func:`loads` (bytes/str), :func:`demo`, :func:`example`,
  :func:`examples` — every way in raises :class:`launcher.errors.UsageError` with
  ``"<file>: <dotted.key>: <reason>"`` for unknown keys, wrong types and impossible values.
- :func:`validate` — the semantic checks (also run by :func:`with_overrides`).
- :func:`with_overrides`, :func:`n_ticks`, :func:`tick_time_ns`, :func:`agent_ids`,
  :func:`describe` (string metadata for the recording), :func:`to_toml_bytes` (canonical bytes:
  the MCAP attachment; ``loads(to_toml_bytes(s)) == s``).
- :func:`path_command` — a robot's commanded ``(v, omega)`` at a tick for its path (part of the
  scenario's meaning), :func:`mission_contains` — point-in-mission test.
"""

from __future__ import annotations

import importlib.resources
import json
import math
import re
import tomllib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple, Union, get_args

import msgspec
import numpy as np

from agents.localization import params as thesis
from agents.deployment import polygon
from bus.keys import check_name
from launcher.errors import UsageError

TAU = 2.0 * math.pi

Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Variance = Annotated[float, msgspec.Meta(ge=0.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0)]
NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]
Count = Annotated[int, msgspec.Meta(ge=0)]
Point = tuple[float, float]

#: Process names that agents may not take (they name hello/stats keys of their own).
RESERVED_IDS = frozenset({"world", "launcher", "recorder"})

#: Float fields where ``inf`` means "unlimited" (every other float must be finite).
_INFINITE_OK = frozenset({"sensors.range", "radio.range"})

_UNIT_SQUARE: tuple[Point, ...] = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))


class _Schema(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base of every scenario Struct: unknown keys refused, values immutable."""


# --------------------------------------------------------------------------- robots' paths


class ThesisPath(_Schema, tag_field="kind", tag="thesis"):
    """The thesis's typical trajectory (Sec. 6.1.1, Fig. 40), started from the robot's pose.

    ``straight_steps`` steps at ``straight_speed``, then ``turn_steps`` steps at ``turn_speed``
    turning ``turn_step`` rad per step (sign = direction, + is counter-clockwise); a step lasts
    ``step`` s (0.1 s: 8 cm, then 10 cm per step on a 0.4 m radius, design.md). Afterwards the
    robot stops (``after = "stop"``) or keeps turning (``"turn"``). The command depends on
    simulated time only, so the trajectory does not change with the tick length ``dt``.
    """

    straight_steps: Count = thesis.STRAIGHT_STEPS
    straight_speed: NonNegative = thesis.STRAIGHT_SPEED
    turn_steps: Count = thesis.TURN_STEPS
    turn_speed: NonNegative = thesis.TURN_SPEED
    turn_step: float = thesis.TURN_DTHETA
    step: Positive = thesis.DT
    after: Literal["stop", "turn"] = "turn"


class WaypointPath(_Schema, tag_field="kind", tag="waypoints"):
    """Go to each waypoint in turn (a go-to-goal controller on the robot's ESTIMATED pose).

    A waypoint counts as reached within ``tolerance`` m; then the next one is the target (after
    the last: stop, or start again at the first if ``loop``). Commands: ``omega =
    clip(turn_gain * heading_error, -max_turn, max_turn)``, ``v = speed * max(0,
    cos(heading_error))``, capped so one tick does not overshoot the waypoint.
    """

    points: tuple[Point, ...]
    speed: Positive = 0.5
    tolerance: Positive = 0.05
    turn_gain: Positive = 3.0
    max_turn: Positive = 2.5
    loop: bool = False


RobotPath = Union[ThesisPath, WaypointPath]


# --------------------------------------------------------------------------- agents


class Beacon(_Schema):
    """A static beacon: its position and the isotropic variance of that position (m^2)."""

    id: str
    position: Point
    variance: Variance = 0.0


class Robot(_Schema):
    """A unicycle robot (Eq. 27), its noises and its path.

    ``speed_noise`` / ``turn_noise``: odometry variances of the measured v ((m/s)^2) and omega
    ((rad/s)^2) — the thesis's R_w = 0.01 is ``speed_noise``. ``motion_speed_noise`` /
    ``motion_turn_noise``: variances of the executed v and omega around the command (the world's
    ground truth). ``localize``: whether the robot runs ToTal + EKF (needs >= 3 beacons).
    """

    id: str
    pose: tuple[float, float, float]
    wheel_radius: Positive = 0.05
    axle: Positive = 0.2
    speed_noise: Variance = thesis.ODOMETRY_SPEED_VAR
    turn_noise: Variance = thesis.ODOMETRY_TURN_VAR
    motion_speed_noise: Variance = 0.0
    motion_turn_noise: Variance = 0.0
    localize: bool = True
    path: RobotPath = ThesisPath()


# --------------------------------------------------------------------------- sensing, radio


class Sensors(_Schema):
    """Bearing sensors of the robots: noise variance (rad^2), range (m), field of view (rad)."""

    bearing_var: Variance = thesis.BEARING_VAR
    range: Positive = math.inf
    fov: Annotated[float, msgspec.Meta(gt=0.0, le=TAU)] = TAU


class NoLoss(_Schema, tag_field="model", tag="none"):
    """Every in-range, unpartitioned message is delivered."""


class Bernoulli(_Schema, tag_field="model", tag="bernoulli"):
    """Each message is dropped independently with probability ``p``."""

    p: Probability


class GilbertElliott(_Schema, tag_field="model", tag="gilbert_elliott"):
    """Two-state Markov loss per directed link, stepped once per tick by the world.

    good -> bad with ``p_gb``, bad -> good with ``p_bg``; a message is lost with ``loss_good``
    or ``loss_bad`` in the link's current state. Bad runs last 1/p_bg ticks on average; the
    stationary bad fraction is p_gb / (p_gb + p_bg).
    """

    p_gb: Probability
    p_bg: Probability
    loss_good: Probability = 0.0
    loss_bad: Probability = 1.0


Loss = Union[NoLoss, Bernoulli, GilbertElliott]


class Partition(_Schema):
    """While ``start <= t < end`` (s), links between different ``groups`` are cut.

    Agents listed in no group form one more, implicit group.
    """

    start: NonNegative
    end: Positive
    groups: tuple[tuple[str, ...], ...]


class Radio(_Schema):
    """Agent-to-agent radio: range (m), loss model, latency (ticks), duplication, partitions."""

    range: Positive = math.inf
    loss: Loss = NoLoss()
    latency: Count = 0
    duplicate: Probability = 0.0
    partitions: tuple[Partition, ...] = ()


class Localization(_Schema):
    """EKF update trigger (m, on the filter's own covariance) and the >3-beacon method."""

    trigger: Positive = thesis.TRIGGER_THRESHOLD
    method: Literal["best", "fused", "lsq"] = "best"


class Scenario(_Schema):
    """One run: mission polygon, agents, sensors, radio, tick length, duration, seed."""

    name: str
    seed: Count = 0
    dt: Positive = 0.1
    duration: Positive = 15.0
    mission: tuple[Point, ...] = _UNIT_SQUARE
    beacons: tuple[Beacon, ...] = ()
    robots: tuple[Robot, ...] = ()
    sensors: Sensors = Sensors()
    radio: Radio = Radio()
    localization: Localization = Localization()


# --------------------------------------------------------------------------- loading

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


def loads(data: bytes | str, source: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML; ``source`` names the file in error messages."""
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise UsageError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        raw = tomllib.loads(data)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{source}: invalid TOML: {exc}") from None
    try:
        scenario = msgspec.convert(raw, Scenario)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise UsageError(f"{source}: {key}: {reason}") from None
    return validate(scenario, source)


def load(path: Path | str) -> Scenario:
    """Load and validate a scenario file; raises :class:`UsageError` naming file, key and reason."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UsageError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise UsageError(f"{path}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot read scenario file: {exc.strerror or exc}") from None
    return loads(data, source=str(path))


def examples() -> list[str]:
    """Names of the scenarios shipped in the package (``launcher/scenarios/<name>.toml``)."""
    folder = importlib.resources.files("launcher.scenarios")
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def example(name: str) -> Scenario:
    """A shipped scenario by name (e.g. ``"demo"``, ``"lossy"``)."""
    if name not in examples():
        raise UsageError(f"no shipped scenario {name!r} (shipped: {', '.join(examples())})")
    resource = importlib.resources.files("launcher.scenarios") / f"{name}.toml"
    return loads(resource.read_bytes(), source=f"launcher/scenarios/{name}.toml")


def demo() -> Scenario:
    """The embedded default scenario (``swarm demo``): ``launcher/scenarios/demo.toml``."""
    return example("demo")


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

    localizing = [r.id for r in s.robots if r.localize]
    if localizing and len(s.beacons) < 3:
        yield "beacons", (
            f"robot {localizing[0]!r} localizes, which needs at least 3 beacons (ToTal); "
            f"got {len(s.beacons)} (or set localize = false)"
        )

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


def validate(s: Scenario, source: str = "<scenario>") -> Scenario:
    """Return ``s`` if it is meaningful; else raise ``UsageError("<source>: <key>: <reason>")``.

    Checks beyond the schema: finite numbers, valid/unique/unreserved ids, a simple mission
    polygon with >= 3 vertices, agents and waypoints inside it, >= 3 beacons if a robot
    localizes, at least one tick, partitions with end > start naming known ids once.
    """
    for key, reason in _problems(s):
        raise UsageError(f"{source}: {key}: {reason}")
    return s


def with_overrides(s: Scenario, seed: int | None = None, duration: float | None = None) -> Scenario:
    """``s`` with the CLI's ``--seed`` / ``--duration`` applied (None keeps the scenario's)."""
    changes: dict[str, Any] = {}
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise UsageError(f"--seed: must be an integer >= 0, got {seed!r}")
        changes["seed"] = seed
    if duration is not None:
        if not (isinstance(duration, (int, float)) and 0 < duration < math.inf):
            raise UsageError(f"--duration: must be a positive finite number of seconds, got {duration!r}")
        changes["duration"] = float(duration)
    return validate(msgspec.structs.replace(s, **changes), f"{s.name} (with overrides)")


# --------------------------------------------------------------------------- derived facts


def n_ticks(s: Scenario) -> int:
    """Number of ticks in the run: ``ceil(duration / dt)`` (tolerant of float round-off)."""
    return max(1, math.ceil(s.duration / s.dt - 1e-9))


def tick_time_ns(s: Scenario, tick: int) -> int:
    """Simulated time of ``tick`` in integer ns (``round(tick * dt * 1e9)``), the MCAP log_time."""
    return round(tick * s.dt * 1e9)


def agent_ids(s: Scenario, kind: Literal["beacon", "robot"] | None = None) -> list[str]:
    """Agent ids of one kind in file order, or all (beacons first, then robots)."""
    beacons = [b.id for b in s.beacons]
    robots = [r.id for r in s.robots]
    if kind == "beacon":
        return beacons
    if kind == "robot":
        return robots
    if kind is None:
        return beacons + robots
    raise ValueError(f"kind must be 'beacon', 'robot' or None, got {kind!r}")


def describe(s: Scenario) -> dict[str, str]:
    """String metadata of a run's scenario (for the MCAP ``run`` metadata record)."""
    return {
        "scenario": s.name,
        "seed": str(s.seed),
        "dt": repr(s.dt),
        "duration": repr(s.duration),
        "ticks": str(n_ticks(s)),
        "beacons": str(len(s.beacons)),
        "robots": str(len(s.robots)),
        "loss_model": loss_model(s.radio.loss),
    }


def loss_model(loss: Loss) -> str:
    """The ``model`` tag of a loss model: ``"none"``, ``"bernoulli"`` or ``"gilbert_elliott"``."""
    return str(type(loss).__struct_config__.tag)


# --------------------------------------------------------------------------- canonical TOML


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # JSON's escapes are valid TOML basic-string escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, dict) for v in value)


def _emit(table: dict[str, Any], name: str, header: str, out: list[str]) -> None:
    if header:
        out.append("")
        out.append(header)
    for key, value in table.items():
        if not isinstance(value, dict) and not _is_table_array(value):
            out.append(f"{key} = {_toml_value(value)}")
    for key, value in table.items():
        child = f"{name}.{key}" if name else key
        if isinstance(value, dict):
            _emit(value, child, f"[{child}]", out)
        elif _is_table_array(value):
            for item in value:
                _emit(item, child, f"[[{child}]]", out)


def to_toml_bytes(s: Scenario) -> bytes:
    """Canonical TOML of ``s`` with every default written out (MCAP attachment and metadata).

    Equal scenarios give equal bytes, and ``loads(to_toml_bytes(s)) == s``.
    """
    out: list[str] = []
    _emit(msgspec.to_builtins(s), "", "", out)
    return ("\n".join(out) + "\n").encode()


# --------------------------------------------------------------------------- geometry


def mission_contains(s: Scenario, points: np.ndarray) -> np.ndarray:
    """Whether points (..., 2) lie in the mission polygon (boundary included): bool (...)."""
    return polygon.contains(np.asarray(s.mission, dtype=float), np.asarray(points, dtype=float))


# --------------------------------------------------------------------------- path commands


class Command(NamedTuple):
    """A commanded unicycle input for one tick, and the waypoint index pursued next.

    ``target`` is the robot's only path state: pass the previous command's ``target`` back in
    at the next tick (start with 0). Thesis paths always return ``target = 0``.
    """

    v: float
    omega: float
    target: int


def _wrap(angle: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle, TAU)
    return math.pi if wrapped == -math.pi else wrapped


def path_command(
    robot: Robot, tick: int, dt: float, pose: Sequence[float] | np.ndarray, target: int = 0
) -> Command:
    """Commanded ``(v, omega)`` for the interval from tick ``tick`` to ``tick + 1``.

    ``pose`` (3,) is the robot's ESTIMATED (x, y, theta) — what the robot itself believes;
    only waypoint paths use it. ``target``: the waypoint index returned at the previous tick.
    Thesis path (Sec. 6.1.1): step ``floor(tick * dt / step)`` < ``straight_steps`` →
    (straight_speed, 0); then ``turn_steps`` steps of (turn_speed, turn_step / step)
    (1 m/s, 2.5 rad/s with the defaults); after that (0, 0) or keep turning.
    """
    path = robot.path
    if isinstance(path, ThesisPath):
        step = math.floor(tick * dt / path.step + 1e-9)
        turning = (path.turn_speed, path.turn_step / path.step)
        if step < path.straight_steps:
            return Command(path.straight_speed, 0.0, 0)
        if step < path.straight_steps + path.turn_steps or path.after == "turn":
            return Command(*turning, 0)
        return Command(0.0, 0.0, 0)

    x, y, theta = (float(c) for c in pose[:3])
    points, n = path.points, len(path.points)
    advanced = 0
    while True:  # skip every waypoint already within tolerance (at most one lap)
        if target >= n:
            if not path.loop:
                return Command(0.0, 0.0, n)
            target = 0
        gx, gy = points[target]
        distance = math.hypot(gx - x, gy - y)
        if distance > path.tolerance or advanced >= n:
            break
        target += 1
        advanced += 1
    error = _wrap(math.atan2(gy - y, gx - x) - theta)
    omega = max(-path.max_turn, min(path.max_turn, path.turn_gain * error))
    v = min(path.speed * max(0.0, math.cos(error)), distance / dt)
    return Command(v, omega, target)
