"""The forkserver's last preload: do once what every child would do again, then freeze the heap.

Imported by the forkserver only (:data:`launcher.supervisor.WARM`), after the heavy modules of
:data:`launcher.supervisor.PRELOAD`.
Measured in an agent process without it (cProfile of a beacon's whole life, 100-agent bench):
behaviour discovery (``importlib.metadata.entry_points``, a scan of every installed
distribution) took 30 ms of its 73 ms of CPU, the radio-body decoder 13 ms more, and every
child paid them again. After the warm-up the heap is frozen (``gc.freeze``): the children's
collections no longer walk the inherited objects, which would touch, and so copy, their pages.
"""

from __future__ import annotations

import gc

from beaconswarm.agents import behaviours
from beaconswarm.bus import codec, messages


def warm() -> None:
    """Discover the behaviours, build the decoders a child needs, freeze what exists now."""
    behaviours.discover()
    messages.body_decoder()
    for kind in messages.kinds():
        codec.decoder(messages.message_type(kind))
    gc.freeze()


warm()
