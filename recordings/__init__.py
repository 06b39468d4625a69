"""The MCAP recorder and everything that reads recordings."""

from beaconswarm.bus import cpu as _cpu

_cpu.pin()  # before anything imports numpy (bus.cpu): the same kernels, so the same digest, on every CPU
