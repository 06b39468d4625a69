"""The forkserver's warm-up: children start with the behaviours found and the heap frozen."""

from __future__ import annotations

import multiprocessing.forkserver
import subprocess
import sys

from beaconswarm.launcher import supervisor


def test_importing_it_discovers_the_behaviours_builds_the_decoders_and_freezes_the_heap():
    probe = (
        "import gc; import beaconswarm.launcher.warm; from beaconswarm.agents import behaviours; from beaconswarm.bus import messages;"
        "print(gc.get_freeze_count() > 10000, behaviours._discovered, messages.body_decoder.cache_info().currsize)"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "True", "1"]


def test_the_forkserver_imports_it_last():
    supervisor.context()
    preload = multiprocessing.forkserver._forkserver._preload_modules
    assert preload[-1] == supervisor.WARM and set(supervisor.PRELOAD) <= set(preload)
