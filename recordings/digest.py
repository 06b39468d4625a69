"""The content digest of a recording: equal for two runs of the same scenario and seed.

SHA-256 over every message in canonical order — ``(sim_ns, key below the run prefix, payload)``
with the payload's :data:`bus.codec.VOLATILE_FIELDS` removed (at any depth) and re-encoded as
canonical JSON (sorted keys, no spaces) — followed by the stable run metadata and the
attachments. Arrival order, MCAP sequence numbers, HLC wall times, the run id (with its nonce,
also where a ``Stats`` names full keys), pids, hosts and package versions do not enter it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import msgspec

from beaconswarm.bus import keys
from beaconswarm.bus.codec import VOLATILE_FIELDS
from beaconswarm.recordings import reader

#: Keys of the ``run`` metadata record that describe the run's content (not the machine).
STABLE_METADATA = ("scenario", "seed")

_MALFORMED = b"malformed:"
#: Key kinds published twice, verbatim, for want of an answer: the world's rows and readings,
#: and an agent's Done again when they come again (bus.lockstep.AgentCore._answer_again).
RESENT = frozenset({keys.LINKS, keys.SENSE, keys.DONE})


def _strip(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in VOLATILE_FIELDS}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def canonical_payload(data: bytes) -> bytes:
    """Canonical JSON of a payload without volatile fields; a malformed payload is kept as is.

    A ``Stats``' counts are by full key: they are counted by key below the run prefix, since the
    run id (with its nonce) is not content.
    """
    try:
        value = msgspec.json.decode(data)
    except msgspec.DecodeError:
        return _MALFORMED + bytes(data)
    if isinstance(value, dict) and isinstance(value.get("published"), dict):
        value["published"] = {relative_key(k): n for k, n in value["published"].items()}
    return json.dumps(_strip(value), sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()


def relative_key(key: str) -> str:
    """``<kind>/<name>`` of ``swarm/<run>/<kind>/<name>`` (the run id is not content)."""
    parts = key.split("/", 2)
    return parts[2] if len(parts) == 3 and parts[0] == "swarm" else key


def canonical_entries(messages: Iterable[tuple[int, str, bytes]]) -> list[tuple[int, str, bytes]]:
    """``(sim_ns, key below the run prefix, canonical payload)`` of every message, in the
    digest's order: what :func:`digest_of` hashes (and what ``swarm verify`` compares)."""
    entries = sorted((sim_ns, relative_key(key), canonical_payload(data)) for sim_ns, key, data in messages)
    # The world's resend of a row or reading that went unanswered (agents.world.clock.RESEND_S),
    # and the Done answering it again, are the same message again: a verbatim repeat of those
    # counts once (any other repeat counts).
    return [e for i, e in enumerate(entries) if not (i and e == entries[i - 1] and e[1].split("/", 1)[0] in RESENT)]


def digest_of(messages: Iterable[tuple[int, str, bytes]], run_metadata: dict[str, str] | None = None,
              attachments: dict[str, bytes] | None = None) -> str:
    """Hex SHA-256 of ``(sim_ns, key, payload)`` triples in canonical order plus metadata."""
    entries = canonical_entries(messages)
    sha = hashlib.sha256()
    for sim_ns, key, payload in entries:
        sha.update(f"{sim_ns}\t{key}\t{len(payload)}\t".encode())
        sha.update(payload)
    run_metadata = run_metadata or {}
    stable = {name: run_metadata[name] for name in STABLE_METADATA if name in run_metadata}
    sha.update(b"\nmetadata\t" + json.dumps(stable, sort_keys=True).encode())
    for name, data in sorted((attachments or {}).items()):
        sha.update(f"\nattachment\t{name}\t{len(data)}\t".encode())
        sha.update(data)
    return sha.hexdigest()


def digest(path: Path) -> str:
    """The content digest of the recording at ``path`` (see the module docstring)."""
    messages = ((r.sim_ns, r.key, r.data) for r in reader.records(path))
    return digest_of(messages, reader.metadata(path).get("run", {}), reader.attachments(path))
