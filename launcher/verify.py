"""``swarm verify FILE``: run a recording's own scenario again and compare what it records.

The recording attaches its canonical scenario (with the seed and duration it ran with) and any
file that scenario names; :func:`verify` loads them, runs the scenario in one process
(:mod:`launcher.inproc`: the same digest as over processes, a tested property) and compares the
content of the two recordings in the digest's canonical order (:func:`recordings.digest.canonical_entries`).
Identical, or the first message that differs: its key, tick and the first field that differs,
with the package versions that differ between the recording and this installation.
"""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path
from typing import Any

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.canonical import DENSITY_ATTACHMENT, SCENARIO_ATTACHMENT
from beaconswarm.launcher.errors import UsageError
from beaconswarm.recordings import digest, reader


def recorded_scenario(path: Path, attached: dict[str, bytes], workdir: Path) -> scn.Scenario:
    """The scenario among the recording's ``attached`` files (``path`` names it in errors); a
    density file it names is restored into ``workdir`` (its recorded path may not exist here)."""
    text = attached.get(SCENARIO_ATTACHMENT)
    if text is None:
        raise UsageError(f"{path}: the recording has no {SCENARIO_ATTACHMENT} attachment: it cannot be run again")
    toml = text.decode("utf-8", "replace")
    if DENSITY_ATTACHMENT in attached:
        density = workdir / DENSITY_ATTACHMENT
        density.write_bytes(attached[DENSITY_ATTACHMENT])
        # The canonical TOML writes the grid density's absolute path as `file = "..."` in its
        # [coverage.density] table; its sha256 still pins the bytes.
        toml = re.sub(r'(?m)^(\[coverage\.density\][^\[]*?^file = )".*"$', lambda m: m.group(1) + json.dumps(str(density)), toml)
    return scn.loads(toml, source=f"{path}:{SCENARIO_ATTACHMENT}")


def _first_field(a: Any, b: Any, where: str = "") -> str:
    """The dotted path of the first field where JSON values ``a`` and ``b`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_field(a.get(k), b.get(k), f"{where}.{k}" if where else k)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return _first_field(x, y, f"{where}[{i}]")
    return where or "<payload>"


def _payload(data: bytes) -> Any:
    try:
        return json.loads(data)
    except ValueError:
        return None


def first_difference(recorded: list[tuple[int, str, bytes]], rerun: list[tuple[int, str, bytes]], dt: float) -> dict[str, Any] | None:
    """Where two canonical entry lists first differ (None if they are equal)."""
    for i, (a, b) in enumerate(zip(recorded, rerun)):
        if a != b:
            if a[:2] != b[:2]:  # another message is at this place in the order
                first = min(a, b)
                side = "recording" if first == a else "re-run"
                return {"index": i, "key": first[1], "sim_ns": first[0], "tick": round(first[0] / (dt * 1e9)),
                        "field": None, "what": f"only in the {side} here (the other has {max(a, b)[1]} at {max(a, b)[0]} ns)"}
            field = _first_field(_payload(a[2]), _payload(b[2]))
            return {"index": i, "key": a[1], "sim_ns": a[0], "tick": round(a[0] / (dt * 1e9)), "field": field,
                    "what": f"{field}: recorded {_short(_at(_payload(a[2]), field))}, re-run {_short(_at(_payload(b[2]), field))}"}
    if len(recorded) != len(rerun):
        longer, side = (recorded, "recording") if len(recorded) > len(rerun) else (rerun, "re-run")
        extra = longer[min(len(recorded), len(rerun))]
        return {"index": min(len(recorded), len(rerun)), "key": extra[1], "sim_ns": extra[0], "tick": round(extra[0] / (dt * 1e9)),
                "field": None, "what": f"{abs(len(recorded) - len(rerun))} more messages in the {side}, from here"}
    return None


def _at(value: Any, field: str) -> Any:
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", field):
        if part.startswith("[") and isinstance(value, list):
            index = int(part[1:-1])
            value = value[index] if index < len(value) else None
        elif isinstance(value, dict):
            value = value.get(part)
        else:
            return value
    return value


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def verify(path: Path, seed: int | None = None) -> dict[str, Any]:
    """Run the recording's scenario again (``seed``: another seed instead of the recorded one)
    and compare; JSON-ready: ``identical``, both digests, ``first_difference``, ``versions``."""
    from beaconswarm.launcher.inproc import execute_inproc

    path = Path(path)
    recorded = [(r.sim_ns, r.key, r.data) for r in reader.records(path)]
    meta = reader.metadata(path)
    attached = reader.attachments(path)
    with tempfile.TemporaryDirectory(prefix="swarm-verify-") as tmp:
        s = scn.with_overrides(recorded_scenario(path, attached, Path(tmp)), seed=seed)
        again = Path(tmp) / "again.mcap"
        execute_inproc(s, again)
        rerun = [(r.sim_ns, r.key, r.data) for r in reader.records(again)]
        rerun_meta = reader.metadata(again)
    run = meta.get("run", {})
    # Both against the recording's own attachments: the re-run's name a restored file's temp path.
    mine = digest.digest_of(recorded, run, attached)
    theirs = digest.digest_of(rerun, rerun_meta.get("run", {}), attached)
    versions = {k: {"recording": run.get(k), "here": v} for k, v in rerun_meta.get("run", {}).items()
                if k.startswith("version.") and run.get(k) != v}
    difference = None if mine == theirs else first_difference(
        digest.canonical_entries(recorded), digest.canonical_entries(rerun), s.dt)
    if difference is None and mine != theirs:
        difference = {"what": "the messages agree; the run metadata (scenario or seed) differs",
                      "recording": {k: run.get(k) for k in digest.STABLE_METADATA},
                      "re-run": {k: rerun_meta.get("run", {}).get(k) for k in digest.STABLE_METADATA}}
    return {"file": str(path), "seed": s.seed, "identical": mine == theirs, "digest": mine, "rerun_digest": theirs,
            "messages": len(recorded), "rerun_messages": len(rerun), "first_difference": difference, "versions": versions}


def format_verify(result: dict[str, Any]) -> str:
    """The verdict for a terminal."""
    lines = [f"file       {result['file']}", f"seed       {result['seed']}",
             f"recorded   {result['digest']}  ({result['messages']} messages)",
             f"re-run     {result['rerun_digest']}  ({result['rerun_messages']} messages)"]
    if result["identical"]:
        lines.append("identical: the scenario and seed give this recording again")
    else:
        d = result["first_difference"] or {}
        where = f"{d['key']} at tick {d['tick']}" if "key" in d else "metadata"
        lines.append(f"DIFFERENT: first at {where}: {d.get('what')}")
    for name, v in sorted(result["versions"].items()):
        lines.append(f"version    {name.removeprefix('version.')}: recorded {v['recording']}, here {v['here']}")
    return "\n".join(lines)
