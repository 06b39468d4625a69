"""Fixtures of the end-to-end tests: real `swarm` processes, a real router on 127.0.0.1, real MCAP.

Every run is started in its own session (``start_new_session``) so that the tests can prove no
process of it survives: :func:`session_processes` lists every process of that session.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

#: 3 beacons (the thesis's Table 1 triangle) + 2 robots, a lossy radio with a short range,
#: duplicates and one tick of latency: every channel decision kind occurs in 3 s.
SMALL = """
name = "small"
seed = 3
dt = 0.1
duration = 3.0

[[beacons]]
id = "b1"
position = [0.65, 0.7598076211353316]
variance = 0.0001

[[beacons]]
id = "b2"
position = [0.65, 0.2401923788646684]
variance = 0.0001

[[beacons]]
id = "b3"
position = [0.2, 0.5]
variance = 0.0001

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.path]
kind = "thesis"

[[robots]]
id = "r2"
pose = [0.8, 0.2, 1.5707963267948966]
[robots.path]
kind = "waypoints"
points = [[0.8, 0.8], [0.3, 0.8], [0.3, 0.2]]
speed = 0.3
loop = true

[sensors]
bearing_var = 0.001
range = 2.0

[radio]
range = 0.9
latency = 1
duplicate = 0.1
[radio.loss]
model = "bernoulli"
p = 0.3
"""


def session_processes(sid: int) -> list[int]:
    """Pids of every live (non-zombie) process in session ``sid``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            found.append(int(entry))
    return found


def wait_no_processes(sid: int, timeout: float = 10.0) -> list[int]:
    """Wait until session ``sid`` is empty; returns what is left after ``timeout``."""
    deadline = time.monotonic() + timeout
    while (left := session_processes(sid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def start_swarm(*argv: str, cwd: Path | None = None) -> subprocess.Popen:
    """Start ``swarm ARGV...`` in a new session (its pid is the session id)."""
    return subprocess.Popen(
        [sys.executable, "-m", "beaconswarm.launcher.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=cwd,
    )


def run_swarm(*argv: str, timeout: float = 120.0, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``swarm ARGV...`` to the end; asserts that no process of it is left behind."""
    process = start_swarm(*argv, cwd=cwd)
    try:
        out, err = process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
    left = wait_no_processes(process.pid)
    assert not left, f"processes left behind by swarm {' '.join(argv)}: {left}"
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)


@pytest.fixture(scope="session")
def small_scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "small.toml"
    path.write_text(SMALL)
    return path


@pytest.fixture(scope="session")
def small_run(small_scenario, tmp_path_factory) -> Path:
    """One recording of the small scenario (seed 3), shared by the tests that only read it."""
    out = tmp_path_factory.mktemp("runs") / "small-3.mcap"
    result = run_swarm("run", str(small_scenario), "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


class Swarm:
    """The helpers above, handed to tests as the ``swarm`` fixture."""

    run = staticmethod(run_swarm)
    start = staticmethod(start_swarm)
    processes = staticmethod(session_processes)
    wait_no_processes = staticmethod(wait_no_processes)


@pytest.fixture(scope="session")
def swarm() -> type[Swarm]:
    return Swarm


@pytest.fixture(scope="session")
def deploy_on_one_host(tmp_path_factory):
    """``deploy.toml`` run whole over processes on this host once, for every test that compares a
    run across hosts or workers with it: ``(RunResult, recording path)``."""
    from beaconswarm.launcher import runner
    from beaconswarm.launcher.scenarios import example

    path = tmp_path_factory.mktemp("deploy-one-host") / "one.mcap"
    return runner.execute(example("deploy"), path), path
