"""Scripted faults: the ``--fault`` grammar, their checks, and when each one holds.

A fault is a ``[[faults]]`` table of the scenario (:data:`agents.scenario.schema.Fault`) or a
``swarm run --fault SPEC`` argument, the same fields in one line::

    KIND[:AGENT]@AT[,KEY=VALUE...]

    kill:b2@5                      # SIGKILL b2's process at t = 5 s
    restart:r1@4,down=0.5          # kill r1, a fresh process 0.5 s later
    hang:r1@3,wall=2               # SIGSTOP r1 for 2 wall seconds
    displace:b1@6,by=[0.2,0]       # b1's true position moves 0.2 m in x
    jam@4,center=[0.5,0.5],radius=0.3,duration=2
    corrupt@2,sender=b1,duration=1

``VALUE`` is a TOML value (``2``, ``0.5``, ``[0.2, 0]``, ``"text"``; a bare word is a string).
Ticks: a fault takes effect at ``ceil(at / dt)`` (:func:`fault_tick`); one with a ``duration``
holds for the ticks of :func:`fault_window`. Who applies what is :mod:`agents.world.faults`.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterator
from typing import Any

import msgspec
import numpy as np

from beaconswarm.agents.scenario.errors import translate
from beaconswarm.agents.scenario.schema import (
    FAULT_KINDS,
    MAX_FAULTS,
    BlindFault,
    CorruptFault,
    DisplaceFault,
    Fault,
    KidnapFault,
    RestartFault,
    Scenario,
    SlipFault,
)

_SPEC = re.compile(r"(?P<kind>[a-z]+)(?::(?P<agent>[^@,]+))?@(?P<at>[^,]+)(?:,(?P<rest>.*))?\Z", re.S)


def fault_tick(s: Scenario, fault: Any) -> int:
    """The tick at which ``fault`` takes effect: the first at or after its ``at`` (>= 1)."""
    return max(1, math.ceil(fault.at / s.dt - 1e-9))


def fault_window(s: Scenario, fault: Any) -> range:
    """The ticks a fault with a ``duration`` holds for: ``[ceil(at/dt), ceil((at+duration)/dt))``,
    at least one tick."""
    first = fault_tick(s, fault)
    return range(first, max(first + 1, math.ceil((fault.at + fault.duration) / s.dt - 1e-9)))


def rejoin_tick(s: Scenario, fault: RestartFault) -> int:
    """The tick a restarted agent's fresh process joins at (at least one tick after the kill)."""
    return fault_tick(s, fault) + max(1, math.ceil(fault.down / s.dt - 1e-9))


def parse(spec: str) -> dict[str, Any]:
    """The table of one ``--fault`` SPEC (module grammar); ``ValueError`` naming what is wrong."""
    match = _SPEC.match(spec.strip())
    if match is None:
        raise ValueError("expected KIND[:AGENT]@AT[,KEY=VALUE...] (e.g. kill:b2@5)")
    kind = match["kind"]
    if kind not in FAULT_KINDS:
        raise ValueError(f"kind: unknown fault kind {kind!r} (known: {', '.join(FAULT_KINDS)})")
    table: dict[str, Any] = {"kind": kind, "at": _value(match["at"], "at", spec)}
    if match["agent"] is not None:
        table["agent"] = match["agent"]
    for part in _split(match["rest"] or ""):
        key, eq, text = part.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"{part!r} is not KEY=VALUE")
        if key in table:
            raise ValueError(f"{key}: given twice")
        table[key] = _value(text, key, spec)
    return table


def split_values(text: str) -> list[str]:
    """``text`` split at the commas outside quotes, arrays and inline tables: ``0.1,[1, 2],"a,b"``
    is three parts (unstripped; a backslash escapes the next character in double quotes). The
    fault grammar's and ``swarm sweep --set``'s."""
    items: list[str] = []
    depth, quote, start, i = 0, "", 0, 0
    while i < len(text):
        char = text[i]
        if quote:
            if char == "\\" and quote == '"':
                i += 1  # an escaped character, whatever it is
            elif char == quote:
                quote = ""
        elif char in "\"'":
            quote = char
        elif char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        elif char == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
        i += 1
    items.append(text[start:])
    return items


def _split(text: str) -> Iterator[str]:
    """``text`` split at the commas outside brackets and quotes (a blank last part dropped)."""
    parts = split_values(text)
    if not parts[-1].strip():
        parts.pop()
    yield from parts


def _value(text: str, key: str, spec: str) -> Any:
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if re.fullmatch(r"[A-Za-z0-9_.-]+", text):
            return text  # a bare word: an id or a sensor name
        raise ValueError(f"{key}: {text!r} is not a TOML value") from None


