"""The lab: the thesis's experiments and its reproduction report, figures, sweeps and benchmarks.

It sits on top: it may import every layer, and nothing imports it but itself and the commands
that run it (``swarm experiment``, ``swarm bench``, ``swarm sweep``; ``tests/test_layering.py``).
``swarm experiment`` and ``swarm bench`` find their entries as ``swarm`` finds its commands: every
public module of :mod:`.experiments` and of :mod:`.bench` is one (:func:`entries`), and each
entry parses its own options (:func:`register`, :func:`parser_for`).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from collections.abc import Callable, Iterable
from types import ModuleType


def entries(path: Iterable[str]) -> list[str]:
    """The entry names of a lab package (its ``__path__``): its modules whose names do not start
    with ``_`` (those are parts of an entry), sorted. Nothing is imported."""
    return sorted(m.name for m in pkgutil.iter_modules(path) if not m.name.startswith("_"))


def register(subparsers: argparse._SubParsersAction, command: str, package: ModuleType, help: str) -> None:
    """``swarm COMMAND NAME [options]`` over the entries of ``package`` (a lab package): NAME is
    checked against :func:`entries`, the options are left for :func:`parser_for`, so that ``swarm
    COMMAND --help`` imports no entry."""
    names = entries(package.__path__)
    parser = subparsers.add_parser(command, help=help, description=f"{help[0].upper()}{help[1:]}: one of {', '.join(names)}; "
                                                                   f"`swarm {command} NAME --help` gives one's options.")
    parser.add_argument("entry", choices=names, metavar=command.upper(), help=f"one of: {', '.join(names)}")
    parser.add_argument("options", nargs=argparse.REMAINDER, help=f"its options (swarm {command} {command.upper()} --help)")


def parser_for(command: str, package: ModuleType, name: str,
               common: Callable[[argparse.ArgumentParser, str], None]) -> tuple[argparse.ArgumentParser, ModuleType]:
    """Entry ``name`` of ``package`` and its option parser: the options ``common(parser, name)``
    adds (every entry's), then the entry module's own ``arguments(parser)``, whose ``dest`` are its
    ``run``'s keywords."""
    module = importlib.import_module(f"{package.__name__}.{name}")
    parser = argparse.ArgumentParser(prog=f"swarm {command} {name}", description=(module.__doc__ or "").strip().split("\n")[0])
    common(parser, name)
    if hasattr(module, "arguments"):
        module.arguments(parser)
    return parser, module
