"""Layering: which of the project's packages may import which.

Every ``.py`` file under ``agents/``, ``bus/`` and ``recordings/`` is parsed with :mod:`ast`, so
imports inside functions and ``if TYPE_CHECKING:`` blocks count as much as top-level ones:
a lazy import still ties the layers together. Relative imports are resolved against the file's
package, and ``importlib.import_module("<literal>")`` counts as an import of that name.

The rules:

- ``agents`` and ``bus`` never import ``launcher`` (the CLI sits on top of them);
- ``recordings`` never imports ``launcher`` (its errors are its own, see ``recordings.errors``);
- ``bus`` imports nothing of ``agents`` but the scenario schema ``agents.scenario``, which every
  layer may read;
- the science (``agents/localization``, ``agents/deployment``, ``agents/coverage``,
  ``agents/polygon.py``) never imports ``zenoh``, ``mcap`` or ``bus``: it stays pure functions
  that run, and are tested, without a network or a recording.

A failure lists every offender as ``file:line: imports name``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("agents", "bus", "recordings")
#: The import namespace the four folders install under (pyproject's package-dir).
NAMESPACE = "beaconswarm"


def ns(*names: str) -> list[str]:
    """The installed names of the repository's dotted ``names`` (``bus.keys`` -> ``beaconswarm.bus.keys``)."""
    return [f"{NAMESPACE}.{n}" for n in names]
SCIENCE = ("agents/localization", "agents/deployment", "agents/coverage", "agents/polygon.py")


class Import(NamedTuple):
    path: str  # relative to the repository root, with "/"
    line: int
    name: str  # absolute dotted name; `from a import b` gives "a.b"

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: imports {self.name}"


def module_name(path: Path) -> str:
    """The dotted module name of a file of the repository (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([NAMESPACE, *parts])


def _resolve(module: str | None, level: int, package: str) -> str:
    """The absolute name of ``from <level dots><module> import ...`` in ``package``."""
    if level == 0:
        return module or ""
    base = package.split(".")
    if level - 1 > len(base) - 1:
        raise ValueError(f"relative import beyond the top-level package {package!r}")
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def imports_of(source: str, path: str, module: str, is_package: bool) -> Iterator[Import]:
    """Every import in ``source`` (the file ``path``, module ``module``), wherever it sits."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source, filename=path)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(path, node.lineno, alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module, node.level, package)
            for alias in node.names:
                # `from agents import scenario` imports agents.scenario; for a plain attribute
                # (`from bus.keys import split`) the longer name still starts with its module
                yield Import(path, node.lineno, base if alias.name == "*" else f"{base}.{alias.name}")
        elif isinstance(node, ast.Call) and _called(node.func) in _DYNAMIC and node.args:
            name = node.args[0]
            if isinstance(name, ast.Constant) and isinstance(name.value, str) and not name.value.startswith("."):
                yield Import(path, node.lineno, name.value)


_DYNAMIC = {"import_module", "__import__"}


def _called(func: ast.expr) -> str:
    if isinstance(func, ast.Attribute):
        return func.attr
    return func.id if isinstance(func, ast.Name) else ""


def files(*prefixes: str) -> list[Path]:
    """The ``.py`` files under the given folders (or the given files), sorted."""
    out: list[Path] = []
    for prefix in prefixes:
        target = ROOT / prefix
        out.extend([target] if target.suffix == ".py" else target.rglob("*.py"))
    return sorted(p for p in out if "__pycache__" not in p.parts)


def imports(*prefixes: str) -> list[Import]:
    found: list[Import] = []
    for p in files(*prefixes):
        rel = p.relative_to(ROOT).as_posix()
        found.extend(imports_of(p.read_text(encoding="utf-8"), rel, module_name(p), p.name == "__init__.py"))
    return found


def within(name: str, packages: Iterable[str]) -> bool:
    """Whether the dotted ``name`` is one of ``packages`` or inside one."""
    return any(name == p or name.startswith(p + ".") for p in packages)


def offenders(found: Iterable[Import], forbidden: Iterable[str], allowed: Iterable[str] = ()) -> list[Import]:
    forbidden, allowed = tuple(forbidden), tuple(allowed)
    return [i for i in found if within(i.name, forbidden) and not within(i.name, allowed)]


