"""The scenario: what a run holds. One schema, read by every layer (agents, bus, launcher, recordings).

- :mod:`agents.scenario.schema` — the Structs and their defaults (the ONE place for both), and
  facts derived from a scenario (:func:`n_ticks`, :func:`tick_time_ns`, :func:`agent_ids`, ...);
- :mod:`agents.scenario.load` — :func:`load` / :func:`loads` / :func:`validate` /
  :func:`with_overrides`, raising :class:`ScenarioError` naming file, dotted key and reason;
- :mod:`agents.scenario.canonical` — :func:`to_toml_bytes`, the canonical encoding.

The shipped scenarios are the launcher's (:mod:`launcher.scenarios`).
"""

from beaconswarm.agents.scenario.canonical import attachments, to_toml_bytes
from beaconswarm.agents.scenario.edit import with_faults, with_overrides
from beaconswarm.agents.scenario.errors import ScenarioError
from beaconswarm.agents.scenario.load import load, loads, validate
from beaconswarm.agents.scenario.resolve import agent, with_behaviours
from beaconswarm.agents.scenario.schema import *  # noqa: F403 - the schema's public names
from beaconswarm.agents.scenario.schema import __all__ as _schema_all

__all__ = ["attachments", "with_faults", "ScenarioError", "agent", "load", "loads", "validate", "with_behaviours", "with_overrides", "to_toml_bytes", *_schema_all]
