"""One digest under every numpy dispatch level this machine offers (:mod:`bus.cpu`).

Each level is a fresh interpreter whose environment disables numpy's dispatch targets from the
top down (``NPY_DISABLE_CPU_FEATURES``), as a machine without those CPU features would run:
on an AVX-512 machine ``native``, ``-AVX512_ICL``, ``-X86_V4 …``, ``-X86_V3 …`` (the baseline);
on an AVX2 machine ``native`` and the baseline. Under each, the shipped scenarios (demo, lossy,
hall, deploy, coverage, a faults run, a radio-models run) run in one process and their digests
must agree; a run over processes and ``swarm verify`` across two levels must agree with them.

The control: with the pin off (``BEACONSWARM_NUMPY_KERNELS=native``) the same interpreters
fingerprint numpy's float64 transcendental kernels, and the fingerprints of two levels differ
wherever the machine's kernels do — what the pin is there to stop.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from beaconswarm.launcher import testing
from beaconswarm.recordings import digest, reader

#: Shortened where a whole run takes long: deploy's first 6 s still grow 31 beacons by consensus.
SCENARIOS = {"demo": None, "lossy": None, "hall": None, "deploy": 6.0, "coverage": 10.0}
FAULTS = ["kill:b2@3", "kidnap:r1@4,pose=[0.6,0.4,0]", "blind:r2@2,duration=2", "slip:r1@5,duration=2,bias=[0.1,0.02]"]
RADIO = """
[radio.propagation]
exponent = 3.0
shadowing = 2.0
decorrelation = 0.3
[radio.capacity]
bits_per_tick = 2000
queue = 2
[radio.jitter]
distribution = "geometric"
p = 0.4
max = 3
[radio.collisions]
per_contender = 0.2
"""

#: Run in each level's interpreter: its kernels, a kernel fingerprint, every scenario's digest.
PROBE = r"""
import hashlib, json, sys
import beaconswarm.launcher.testing as testing          # the project first: the pin reaches numpy
import numpy as np
from beaconswarm.bus import cpu
from beaconswarm.recordings import digest

def fingerprint():
    x = np.linspace(-7.0, 7.0, 20011); y = np.cos(3.0 * x) + 1.3
    with np.errstate(all="ignore"):
        parts = [np.arctan2(y, x), np.arcsin(x / 8), np.arccos(x / 8), np.arctan(x), np.tan(x), np.tanh(x),
                 np.exp(x), np.expm1(x / 3), np.log(y), np.log1p(y), np.log10(y), np.power(y, x / 5)]
    return hashlib.sha256(b"".join(p.tobytes() for p in parts)).hexdigest()

spec = json.loads(sys.argv[1])
out = {"kernels": cpu.kernels(), "active": cpu.active(), "fingerprint": fingerprint(), "digests": {}}
for name, (scenario, faults, duration) in spec.get("runs", {}).items():
    view = testing.run(scenario, spec["dir"] + f"/{name}.mcap", faults=faults, duration=duration)
    out["digests"][name] = view.digest
