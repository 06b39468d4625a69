"""Every agent's behaviour resolved: its ``behaviour`` table validated against the registry
(:mod:`agents.behaviours`) into its params Struct, the defaults a ``[deployment]`` or ``[coverage]``
table implies applied, and a robot's body chosen."""

from __future__ import annotations

from typing import Any

import msgspec

from beaconswarm.agents.scenario.errors import ScenarioError
from beaconswarm.agents.scenario.errors import clip as _clip
from beaconswarm.agents.scenario.errors import translate as _translate
from beaconswarm.agents.scenario.schema import RESERVED_IDS, Scenario
from beaconswarm.bus.keys import check_name


def _agent_behaviour(agent: Any, kind: str, where: str, source: str, default: str | None = None,
                     scenario: Scenario | None = None) -> Any:
    """``agent`` with its ``behaviour`` table validated into its behaviour's params Struct (and a
    robot's ``body`` resolved); raises :class:`ScenarioError` naming the dotted key."""
    from beaconswarm.agents import behaviours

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
        raise ScenarioError(f"{source}: {where}.behaviour.kind: {_clip(exc.args[0])}") from None  # it quotes the name
    if kind not in spec.kinds:
        raise ScenarioError(f"{source}: {where}.behaviour.kind: behaviour {name!r} is for {' or '.join(spec.kinds)} agents, not a {kind}")
    try:
        params = msgspec.convert(raw, spec.params)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise ScenarioError(f"{source}: {where}.behaviour.{key}: {reason}") from None
    changes: dict[str, Any] = {"behaviour": params}
    if kind == "robot":
        from beaconswarm.agents.world import bodies

        body = agent.body or (spec.body if spec.body != "static" else "unicycle")
        if body not in bodies.MODELS or body == "static":
            known = ", ".join(repr(b) for b in bodies.MODELS if b != "static")
            raise ScenarioError(f"{source}: {where}.body: unknown body model {body!r} for a robot (known: {known})")
        sensors = spec.sensors_of(agent, scenario) if scenario is not None else spec.sensors
        # odometry is a body's own inputs: (v, omega) of a unicycle, or the attitude and yaw rate of
        # a quadrotor, which only a quadrotor's behaviour reads
        needed = "quadrotor" if spec.body == "quadrotor" else "unicycle"
        if "odometry" in sensors and body != needed:
            raise ScenarioError(f"{source}: {where}.body: behaviour {name!r} reads odometry, which needs body = \"{needed}\", got {body!r}")
        changes["body"] = body
    return msgspec.structs.replace(agent, **changes)


def with_behaviours(s: Scenario, source: str = "<scenario>", search: str | None = None) -> Scenario:
    """``s`` after importing its plugins, with every agent's behaviour resolved (see
    :func:`_agent_behaviour`)."""
    from beaconswarm.agents import behaviours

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
    from beaconswarm.agents.scenario.schema import Beacon, Robot

    struct = {"beacon": Beacon, "robot": Robot}.get(kind)
    if struct is None:
        raise ScenarioError(f"{source}: kind: expected 'beacon' or 'robot', got {kind!r}")
    try:
        value = msgspec.convert(spec, struct)
    except msgspec.ValidationError as exc:
        key, reason = _translate(exc)
        raise ScenarioError(f"{source}: {key}: {reason}") from None
    # The scenario's id rules (the schema bounds the length): a spawned id names keys too.
    try:
        check_name(value.id, "agent id")
    except ValueError as exc:
        raise ScenarioError(f"{source}: id: {exc}") from None
    if value.id in RESERVED_IDS:
        raise ScenarioError(f"{source}: id: agent id {value.id!r} is reserved for a process ({', '.join(sorted(RESERVED_IDS))})")
    return _agent_behaviour(value, kind, kind, source)
