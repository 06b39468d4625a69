"""Hosts on one machine: Linux network namespaces joined by veth pairs on a bridge.

A test bed for runs that span hosts (``runner.execute(hosts=...)``): host 0 is this machine's
own namespace, where the launcher, the world and the recorder run; hosts 1..n-1 are fresh
network namespaces, each reaching the others only through its veth pair and the bridge, so a
link can be cut (:meth:`Testbed.cut`) as a cable between two machines would be. Every address is
in a private /24 (``10.<a>.<b>.0/24``, picked per test bed) that the test bed creates and removes.

Needs root (``CAP_SYS_ADMIN``, ``CAP_NET_ADMIN``) and the ``ip`` tool: :func:`unavailable` says
why not, for a test to skip with. A process enters a host with :func:`enter` before it opens
any socket (forked children do it first thing, :mod:`launcher.supervisor`).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import secrets
import shutil
import subprocess
from collections.abc import Iterator

import msgspec

_CLONE_NEWNET = 0x40000000
#: The port every host's router listens on inside its own namespace (nothing else is there).
HOST_ROUTER_PORT = 7447
#: The port a host's router links to the other routers on when the links are TLS (its agents stay on TCP).
HOST_TLS_PORT = 7448


class Host(msgspec.Struct, frozen=True):
    """One host of a run: its name, its network namespace (None: the launcher's own) and the
    address its router listens on, reachable from the other hosts."""

    name: str
    netns: str | None
    address: str


def _ip(*args: str, netns: str | None = None) -> None:
    command = ["ip", *(["-n", netns] if netns else []), *args]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}: {done.stderr.strip() or f'exit {done.returncode}'}")


def unavailable() -> str | None:
    """Why this machine cannot make a test bed (not root, no ``ip``, namespaces refused), or None."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    probe = f"swarm-probe-{secrets.token_hex(3)}"
    try:
        _ip("netns", "add", probe)
    except RuntimeError as exc:
        return f"cannot create a network namespace: {exc}"
    with contextlib.suppress(RuntimeError):
        _ip("netns", "del", probe)
    return None


def enter(netns: str) -> None:
    """Move the calling thread, and every thread it starts from now on, into network namespace
    ``netns`` (``ip netns``'s ``/run/netns/<netns>``). Call it before any socket is opened."""
    fd = os.open(f"/run/netns/{netns}", os.O_RDONLY)
    try:
        if ctypes.CDLL(None, use_errno=True).setns(fd, _CLONE_NEWNET) != 0:
            errno = ctypes.get_errno()
            raise OSError(errno, f"setns into network namespace {netns!r}: {os.strerror(errno)}")
    finally:
        os.close(fd)


class Testbed:
    """``hosts`` hosts on one machine (host 0 this namespace, the others namespaces), linked by a
    bridge; created on entering the ``with`` block, removed with everything in it on leaving."""

    def __init__(self, hosts: int) -> None:
        if hosts < 1:
            raise ValueError(f"hosts: {hosts} is not a positive count")
        self.tag = secrets.token_hex(2)
        # A /24 of 10.0.0.0/8 per test bed: two at once on one machine do not collide.
        a, b = 100 + secrets.randbelow(100), secrets.randbelow(256)
        self.subnet = f"10.{a}.{b}"
        self.bridge = f"swbr{self.tag}"
        self.hosts = [Host("host0", None, f"{self.subnet}.1")] + [
            Host(f"host{k}", f"swarm-{self.tag}-h{k}", f"{self.subnet}.{k + 1}") for k in range(1, hosts)]

    def _veth(self, k: int) -> str:
        return f"swv{self.tag}{k}"

    def __enter__(self) -> Testbed:
        try:
            _ip("link", "add", self.bridge, "type", "bridge")
            _ip("addr", "add", f"{self.hosts[0].address}/24", "dev", self.bridge)
            _ip("link", "set", self.bridge, "up")
            for k, host in enumerate(self.hosts[1:], start=1):
                assert host.netns is not None
                _ip("netns", "add", host.netns)
                _ip("link", "set", "lo", "up", netns=host.netns)
                _ip("link", "add", self._veth(k), "type", "veth", "peer", "name", "eth0", "netns", host.netns)
                _ip("link", "set", self._veth(k), "master", self.bridge)
                _ip("link", "set", self._veth(k), "up")
                _ip("addr", "add", f"{host.address}/24", "dev", "eth0", netns=host.netns)
                _ip("link", "set", "eth0", "up", netns=host.netns)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        # Removing a namespace removes the veth end in it, and so the pair.
        for host in self.hosts[1:]:
            with contextlib.suppress(RuntimeError):
                _ip("netns", "del", host.netns or "")
        with contextlib.suppress(RuntimeError):
            _ip("link", "del", self.bridge)

    def set_link(self, k: int, up: bool) -> None:
        """Plug (``up``) or unplug host ``k``'s cable to the bridge (k >= 1)."""
        if not 1 <= k < len(self.hosts):
            raise ValueError(f"host {k}: only hosts 1..{len(self.hosts) - 1} have a cable")
        _ip("link", "set", self._veth(k), "up" if up else "down")

    @contextlib.contextmanager
    def cut(self, k: int) -> Iterator[None]:
        """Host ``k`` unplugged for the duration of the block."""
        self.set_link(k, False)
        try:
            yield
        finally:
            self.set_link(k, True)
