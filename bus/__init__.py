"""Zenoh sessions, the key space, message types, the radio channel, the agents' lockstep half."""

from . import cpu as _cpu

_cpu.pin()  # before anything imports numpy: the baseline kernels, the same bits on every CPU
