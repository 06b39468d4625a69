"""The id of an agent spawned at run time, one place for every side that names it."""

from __future__ import annotations


def spawned_id(parent: str, n: int) -> str:
    """The id of ``parent``'s ``n``-th spawned agent (``n`` from 1): ``"<parent>.<n>"``.

    The agent's lockstep assigns it when it sends the spawn; a behaviour that must name the new
    agent in the same tick (a designer placing a beacon, a deployer dropping one) counts its
    own spawns and calls this too."""
    return f"{parent}.{n}"