def report(bad: list[Import], rule: str) -> str:
    return f"{rule}: {len(bad)} offending import(s)\n" + "\n".join(f"  {i}" for i in bad)


# --------------------------------------------------------------------------- the collector itself


def test_the_collector_sees_every_kind_of_import():
    source = (
        "import zenoh\n"
        "import mcap.reader as r\n"
        "from beaconswarm.bus import keys, session\n"
        "from . import sibling\n"
        "from ..scenario.schema import Scenario\n"
        "from .. import polygon\n"
        "from beaconswarm.agents.scenario import *\n"
        "def lazy():\n"
        "    from beaconswarm.launcher.errors import UsageError\n"
        "    importlib.import_module('beaconswarm.launcher.cli')\n"
        "    __import__('zenoh.ext')\n"
        "if TYPE_CHECKING:\n"
        "    import beaconswarm.agents.world\n"
    )
    path = ROOT / "agents" / "deployment" / "x.py"
    got = [(i.line, i.name) for i in imports_of(source, "agents/deployment/x.py", module_name(path), False)]
    assert sorted(got) == [
        (1, "zenoh"),
        (2, "mcap.reader"),
        (3, "beaconswarm.bus.keys"),
        (3, "beaconswarm.bus.session"),
        (4, "beaconswarm.agents.deployment.sibling"),
        (5, "beaconswarm.agents.scenario.schema.Scenario"),
        (6, "beaconswarm.agents.polygon"),
        (7, "beaconswarm.agents.scenario"),
        (9, "beaconswarm.launcher.errors.UsageError"),
        (10, "beaconswarm.launcher.cli"),
        (11, "zenoh.ext"),
        (13, "beaconswarm.agents.world"),
    ]
    # in a package's __init__, one dot is the package itself
    init = ROOT / "agents" / "scenario" / "__init__.py"
    got = [i.name for i in imports_of("from . import load\n", "agents/scenario/__init__.py", module_name(init), True)]
    assert got == ["beaconswarm.agents.scenario.load"]


def test_the_rules_match_names_not_prefixes():
    found = [Import("bus/x.py", 1, n) for n in ("agents", "agents.scenario", "agents.scenario.schema.Point",
                                                 "agents.scenarios", "agentsx", "launcher_tools")]
    assert [i.name for i in offenders(found, ["agents"], allowed=["agents.scenario"])] == ["agents", "agents.scenarios"]
    assert offenders(found, ["launcher"]) == []


def test_every_import_of_the_project_goes_through_its_namespace():
    """Since the wheel installs ``beaconswarm.*`` only, a bare ``import bus`` works in the source tree
    (the repository root is on ``sys.path``) and nowhere else."""
    bad = offenders(imports("agents", "bus", "launcher", "recordings", "tests"), ["agents", "bus", "launcher", "recordings"])
    assert not bad, report(bad, "import the project as beaconswarm.<package>")


@pytest.mark.parametrize("layer", LAYERS)
def test_every_layer_has_files_to_check(layer):
    assert len(files(layer)) >= 5, f"{layer}/: too few .py files found under {ROOT}"


# --------------------------------------------------------------------------- the rules


def test_agents_and_bus_do_not_import_the_launcher():
    bad = offenders(imports("agents", "bus"), ns("launcher"))
    assert not bad, report(bad, "agents/ and bus/ must not import launcher")


def test_recordings_do_not_import_the_launcher():
    bad = offenders(imports("recordings"), ns("launcher"))
    assert not bad, report(bad, "recordings/ must not import launcher (raise recordings.errors.RecordingError)")


def test_bus_imports_of_agents_are_only_the_scenario_schema():
    bad = offenders(imports("bus"), ns("agents"), allowed=ns("agents.scenario"))
    assert not bad, report(bad, "bus/ may import agents.scenario only")


def test_the_science_imports_no_transport_and_no_recording():
    for prefix in SCIENCE:
        assert (ROOT / prefix).exists(), f"{prefix}: missing (moved? update SCIENCE)"
    bad = offenders(imports(*SCIENCE), ["zenoh", "mcap", *ns("bus")])
    assert not bad, report(bad, "agents/localization, deployment, coverage and polygon.py must not import zenoh, mcap or bus")


# --------------------------------------------------------------------------- the module graph

