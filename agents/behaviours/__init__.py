"""The behaviour registry: what an agent does, chosen per agent in the scenario.

A behaviour is one module that calls :func:`register` with a :class:`BehaviourSpec`: its name
(the ``kind`` of the scenario's ``behaviour = {kind = "..."}`` table), its parameters (a
``msgspec.Struct`` validated like every scenario key), the agent kinds that may use it, the
radio bodies it sends, the sensors it needs from the world, the body model it moves with, and
its factory. Nothing else changes to add one (compare ARGoS's ``REGISTER_CONTROLLER``).

Where behaviours come from, in this order:

1. every module of this package (``agents/behaviours/*.py``);
2. the ``beaconswarm.behaviours`` entry-point group of installed distributions (each entry
   point names a module to import);
3. the scenario's ``plugins = ["module", ...]``: modules imported before the scenario is
   validated (a scenario file's own folder is searched first, as Python does for a script).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

import msgspec

from beaconswarm.bus.messages import register_body

#: Agent kinds: a beacon is a landmark the bearing sensors see; a robot is not.
AGENT_KINDS = ("beacon", "robot")
ENTRY_POINTS = "beaconswarm.behaviours"


class NoParams(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base of a behaviour's parameter Struct (declare it with ``tag_field="kind", tag=<name>``)."""


@dataclass(frozen=True)
class BehaviourSpec:
    """One behaviour: everything the runtime needs to know to run it.

    ``factory(agent, scenario)`` builds the per-agent :class:`bus.lockstep.Behaviour`; ``agent``
    is the agent's scenario Struct (``Beacon`` / ``Robot``) whose ``behaviour`` field holds the
    validated ``params``. ``sensors`` lists the sensor models the world computes for it each
    tick it is woken (``select_sensors(agent, scenario)``, if given, picks the subset one agent
    needs); an agent with sensors is woken by its reading, one without by the radio (and its
    timers). ``every_tick``: woken at every tick (a robot that drives) or only when it
    has something to do (a beacon). ``body``: the default body model for robots (a beacon is
    always static).
    """

    name: str
    params: type[msgspec.Struct]
    factory: Callable[[Any, Any], Any]
    kinds: tuple[str, ...] = AGENT_KINDS
    bodies: tuple[type[msgspec.Struct], ...] = ()
    sensors: tuple[str, ...] = ()
    every_tick: bool = False
    body: str = "unicycle"
    select_sensors: Callable[[Any, Any], tuple[str, ...]] | None = None
    doc: str = field(default="", compare=False)

    def sensors_of(self, agent: Any, scenario: Any) -> tuple[str, ...]:
        """The sensors the world reads for ``agent`` (a subset of ``sensors`` chosen by
        ``select_sensors(agent, scenario)`` when the behaviour's needs depend on the scenario)."""
        if self.select_sensors is None:
            return self.sensors
        chosen = tuple(self.select_sensors(agent, scenario))
        unknown = [name for name in chosen if name not in self.sensors]
        if unknown:
            raise ValueError(f"behaviour {self.name!r} selected sensors it does not declare: {unknown}")
        return chosen


_REGISTRY: dict[str, BehaviourSpec] = {}
_discovered = False


def register(spec: BehaviourSpec) -> BehaviourSpec:
    """Add ``spec`` to the registry (and its radio bodies to :mod:`bus.messages`); returns it.

    Raises ``ValueError`` for a taken name, a params Struct not tagged ``kind = <name>``, or an
    unknown sensor, body model or agent kind.
    """
    # The world's plug-in models (registered by their modules, which may import this one).
    from beaconswarm.agents.world import bodies, sensors

    config = spec.params.__struct_config__
    if config.tag_field != "kind" or config.tag != spec.name:
        raise ValueError(f"behaviour {spec.name!r}: params {spec.params.__name__} must be tagged tag_field='kind', tag={spec.name!r}")
    for sensor in spec.sensors:
        if sensor not in sensors.MODELS:
            raise ValueError(f"behaviour {spec.name!r}: unknown sensor {sensor!r} (known: {', '.join(sensors.MODELS)})")
    if spec.body not in bodies.MODELS:
        raise ValueError(f"behaviour {spec.name!r}: unknown body model {spec.body!r} (known: {', '.join(bodies.MODELS)})")
    for kind in spec.kinds:
        if kind not in AGENT_KINDS:
            raise ValueError(f"behaviour {spec.name!r}: unknown agent kind {kind!r}")
    known = _REGISTRY.get(spec.name)
    if known is not None and (known.factory.__module__, known.factory.__qualname__) != (spec.factory.__module__, spec.factory.__qualname__):
        raise ValueError(f"behaviour {spec.name!r} is already registered by {known.factory.__module__}")
    for body in spec.bodies:
        register_body(body)
    _REGISTRY[spec.name] = spec
    return spec


def discover() -> None:
    """Import this package's modules and the entry points' (once per process)."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    for module in pkgutil.iter_modules(__path__, prefix=f"{__name__}."):
        importlib.import_module(module.name)
    for entry in metadata.entry_points(group=ENTRY_POINTS):
        importlib.import_module(entry.value.split(":")[0])


def load_plugins(modules: Sequence[str], search: str | None = None) -> None:
    """Import the scenario's plugin ``modules`` (``search``: a folder tried first, the
    scenario file's). Raises ``ImportError`` naming the module that failed."""
    discover()
    if search is not None and modules and search not in sys.path:
        sys.path.insert(0, search)
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception as exc:
            raise ImportError(f"cannot import plugin module {name!r}: {exc}") from exc


def get(name: str) -> BehaviourSpec:
    """The behaviour called ``name``; ``KeyError`` naming the known ones otherwise."""
    discover()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown behaviour {name!r} (known: {', '.join(names())})") from None


def names() -> list[str]:
    """Every registered behaviour's name."""
    discover()
    return sorted(_REGISTRY)


def default(kind: str) -> str:
    """The behaviour of an agent whose scenario table names none."""
    return "position_server" if kind == "beacon" else "path_follower"
