"""What a scenario that cannot be used raises, and the words its message is made of."""

from __future__ import annotations

import re
from typing import Any, get_args

import msgspec

from beaconswarm.agents.scenario.schema import Loss, RobotPath


class ScenarioError(ValueError):
    """A scenario that cannot be used: the message names the file, the dotted key and the reason."""


_FIELD = re.compile(r"(unknown|missing required) field `(?P<field>[^`]+)`")
#: The tag values of each tagged union, by tag key (for "expected one of" in error messages).
_TAGS = {
    "model": tuple(kind.__struct_config__.tag for kind in get_args(Loss)),
    "kind": tuple(kind.__struct_config__.tag for kind in get_args(RobotPath)),
}
#: Longest key or reason quoted in an error message: a hostile key or value can be megabytes.
_MESSAGE_PART = 300


def clip(text: str, limit: int = _MESSAGE_PART) -> str:
    """``text`` cut to ``limit`` characters (with how much was cut), for error messages."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def brief(value: Any) -> str:
    """``repr(value)`` for an error message, short even for a huge string or integer."""
    try:
        return clip(repr(value), 80)
    except ValueError:  # an int past Python's 4300-digit str() limit
        return f"an {type(value).__name__} too large to print"


def translate(error: msgspec.ValidationError) -> tuple[str, str]:
    """``(dotted key, reason)`` from msgspec's ``"... - at `$.radio.loss.p`"`` message."""
    # rpartition, not a regex: linear even when an unknown key in the message is megabytes long.
    text = str(error)
    reason, at, tail = text.rpartition(" - at `$")
    if at and tail.endswith("`") and "`" not in tail[:-1]:
        path = tail[:-1].lstrip(".")
    else:
        reason, path = text, ""
    field = _FIELD.search(reason)
    if field is not None:
        path = f"{path}.{field['field']}" if path else field["field"]
        reason = "unknown key" if field.group(1) == "unknown" else "required key is missing"
    elif reason.startswith("Invalid value") and path.rsplit(".", 1)[-1] in _TAGS:
        choices = ", ".join(repr(t) for t in _TAGS[path.rsplit(".", 1)[-1]])
        reason = f"{reason[0].lower()}{reason[1:]} (expected one of {choices})"
    return clip(path) or "<top level>", clip(reason)