def convert(table: dict[str, Any] | Any, where: str) -> Fault:
    """A fault Struct from its table (or the Struct itself); ``ValueError("<where>: <key>: <reason>")``."""
    if isinstance(table, tuple(FAULT_KINDS.values())):
        return table
    try:
        return msgspec.convert(table, Fault)  # type: ignore[arg-type]
    except msgspec.ValidationError as exc:
        key, reason = translate(exc)
        raise ValueError(f"{where}: {key}: {reason}") from None


def problems(s: Scenario, kinds: dict[str, str], mission: np.ndarray | None) -> Iterator[tuple[str, str]]:
    """``(dotted key, reason)`` for each fault that cannot apply: ``kinds`` is agent id -> kind
    (the scenario's agents), ``mission`` the valid mission polygon (None if it is not)."""
    from beaconswarm.agents import polygon
    from beaconswarm.agents.world import sensors

    if len(s.faults) > MAX_FAULTS:
        yield "faults", f"{len(s.faults)} faults, more than {MAX_FAULTS}"
        return
    robots = {r.id: r for r in s.robots}
    for i, f in enumerate(s.faults):
        where = f"faults[{i}]"
        kind = type(f).__struct_config__.tag
        if not f.at < s.duration:
            yield f"{where}.at", f"{f.at} s is not before the run ends ({s.duration} s)"
        agent = getattr(f, "agent", None)
        if agent is not None and agent not in kinds:
            yield f"{where}.agent", f"unknown agent id {agent!r} ({kind} needs one of the scenario's agents)"
            continue
        if isinstance(f, DisplaceFault):
            if kinds[f.agent] != "beacon":
                yield f"{where}.agent", f"displace moves a beacon; {f.agent!r} is a {kinds[f.agent]}"
            elif (f.to is None) == (f.by is None):
                yield where, "displace needs exactly one of to = [x, y] or by = [dx, dy]"
            elif mission is not None:
                beacon = next(b for b in s.beacons if b.id == f.agent)
                target = f.to if f.to is not None else (beacon.position[0] + f.by[0], beacon.position[1] + f.by[1])
                if not bool(polygon.contains(mission, np.asarray([target], dtype=float))[0]):
                    yield f"{where}.{'to' if f.to is not None else 'by'}", f"moves {f.agent!r} to {list(target)}, outside the mission polygon"
        elif isinstance(f, (KidnapFault, SlipFault)):
            if kinds[f.agent] != "robot":
                yield f"{where}.agent", f"{kind} is for a robot; {f.agent!r} is a {kinds[f.agent]}"
            elif isinstance(f, SlipFault) and robots[f.agent].body not in (None, "unicycle"):
                yield f"{where}.agent", f"slip biases odometry, which robot {f.agent!r} (body {robots[f.agent].body!r}) does not read"
            elif isinstance(f, KidnapFault) and mission is not None and not bool(
                    polygon.contains(mission, np.asarray([f.pose[:2]], dtype=float))[0]):
                yield f"{where}.pose", f"{list(f.pose[:2])} is outside the mission polygon"
        elif isinstance(f, BlindFault) and f.sensor != "all" and f.sensor not in sensors.MODELS:
            yield f"{where}.sensor", f"unknown sensor {f.sensor!r} (known: all, {', '.join(sensors.MODELS)})"
        elif isinstance(f, CorruptFault):
            for end in ("sender", "receiver"):
                name = getattr(f, end)
                if name is not None and name not in kinds:
                    yield f"{where}.{end}", f"unknown agent id {name!r}"
        elif isinstance(f, RestartFault) and rejoin_tick(s, f) > math.ceil(s.duration / s.dt - 1e-9):
            yield f"{where}.down", f"the fresh process would join at tick {rejoin_tick(s, f)}, after the run ends"


def raised(s: Scenario, agent: str, from_tick: int = 0) -> dict[int, str]:
    """Tick -> message of each ``raise`` fault of ``agent`` due at or after ``from_tick`` (a
    restarted agent's fresh process does not throw again what its first one threw)."""
    from beaconswarm.agents.scenario.schema import RaiseFault

    return {fault_tick(s, f): f.message for f in s.faults
            if isinstance(f, RaiseFault) and f.agent == agent and fault_tick(s, f) >= from_tick}


def slowed(s: Scenario, agent: str) -> dict[int, float]:
    """Tick -> wall seconds each answer of ``agent`` waits under its ``slow`` faults (the longest wins)."""
    from beaconswarm.agents.scenario.schema import SlowFault

    out: dict[int, float] = {}
    for f in s.faults:
        if isinstance(f, SlowFault) and f.agent == agent:
            for tick in fault_window(s, f):
                out[tick] = max(out.get(tick, 0.0), f.ms / 1000.0)
    return out
