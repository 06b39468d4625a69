"""Argument types shared by the subcommands (argparse turns their errors into exit code 2)."""

from __future__ import annotations

import argparse


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"seed must be >= 0, got {value}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def port(text: str) -> int:
    """A TCP port number, 0 (any free port) to 65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= value < 65536:
        raise argparse.ArgumentTypeError(f"expected a port number from 0 to 65535, got {value}")
    return value


def bindable(port: int, host: str = "127.0.0.1") -> str | None:
    """Why a server could not listen on ``host:port`` right now (None if it could)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((host, port))
        except OSError as exc:
            return exc.strerror or str(exc)
    return None


#: Zenoh link protocols ``--connect`` accepts (``<protocol>/<host>:<port>``).
PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")


def endpoint(text: str) -> str:
    """A Zenoh endpoint ``<protocol>/<host>:<port>`` (checked for form only: see :func:`reachable`)."""
    protocol, _, address = text.partition("/")
    host, _, port = address.rpartition(":")
    if protocol not in PROTOCOLS or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(
            f"expected <protocol>/<host>:<port> with protocol one of {', '.join(PROTOCOLS)} (e.g. tcp/127.0.0.1:7447), got {text!r}")
    return text


def host_count(text: str) -> int | str:
    """``auto`` or a positive count of hosts."""
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected auto or a positive count of hosts, got {text!r}")
    return value


def topology(text: str) -> str:
    """A router topology (:data:`launcher.runner.TOPOLOGIES`)."""
    from beaconswarm.launcher.runner import TOPOLOGIES

    if text not in TOPOLOGIES:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(TOPOLOGIES)}, got {text!r}")
    return text


def topologies(text: str) -> list[str]:
    """A comma-separated list of router topologies."""
    return [topology(name.strip()) for name in text.split(",")]


def reachable(text: str, timeout: float = 2.0) -> str | None:
    """Why nothing accepts a TCP connection at endpoint ``text`` (None if something does, or the
    protocol is not TCP-based): a dead ``--connect`` is refused at once, not after Zenoh's timeout."""
    import socket

    protocol, _, address = text.partition("/")
    if protocol not in ("tcp", "tls", "ws"):
        return None
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            return None
    except OSError as exc:
        return exc.strerror or str(exc)
