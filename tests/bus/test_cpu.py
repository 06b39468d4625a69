"""beaconswarm.bus.cpu: the pin of numpy's kernels, and the refusal to compute a run without it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from beaconswarm.bus import cpu


def test_pin_asks_numpy_for_no_dispatch_target_and_drops_a_disable_list():
    env = {"NPY_DISABLE_CPU_FEATURES": "X86_V4", "PATH": "/bin"}
    cpu.pin(env)
    assert env == {"NPY_ENABLE_CPU_FEATURES": " ", "PATH": "/bin"}  # numpy refuses both variables at once


def test_the_opt_out_leaves_the_environment_as_it_is():
    env = {"BEACONSWARM_NUMPY_KERNELS": " Native ", "NPY_DISABLE_CPU_FEATURES": "X86_V4"}
    cpu.pin(env)
    assert env == {"BEACONSWARM_NUMPY_KERNELS": " Native ", "NPY_DISABLE_CPU_FEATURES": "X86_V4"}


def test_this_interpreter_is_pinned_by_the_projects_import():
    assert os.environ["NPY_ENABLE_CPU_FEATURES"] == " "
    assert cpu.active() == []
    assert cpu.kernels().startswith("baseline ")
    cpu.require_pinned()  # does not raise


#: numpy first, then the project: this interpreter keeps numpy's own kernels.
NUMPY_FIRST = r"""
import json, sys
import numpy
from beaconswarm.bus import cpu
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.launcher import scenarios
from beaconswarm.recordings import reader
s = scenarios.example("demo")
try:
    execute_inproc(s, sys.argv[1])
except cpu.KernelsNotPinned as exc:
    print(json.dumps({"refused": str(exc), "active": cpu.active()}))
else:
    print(json.dumps({"kernels": reader.metadata(sys.argv[1])["run"]["version.numpy.kernels"], "active": cpu.active()}))
"""


def _numpy_first(tmp_path, **extra: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_ENABLE_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES")}
    env.update(extra)
    done = subprocess.run([sys.executable, "-c", NUMPY_FIRST, str(tmp_path / "run.mcap")], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def dispatched() -> list[str]:
    """The targets numpy dispatches to on this machine with nothing pinned."""
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_ENABLE_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES")}
    done = subprocess.run([sys.executable, "-c", "import json, numpy; from beaconswarm.bus import cpu; print(json.dumps(cpu.active()))"],
                          env=env, capture_output=True, text=True, timeout=60)
    on = json.loads(done.stdout)
    if not on:
        pytest.skip("numpy dispatches to no target above its baseline on this CPU: nothing to refuse")
    return on


def test_an_in_process_run_refuses_numpy_imported_before_the_project(tmp_path, dispatched):
    out = _numpy_first(tmp_path)
    assert out["active"] == dispatched
    assert "numpy was imported before beaconswarm" in out["refused"]
    assert " ".join(dispatched) in out["refused"] and "NPY_ENABLE_CPU_FEATURES=' '" in out["refused"]
    assert not (tmp_path / "run.mcap").exists()  # refused before anything is written


def test_the_opt_out_runs_and_records_numpys_own_kernels(tmp_path, dispatched):
    out = _numpy_first(tmp_path, BEACONSWARM_NUMPY_KERNELS="native")
    assert out["kernels"].startswith("native ") and out["kernels"].endswith("+".join(dispatched))


def test_numpy_pinned_from_the_environment_needs_no_import_order(tmp_path, dispatched):
    out = _numpy_first(tmp_path, NPY_ENABLE_CPU_FEATURES=" ")
    assert out["active"] == [] and out["kernels"].startswith("baseline ")
