"""The hall (launcher/scenarios/hall.toml): an L-shaped hall, a narrow field of view, a bursty
radio. With ``method = "lsq"`` a robot process used to die of ``LinAlgError: Singular matrix``;
now every method completes with every process alive, in one process and in many (same digest)."""

from __future__ import annotations

import msgspec
import pytest

from beaconswarm.launcher import scenarios
from beaconswarm.launcher.testing import run


def with_method(method: str):
    s = scenarios.example("hall")
    return msgspec.structs.replace(s, localization=msgspec.structs.replace(s.localization, method=method))


@pytest.mark.parametrize("method", ["lsq", "best", "fused"])
def test_every_method_completes_with_every_process_alive(method, tmp_path):
    view = run(with_method(method), tmp_path / f"{method}.mcap")
    assert view.result.stopped == "completed" and not view.result.problems()
    assert view.alive_at_end() == set(view.agents) and not view.crashes()
    assert not view.events(kind="exception")
    for robot in view.robots:
        assert view.metrics[robot]["rmse"] < 0.2, (robot, view.metrics[robot])
        assert view.metrics[robot]["updates"] > 0


def test_lsq_in_processes_gives_the_in_process_recording(tmp_path):
    processes = run(with_method("lsq"), tmp_path / "processes.mcap", inproc=False)
    assert processes.alive_at_end() == set(processes.agents) and not processes.result.problems()
    assert processes.digest == run(with_method("lsq"), tmp_path / "one.mcap").digest
