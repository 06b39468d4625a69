"""The thesis's experiments: every public module of this package is one ``swarm experiment NAME``.

An entry module has ``run(out: Path, seed: int, **options) -> dict`` (writes ``out/metrics.json``
and PNG figures, returns the metrics) and ``format_table(metrics) -> str``, and may have
``arguments(parser)`` adding its own options, whose ``dest`` are ``run``'s keywords (``--out`` and
``--seed`` are every experiment's), ``METRICS_FILE`` and ``FIGURES_GLOB`` (where its output is, for
the command's listing). ``thesis`` runs the others and judges the thesis's claims on their numbers.
"""

from __future__ import annotations

from beaconswarm.launcher.lab import entries


def names() -> list[str]:
    """Every experiment's name (nothing imported)."""
    return entries(__path__)