print(json.dumps(out))
"""


def _env(disable: list[str], native: bool = False) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES", "BEACONSWARM_NUMPY_KERNELS")}
    if disable:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(disable)
    if native:
        env["BEACONSWARM_NUMPY_KERNELS"] = "native"
    return env


def _probe(disable: list[str], spec: dict, native: bool = False) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(spec)], env=_env(disable, native),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def machine_levels() -> list[list[str]]:
    """The dispatch levels this machine offers, top first, each as the targets it disables."""
    done = subprocess.run([sys.executable, "-c", "import json; from beaconswarm.bus import cpu; print(json.dumps(cpu.active()))"],
                          env=_env([], native=True), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    active = json.loads(done.stdout)
    return [active[i:] for i in range(len(active), -1, -1)]  # [] (native) first, all disabled last


def _name(disable: list[str]) -> str:
    return "native" if not disable else "-" + "-".join(disable)


@pytest.fixture(scope="module")
def levels(tmp_path_factory) -> dict[str, dict]:
    """Per level: the pinned interpreter's probe with every run, and the unpinned one's kernels."""
    base = tmp_path_factory.mktemp("levels")
    runs = {name: [name, [], d] for name, d in SCENARIOS.items()}
    runs["faults"] = ["demo", FAULTS, None]
    runs["radio"] = [str(_radio_scenario(base)), [], None]

    def level(disable: list[str]) -> dict:
        where = base / _name(disable)
        where.mkdir()
        pinned = _probe(disable, {"dir": str(where), "runs": runs})
        unpinned = _probe(disable, {"dir": str(where)}, native=True)
        return {"pinned": pinned, "native": unpinned, "dir": where}

    offered = machine_levels()
    with ThreadPoolExecutor(max_workers=2) as pool:  # one interpreter per core
        return dict(zip(map(_name, offered), pool.map(level, offered)))


def _radio_scenario(base: Path) -> Path:
    """demo with the radio models on (the demo's radio table gains propagation, capacity, jitter, collisions)."""
    from beaconswarm.agents.scenario.canonical import to_toml_bytes

    text = to_toml_bytes(testing.resolve("demo")).decode()
    path = base / "demo_radio.toml"
    path.write_text(text + RADIO)
    return path


def test_every_level_this_machine_offers_gives_one_digest(levels, capsys):
    with capsys.disabled():
        print(f"\nnumpy dispatch levels tried: {', '.join(levels)}; "
              + "; ".join(f"{k}: pin off runs {v['native']['kernels']}" for k, v in levels.items()))
    assert len(levels) >= 1
    kernels = {v["pinned"]["kernels"] for v in levels.values()}
    assert len(kernels) == 1 and next(iter(kernels)).startswith("baseline "), kernels
    assert all(v["pinned"]["active"] == [] for v in levels.values())
    first = next(iter(levels.values()))["pinned"]["digests"]
    assert sorted(first) == sorted([*SCENARIOS, "faults", "radio"])
    for name, level in levels.items():
        assert level["pinned"]["digests"] == first, f"level {name} records other digests"
    assert len(set(first.values())) == len(first)  # seven different runs, not one run seven times


def test_the_pin_computes_with_the_baseline_kernels_whatever_the_cpu_dispatches(levels):
    """Pinned, every level computes the bits of the lowest level; unpinned, the levels differ where
    the machine's kernels do (that they can is why the pin exists)."""
    lowest = list(levels.values())[-1]
    assert lowest["native"]["active"] == []  # every target disabled: numpy's baseline kernels
    for name, level in levels.items():
        assert level["pinned"]["fingerprint"] == lowest["native"]["fingerprint"], name
    natives = {level["native"]["fingerprint"] for level in levels.values()}
    if len(levels) > 1:
        # On this kind of machine (AVX2) float64 tanh differs between X86_V3 and the baseline; on
        # AVX-512, arctan2 and the others listed in the module docstring differ as well.
        assert len(natives) > 1, "the machine offers levels whose kernels agree bit for bit"


def test_a_run_over_processes_records_the_one_digest(levels, tmp_path):
    """Routers, world and agents in processes of their own, started from a pinned launcher."""
    top = next(iter(levels.values()))
    view = testing.run("demo", tmp_path / "processes.mcap", inproc=False)
    assert view.digest == top["pinned"]["digests"]["demo"]
    assert reader.metadata(Path(view.path))["run"]["version.numpy.kernels"] == top["pinned"]["kernels"]


def test_swarm_verify_under_one_level_of_a_recording_made_under_another(levels):
    names = list(levels)
    made, checked = names[0], names[-1]  # the machine's top level and its baseline
    recording = levels[made]["dir"] / "faults.mcap"
    assert reader.metadata(recording)["run"]["version.numpy.kernels"].startswith("baseline ")
    disable = [] if checked == "native" else checked.removeprefix("-").split("-")
    done = subprocess.run([sys.executable, "-m", "beaconswarm.launcher.cli", "verify", str(recording)], env=_env(disable),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "identical" in done.stdout
    assert "version " not in done.stdout  # the same kernels recorded on both sides
    assert digest.digest(recording) == levels[checked]["pinned"]["digests"]["faults"]
