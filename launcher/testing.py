"""The ``beaconswarm`` pytest plugin: the ``swarm`` fixture runs a scenario and hands back its recording.

Installed with the package (entry point ``pytest11``), so a user's test needs no conftest::

    def test_losing_a_beacon_keeps_the_robots_localized(swarm):
        view = swarm("demo", faults=["kill:b2@1.0"], duration=3.0, seed=7)
        assert view.faults()[0].agent == "b2"
        assert "b2" not in view.alive_at_end()
        for robot in view.robots:
            assert view.metrics[robot]["rmse"] < 0.1

``swarm(scenario, *, faults=(), inproc=True, seed=None, duration=None, out=None)`` returns a
:class:`recordings.view.RunView` with ``.result`` (the :class:`launcher.runner.RunResult`). Its
recording goes to the test's ``tmp_path`` unless ``out`` names a file.

Every pytest run of anyone who installs the package imports this module: it imports nothing
heavy (numpy, zenoh, mcap, the project's layers) until a test asks for ``swarm``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from beaconswarm.agents.scenario import Scenario
    from beaconswarm.recordings.view import RunView


def resolve(scenario: Scenario | str | Path) -> Scenario:
    """The scenario ``scenario`` names: a Scenario as is; a ``Path``, or a string with a ``/`` or
    ending in ``.toml``, is a scenario file (:func:`agents.scenario.load`); any other string is a
    shipped scenario's name (:func:`launcher.scenarios.example`, ``UsageError`` naming it and the
    shipped ones)."""
    import beaconswarm.agents.scenario as scn
    from beaconswarm.launcher import scenarios

    if isinstance(scenario, scn.Scenario):
        return scenario
    if not isinstance(scenario, (str, Path)):
        raise TypeError(f"swarm: a scenario is a Scenario, a TOML path or a shipped name, got {type(scenario).__name__}")
    if isinstance(scenario, Path) or "/" in scenario or scenario.endswith(".toml"):
        return scn.load(scenario)
    return scenarios.example(scenario)


def run(scenario: Scenario | str | Path, out: Path | str, *, faults: Iterable[Any] = (), inproc: bool = True,
        seed: int | None = None, duration: float | None = None) -> RunView:
    """Run ``scenario`` (see :func:`resolve`) with ``seed`` / ``duration`` overridden (``None``: the
    scenario's) and ``faults`` injected (fault specs as :func:`agents.scenario.with_faults` takes
    them: ``"kill:b2@5.0"``, dicts, Fault structs), recording to ``out``, in this process
    (``inproc``) or one process per agent; the view of its recording, with ``.result`` set."""
    import beaconswarm.agents.scenario as scn
    from beaconswarm.recordings.view import RunView

    s = scn.with_overrides(resolve(scenario), seed=seed, duration=duration)
    faults = tuple(faults)
    if faults:  # only then: a run without faults needs nothing of the fault machinery
        s = scn.with_faults(s, faults)
    if inproc:
        from beaconswarm.launcher.inproc import execute_inproc as execute
    else:
        from beaconswarm.launcher.runner import execute
    return RunView.from_result(execute(s, Path(out)))


@pytest.fixture
def swarm(tmp_path: Path) -> Callable[..., RunView]:
    """``swarm(scenario, *, faults=(), inproc=True, seed=None, duration=None, out=None) -> RunView``:
    run a scenario (a Scenario, a TOML path or a shipped name) and view its recording. Each call
    records to its own file in ``tmp_path`` unless ``out`` is given."""
    counter = itertools.count(1)

    def swarm(scenario: Scenario | str | Path, *, faults: Iterable[Any] = (), inproc: bool = True,
              seed: int | None = None, duration: float | None = None, out: Path | str | None = None) -> RunView:
        path = tmp_path / f"run-{next(counter)}.mcap" if out is None else Path(out)
        return run(scenario, path, faults=faults, inproc=inproc, seed=seed, duration=duration)

    return swarm
