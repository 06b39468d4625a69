"""Same scenario + seed => same recording digest, whatever the load; another seed differs."""

import subprocess
import sys

from beaconswarm.recordings.digest import digest

HOG = "while True: pass"


def test_same_seed_same_digest_even_under_cpu_load(swarm, small_scenario, small_run, tmp_path):
    again = tmp_path / "again.mcap"
    assert swarm.run("run", str(small_scenario), "--out", str(again)).returncode == 0
    assert digest(again) == digest(small_run)

    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(2)]
    try:
        loaded = tmp_path / "loaded.mcap"
        assert swarm.run("run", str(small_scenario), "--out", str(loaded), timeout=240).returncode == 0
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert digest(loaded) == digest(small_run)


def test_another_seed_gives_another_digest(swarm, small_scenario, small_run, tmp_path):
    other = tmp_path / "other.mcap"
    assert swarm.run("run", str(small_scenario), "--seed", "4", "--out", str(other)).returncode == 0
    assert digest(other) != digest(small_run)
