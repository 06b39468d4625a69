"""Encoding of bus messages: msgspec Structs as JSON bytes, with MCAP-ready JSON schemas.

Payloads are JSON so that Foxglove and any MCAP tool can read them. Every inbound message is
decoded with a typed decoder (:func:`decoder`); a malformed one raises :class:`DecodeError`,
which the receiver counts and drops.
"""

from __future__ import annotations

import functools
import json
from typing import Any, TypeVar

import msgspec

T = TypeVar("T")

#: Message fields that carry wall-clock or OS facts (they differ between identical runs).
#: The recording digest leaves them out; nothing computed by an agent may depend on them.
VOLATILE_FIELDS = frozenset({"pid", "wall_ns", "host"})

DecodeError = msgspec.DecodeError

_encoder = msgspec.json.Encoder()


def encode(message: msgspec.Struct) -> bytes:
    """JSON bytes of one message."""
    return _encoder.encode(message)


@functools.cache
def decoder(message_type: type[T]) -> msgspec.json.Decoder:
    """The (cached) typed JSON decoder for ``message_type``."""
    return msgspec.json.Decoder(message_type)


def decode(payload: bytes | bytearray | memoryview, message_type: type[T]) -> T:
    """Decode ``payload`` as ``message_type``; raises :class:`DecodeError` on bad input."""
    return decoder(message_type).decode(payload)


@functools.cache
def json_schema(message_type: type) -> bytes:
    """A self-contained JSON schema (top level ``"type": "object"``) for an MCAP ``jsonschema`` schema.

    msgspec puts every Struct under ``$defs`` and makes the top level a ``$ref``; MCAP viewers
    want the object at the top, so the referenced definition is lifted there and the remaining
    definitions are kept beside it.
    """
    schema: dict[str, Any] = msgspec.json.schema(message_type)
    defs = schema.pop("$defs", {})
    ref = schema.get("$ref")
    if ref is not None:
        name = ref.rsplit("/", 1)[-1]
        top = dict(defs.pop(name))
        if defs:
            top["$defs"] = defs
        schema = top
    # Self-references of the lifted struct must now point at the top level.
    text = json.dumps(schema, sort_keys=True)
    if ref is not None:
        text = text.replace(f'"{ref}"', '"#"')
    return text.encode()
