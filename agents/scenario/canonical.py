"""The canonical TOML of a scenario: equal scenarios give equal bytes (the recording's attachment)."""

from __future__ import annotations

import json
import math
from typing import Any

import msgspec

from beaconswarm.agents.scenario.resolve import with_behaviours
from beaconswarm.agents.scenario.schema import Scenario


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
        if value is None:
            continue  # TOML has no null: an absent key is the schema's None default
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
    _emit(msgspec.to_builtins(with_behaviours(s)), "", "", out)
    return ("\n".join(out) + "\n").encode()



#: The recording's attachment holding the run's canonical scenario TOML.
SCENARIO_ATTACHMENT = "scenario.toml"
#: The recording's attachment holding a ``[coverage]`` grid density file's bytes.
DENSITY_ATTACHMENT = "density.npy"


def attachments(s: Scenario) -> dict[str, bytes]:
    """What a recording attaches so that it means its scenario alone: the canonical TOML
    (``scenario.toml``) and the files the scenario names (a grid density, ``density.npy``)."""
    from pathlib import Path

    from beaconswarm.agents.scenario.schema import GridDensity

    out = {SCENARIO_ATTACHMENT: to_toml_bytes(s)}
    if s.coverage is not None and isinstance(s.coverage.density, GridDensity):
        out[DENSITY_ATTACHMENT] = Path(s.coverage.density.file).read_bytes()
    return out
