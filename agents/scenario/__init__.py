"""The scenario: what a run holds. One schema, read by every layer (agents, bus, launcher, recordings).

- :mod:`agents.scenario.schema` — the Structs and their defaults (the ONE place for both), and
  facts derived from a scenario (:func:`n_ticks`, :func:`tick_time_ns`, :func:`agent_ids`, ...);
- :mod:`agents.scenario.load` — :func:`load` / :func:`loads` / :func:`validate` /
  :func:`with_overrides`, raising :class:`ScenarioError` naming file, dotted key and reason;
- :mod:`agents.scenario.canonical` — :func:`to_toml_bytes`, the canonical encoding.

The shipped scenarios are the launcher's (:mod:`launcher.scenarios`).
"""

from agents.scenario.canonical import attachments, to_toml_bytes
from agents.scenario.faults import with_faults
from agents.scenario.load import ScenarioError, agent, load, loads, validate, with_behaviours, with_overrides
from agents.scenario.schema import *  # noqa: F403 - the schema's public names
from agents.scenario.schema import __all__ as _schema_all

__all__ = ["attachments", "with_faults", "ScenarioError", "agent", "load", "loads", "validate", "with_behaviours", "with_overrides", "to_toml_bytes", *_schema_all]
