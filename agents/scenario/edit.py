"""A scenario derived from another and validated again: the CLI's ``--seed`` / ``--duration``
(:func:`with_overrides`) and ``--fault`` (:func:`with_faults`)."""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

import msgspec

from beaconswarm.agents.scenario.errors import ScenarioError
from beaconswarm.agents.scenario.errors import brief as _brief
from beaconswarm.agents.scenario.faults import convert, parse
from beaconswarm.agents.scenario.load import validate
from beaconswarm.agents.scenario.schema import MAX_DURATION, MAX_SEED, Scenario


def with_overrides(s: Scenario, seed: int | None = None, duration: float | None = None) -> Scenario:
    """``s`` with the CLI's ``--seed`` / ``--duration`` applied (None keeps the scenario's)."""
    changes: dict[str, Any] = {}
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise ScenarioError(f"--seed: must be an integer from 0 to {MAX_SEED} (2^63 - 1: TOML's integers), got {_brief(seed)}")
        changes["seed"] = seed
    if duration is not None:
        if isinstance(duration, bool) or not (isinstance(duration, (int, float)) and 0 < duration <= MAX_DURATION):
            raise ScenarioError(f"--duration: must be a positive number of seconds, at most {MAX_DURATION:g}, got {_brief(duration)}")
        changes["duration"] = float(duration)
    return validate(msgspec.structs.replace(s, **changes), f"{s.name} (with overrides)")


def with_faults(s: Scenario, faults: Iterable[str | dict[str, Any] | Any]) -> Scenario:
    """``s`` with ``faults`` (``--fault`` specs, tables or Structs) added after its own, validated.

    Raises :class:`agents.scenario.ScenarioError` naming the spec (``--fault 'kill:b9@5'``) or
    the entry (``faults[3]``), the key and the reason.
    """
    added, named = list(s.faults), {}
    for spec in faults:
        where = f"--fault {spec!r}" if isinstance(spec, str) else f"faults[{len(added)}]"
        try:
            added.append(convert(parse(spec) if isinstance(spec, str) else spec, where))
        except ValueError as exc:
            text = str(exc)
            raise ScenarioError(text if text.startswith(where) else f"{where}: {text}") from None
        named[len(added) - 1] = where
    try:
        return validate(msgspec.structs.replace(s, faults=tuple(added)), s.name)
    except ScenarioError as exc:
        # A problem of a --fault names the spec, not its place in the list.
        found = re.match(r"[^:]*: faults\[(\d+)\]\.?", str(exc))
        if found is not None and int(found[1]) in named:
            rest = str(exc)[found.end():]
            raise ScenarioError(f"{named[int(found[1])]}: {rest}") from None
        raise
