"""The science as pure functions, the scenario schema, the world and the behaviours."""

from beaconswarm.bus import cpu as _cpu

_cpu.pin()  # before anything imports numpy (bus.cpu): the same kernels, so the same digest, on every CPU
