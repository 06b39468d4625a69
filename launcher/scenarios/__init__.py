"""The scenarios shipped with beaconswarm (``launcher/scenarios/<name>.toml``), by name."""

from __future__ import annotations

import importlib.resources

from beaconswarm.agents.scenario import Scenario, loads
from beaconswarm.launcher.errors import UsageError


def examples() -> list[str]:
    """Names of the shipped scenarios."""
    folder = importlib.resources.files(__name__)
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def example(name: str) -> Scenario:
    """A shipped scenario by name (e.g. ``"demo"``, ``"lossy"``)."""
    if name not in examples():
        raise UsageError(f"no shipped scenario {name!r} (shipped: {', '.join(examples())})")
    resource = importlib.resources.files(__name__) / f"{name}.toml"
    return loads(resource.read_bytes(), source=f"launcher/scenarios/{name}.toml")


def demo() -> Scenario:
    """The embedded default scenario (``swarm demo``): ``launcher/scenarios/demo.toml``."""
    return example("demo")