PACKAGES = ("agents", "bus", "launcher", "recordings")
#: The lab (experiments, the thesis report, sweeps, benchmarks): it may import everything, and
#: nothing imports it but itself and the commands that run it.
LAB = "launcher/lab"
LAB_CALLERS = ("launcher/commands/bench.py", "launcher/commands/experiment.py", "launcher/commands/sweep.py")
#: A module over this many lines (a class over CLASS_LINES) holds more than one job.
MODULE_LINES = 600
CLASS_LINES = 300
#: The modules and classes over the limits today, each with its size: the list may only shrink
#: (a test fails on one not listed, and on one listed that has come under the limit or grown).
OVERSIZED = {
    "agents/deployment/node.py": 1027,
    "agents/deployment/node.py::Designer": 798,
    "agents/deployment/refine.py": 636,
    "agents/scenario/schema.py": 825,
    "agents/world/clock.py::Clock": 419,
    "bus/channel.py": 679,
    "bus/radio.py": 616,
    "launcher/generator.py": 1019,
    "launcher/lab/sweep.py": 950,
    "launcher/runner.py": 696,
    "recordings/coverage.py": 615,
    "recordings/coverage.py::Accumulator": 399,
    "recordings/deployment.py::Accumulator": 305,
    "recordings/reader.py": 623,
}


def graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports (lazy imports included; an imported name is
    counted as the module that defines it, a package as its ``__init__``)."""
    found = {module_name(p): p for p in files(*PACKAGES)}
    edges: dict[str, set[str]] = {m: set() for m in found}
    for module, p in found.items():
        rel = p.relative_to(ROOT).as_posix()
        for i in imports_of(p.read_text(encoding="utf-8"), rel, module, p.name == "__init__.py"):
            name = i.name
            while name and name not in found:
                name = name.rpartition(".")[0]
            if name and name != module:
                edges[module].add(name)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def test_the_cycle_finder_finds_a_cycle_and_only_cycles():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"d"}, "f": {"g"}, "g": {"f"}}
    assert sorted(cycles(edges)) == [["a", "b", "c"], ["f", "g"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules():
    found = cycles(graph())
    assert not found, "import cycles (lazy imports included):\n" + "\n".join("  " + " <-> ".join(c) for c in found)


def test_nothing_below_the_lab_imports_it():
    lab = module_name(ROOT / LAB / "__init__.py")
    callers = {module_name(ROOT / c) for c in LAB_CALLERS}
    bad = [i for i in offenders(imports(*PACKAGES), [lab])
           if not i.path.startswith(LAB + "/") and module_name(ROOT / i.path) not in callers]
    assert not bad, report(bad, "only the lab and the commands that run it import beaconswarm.launcher.lab")


def test_the_science_packages_hold_only_science():
    """Experiments, figures and benchmarks live in the lab, not beside the science."""
    strays = [p.relative_to(ROOT).as_posix() for p in files("agents", "bus", "recordings")
              if p.stem in ("experiment", "experiments", "figures", "bench", "reproduction", "sweep") or p.stem.startswith("bench_")]
    assert not strays, f"lab modules outside {LAB}/: {strays}"


def sizes() -> dict[str, int]:
    """Lines of every module, and of every class over CLASS_LINES (``path::Class``)."""
    out: dict[str, int] = {}
    for p in files(*PACKAGES):
        rel = p.relative_to(ROOT).as_posix()
        text = p.read_text(encoding="utf-8")
        out[rel] = len(text.splitlines())
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                out[f"{rel}::{node.name}"] = node.end_lineno - node.lineno + 1
    return out


def test_no_module_or_class_over_the_size_limit_but_the_listed_ones():
    measured = sizes()
    over = {name: n for name, n in measured.items() if n > (CLASS_LINES if "::" in name else MODULE_LINES)}
    new = {name: n for name, n in over.items() if name not in OVERSIZED}
    assert not new, f"over {MODULE_LINES} lines a module / {CLASS_LINES} a class (split it by job): {new}"
    shrunk = {name: measured.get(name) for name in OVERSIZED if name not in over}
    assert not shrunk, f"now under the limit (or gone): take them off OVERSIZED: {shrunk}"
    grown = {name: (OVERSIZED[name], over[name]) for name in OVERSIZED if name in over and over[name] > OVERSIZED[name]}
    assert not grown, f"listed as oversized and grown since (listed, now): {grown}"
