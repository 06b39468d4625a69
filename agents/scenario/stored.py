"""A scenario handed to every process of a run as one file (:class:`Stored`), not once per process.

Passed as an argument, a scenario travels pickled through the forkserver's pipe once per
process, and above the pipe's 64 KiB the launcher's start of each process blocks until the child
has been forked and has read it: at 1000 agents (an 82 KB pickle) 12 of the 25 ms a start took,
and starts are serial. So the launcher writes the pickle once, user-only in its private run
directory, and every process gets this small reference; :func:`resolve` reads the file back and
refuses it unless its SHA-256 is the one the launcher computed (the file is trusted only as far
as that hash, which travelled in the process's own arguments).
"""

from __future__ import annotations

import hashlib
import pickle
from pathlib import Path

import msgspec

from beaconswarm.agents.scenario.errors import ScenarioError
from beaconswarm.agents.scenario.schema import Scenario


class Stored(msgspec.Struct, frozen=True):
    """Where the run's scenario pickle is (``path``) and its ``sha256`` (hex)."""

    path: str
    sha256: str


def encode(s: Scenario) -> tuple[bytes, str]:
    """The bytes :func:`resolve` reads back as ``s``, and their SHA-256 (hex)."""
    data = pickle.dumps(s, protocol=pickle.HIGHEST_PROTOCOL)
    return data, hashlib.sha256(data).hexdigest()


def resolve(s: Scenario | Stored) -> Scenario:
    """The scenario itself: ``s`` when it is one, else the stored file's, checked against its hash."""
    if not isinstance(s, Stored):
        return s
    try:
        data = Path(s.path).read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{s.path}: the run's stored scenario cannot be read: {exc.strerror}") from exc
    if hashlib.sha256(data).hexdigest() != s.sha256:
        raise ScenarioError(f"{s.path}: not the scenario the launcher stored (its SHA-256 differs)")
    scenario = pickle.loads(data)
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"{s.path}: holds a {type(scenario).__name__}, not a scenario")
    return scenario
