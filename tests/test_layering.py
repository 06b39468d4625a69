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
    return ".".join(parts)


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
        "from bus import keys, session\n"
        "from . import sibling\n"
        "from ..scenario.schema import Scenario\n"
        "from .. import polygon\n"
        "from agents.scenario import *\n"
        "def lazy():\n"
        "    from launcher.errors import UsageError\n"
        "    importlib.import_module('launcher.cli')\n"
        "    __import__('zenoh.ext')\n"
        "if TYPE_CHECKING:\n"
        "    import agents.world\n"
    )
    got = [(i.line, i.name) for i in imports_of(source, "agents/deployment/x.py", "agents.deployment.x", False)]
    assert sorted(got) == [
        (1, "zenoh"),
        (2, "mcap.reader"),
        (3, "bus.keys"),
        (3, "bus.session"),
        (4, "agents.deployment.sibling"),
        (5, "agents.scenario.schema.Scenario"),
        (6, "agents.polygon"),
        (7, "agents.scenario"),
        (9, "launcher.errors.UsageError"),
        (10, "launcher.cli"),
        (11, "zenoh.ext"),
        (13, "agents.world"),
    ]
    # in a package's __init__, one dot is the package itself
    got = [i.name for i in imports_of("from . import load\n", "agents/scenario/__init__.py", "agents.scenario", True)]
    assert got == ["agents.scenario.load"]


def test_the_rules_match_names_not_prefixes():
    found = [Import("bus/x.py", 1, n) for n in ("agents", "agents.scenario", "agents.scenario.schema.Point",
                                                 "agents.scenarios", "agentsx", "launcher_tools")]
    assert [i.name for i in offenders(found, ["agents"], allowed=["agents.scenario"])] == ["agents", "agents.scenarios"]
    assert offenders(found, ["launcher"]) == []


@pytest.mark.parametrize("layer", LAYERS)
def test_every_layer_has_files_to_check(layer):
    assert len(files(layer)) >= 5, f"{layer}/: too few .py files found under {ROOT}"


# --------------------------------------------------------------------------- the rules


def test_agents_and_bus_do_not_import_the_launcher():
    bad = offenders(imports("agents", "bus"), ["launcher"])
    assert not bad, report(bad, "agents/ and bus/ must not import launcher")


def test_recordings_do_not_import_the_launcher():
    bad = offenders(imports("recordings"), ["launcher"])
    assert not bad, report(bad, "recordings/ must not import launcher (raise recordings.errors.RecordingError)")


def test_bus_imports_of_agents_are_only_the_scenario_schema():
    bad = offenders(imports("bus"), ["agents"], allowed=["agents.scenario"])
    assert not bad, report(bad, "bus/ may import agents.scenario only")


def test_the_science_imports_no_transport_and_no_recording():
    for prefix in SCIENCE:
        assert (ROOT / prefix).exists(), f"{prefix}: missing (moved? update SCIENCE)"
    bad = offenders(imports(*SCIENCE), ["zenoh", "mcap", "bus"])
    assert not bad, report(bad, "agents/localization, deployment, coverage and polygon.py must not import zenoh, mcap or bus")
