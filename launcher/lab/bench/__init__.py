"""The benchmarks: every public module of this package is one ``swarm bench NAME``, by its name.

A benchmark prints ratios measured side by side in one run, never a timed test. An entry module
has ``run(quick=False, **options) -> dict`` and ``format_table(result) -> str``, and may have
``arguments(parser)`` adding its own options, whose ``dest`` are ``run``'s keywords (``--json``
and ``--quick`` are every benchmark's). A module whose name starts with ``_`` is a part of one.
"""

from __future__ import annotations

from beaconswarm.launcher.lab import entries


def names() -> list[str]:
    """Every benchmark's name (nothing imported)."""
    return entries(__path__)
