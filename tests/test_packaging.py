"""The distribution: one wheel whose only import name is ``beaconswarm``.

The wheel is built from a copy of the repository's four folders (nothing written into the source
tree) and installed into a fresh virtual environment that sees this one's dependencies through a
``.pth`` line (no download, and no ``.pth`` of this environment runs there: the editable install
stays invisible). In it: what ``pip install`` added to site-packages, ``swarm`` and
``python -m beaconswarm.launcher``, and a behaviour plug-in installed as a distribution of its
own that a scenario uses by its entry point alone (no ``plugins =``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("agents", "bus", "launcher", "recordings")
PLUGIN = ROOT / "tests" / "plugins" / "chirp.py"

SCENARIO = """
name = "chirping"
seed = 2
dt = 0.1
duration = 1.0

[[beacons]]
id = "b1"
position = [0.2, 0.2]
behaviour = {kind = "listen"}

[[robots]]
id = "r1"
pose = [0.5, 0.5, 0.0]
localize = false
behaviour = {kind = "chirp"}
"""


def _run(*argv: str | Path, cwd: Path) -> str:
    done = subprocess.run([str(a) for a in argv], cwd=cwd, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, f"{argv}: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for name in PACKAGES:
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path_factory.mktemp("dist")
    _run(sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "--no-index",
         "-w", out, src, cwd=src)
    [found] = out.glob("beaconswarm-*.whl")
    return found


@pytest.fixture(scope="module")
def venv(tmp_path_factory, wheel) -> tuple[Path, set[str]]:
    """A fresh environment with the wheel installed, and what the install added to site-packages."""
    home = tmp_path_factory.mktemp("venv")
    _run(sys.executable, "-m", "venv", "--without-pip", home, cwd=home)
    python = home / "bin" / "python"
    site = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=home).strip())
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    before = set(p.name for p in site.iterdir())
    _run(python, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", wheel, cwd=home)
    added = set(p.name for p in site.iterdir()) - before
    return home, added


def test_the_wheel_holds_one_top_level_name(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/", 1)[0] for n in names}
    assert top == {"beaconswarm", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info"}
    assert {n.split("/")[1] for n in names if n.startswith("beaconswarm/")} == set(PACKAGES)
    # what is not Python travels too: the shipped scenarios and the Foxglove schemas
    assert "beaconswarm/launcher/scenarios/demo.toml" in names
    assert any(n.startswith("beaconswarm/recordings/foxglove_schemas/") and n.endswith(".json") for n in names)
    entry = zipfile.ZipFile(wheel).read(f"{next(n for n in top if n.endswith('.dist-info'))}/entry_points.txt").decode()
    assert "swarm = beaconswarm.launcher.cli:main" in entry and "beaconswarm = beaconswarm.launcher.testing" in entry


def test_pip_install_adds_only_beaconswarm_to_site_packages(venv):
    _, added = venv
    assert {n for n in added if n != "__pycache__"} == {"beaconswarm", "beaconswarm-0.1.0.dist-info"}


def test_swarm_and_python_m_run_the_installed_cli(venv, tmp_path):
    home, _ = venv
    where = _run(home / "bin" / "python", "-c", "import beaconswarm.launcher as l; print(l.__file__)", cwd=tmp_path)
    assert Path(where.strip()).is_relative_to(home), where
    for name in PACKAGES:  # the repository's folders are not import names outside the source tree
        done = subprocess.run([home / "bin" / "python", "-c", f"import {name}"], cwd=tmp_path, capture_output=True)
        assert done.returncode != 0, f"import {name} works outside the source tree"
    by_script = _run(home / "bin" / "swarm", "--version", cwd=tmp_path)
    by_module = _run(home / "bin" / "python", "-m", "beaconswarm.launcher", "--version", cwd=tmp_path)
    assert by_script == by_module and "0.1.0" in by_script


def test_a_plugin_distribution_is_found_by_its_entry_point(venv, tmp_path):
    home, _ = venv
    plugin = tmp_path / "swarm-chirp"
    plugin.mkdir()
    shutil.copy(PLUGIN, plugin / "swarm_chirp.py")
    (plugin / "pyproject.toml").write_text(textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=68"]
        build-backend = "setuptools.build_meta"

        [project]
        name = "swarm-chirp"
        version = "1.0"

        [tool.setuptools]
        py-modules = ["swarm_chirp"]

        [project.entry-points."beaconswarm.behaviours"]
        chirp = "swarm_chirp"
    """))
    python = home / "bin" / "python"
    _run(python, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index", plugin, cwd=tmp_path)
    (tmp_path / "chirping.toml").write_text(SCENARIO)
    _run(home / "bin" / "swarm", "run", "--inproc", "chirping.toml", "--out", "chirping.mcap", cwd=tmp_path)
    counts = _run(python, "-c", textwrap.dedent("""
        import sys
        import msgspec
        from beaconswarm.bus import keys, messages
        from beaconswarm.recordings import reader
        sent, ticks = [], 0
        for r in reader.records(sys.argv[1]):
            kind = keys.split(r.key)[1]
            if kind == keys.RADIO:
                sent.append(msgspec.json.decode(msgspec.json.decode(r.data, type=messages.message_type(kind)).body)["n"])
            ticks += kind == keys.CLOCK
        print(ticks, *sent)
    """), tmp_path / "chirping.mcap", cwd=tmp_path).split()
    ticks, sent = int(counts[0]), [int(n) for n in counts[1:]]
    # the plug-in's robot sends one chirp at every tick it steps, numbered from 0
    assert ticks >= 10 and sent == list(range(ticks)), (ticks, sent)
