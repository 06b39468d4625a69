"""A live view of a running swarm in Foxglove (``swarm run --live [PORT]``).

An observer of the run (the read-only Zenoh identity of :mod:`bus.access`) hears every message,
turns it into the same visual messages as ``swarm export --foxglove`` (:class:`recordings.foxglove.Visuals`:
``/scene``, ``/poses/<robot>``, ``/truth/<robot>``, ``/tf``, ``/log``) and serves them over
Foxglove's WebSocket protocol (subprotocol ``foxglove.sdk.v1``) with Foxglove's own SDK
(``foxglove-sdk``). In Foxglove: *Open connection* → *Foxglove WebSocket* → ``ws://127.0.0.1:PORT``.

The view is outside the run: it publishes nothing on the bus and enters no computation, so the
recording and its digest are the same with or without it. Messages are shown in the order they
arrive (a live view cannot wait for a tick to be complete; the export can), and a message nobody
can decode is counted in :attr:`LiveView.malformed` and skipped.
"""

from __future__ import annotations

import threading
from types import TracebackType
from typing import Any

import msgspec

from beaconswarm.bus.access import Link
from beaconswarm.recordings import foxglove as visuals
from beaconswarm.recordings import reader
from beaconswarm.recordings.recorder import Intake, sim_ns_of

#: The channels a viewer finds from the start (``/poses/<robot>`` and ``/truth/<robot>`` appear with their robot).
FIXED_TOPICS = ((visuals.SCENE, "foxglove.SceneUpdate"), (visuals.TF, "foxglove.FrameTransform"),
                (visuals.LOG, "foxglove.Log"))


class LiveView:
    """Serve run ``run`` (heard through the router at ``connect``) to Foxglove on ``host:port``.

    ``port=0`` picks a free port (:attr:`port` says which). Use as a context manager: the server
    and the Zenoh subscriber are up inside the ``with`` block, and both are closed at its end.
    """

    def __init__(self, connect: str | Link, run: str, *, host: str = "127.0.0.1", port: int = 0) -> None:
        self.connect, self.run, self.host, self.requested_port = connect, run, host, port
        self.heard = 0
        self.malformed = 0
        self._stop = threading.Event()
        self._channels: dict[str, Any] = {}

    def __enter__(self) -> LiveView:
        import foxglove
        import zenoh

        from beaconswarm.bus import keys
        from beaconswarm.bus.session import config

        self._foxglove = foxglove
        self._context = foxglove.Context()  # its own: two views in one process never mix channels
        self._server = foxglove.start_server(name=f"beaconswarm {self.run}", host=self.host,
                                             port=self.requested_port, context=self._context)
        try:
            self._session = zenoh.open(config(mode="client", connect=self.connect))
            self._intake = Intake(self._session, keys.wildcard(self.run))
        except BaseException:
            self._server.stop()
            raise
        self._visuals = visuals.Visuals(self._emit)
        # Advertised from the start, so a viewer can subscribe before the first tick is drawn.
        for topic, schema in FIXED_TOPICS:
            self._channel(topic, schema)
        self._thread = threading.Thread(target=self._pump, name="live-view", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._intake.close()
        self._session.close()
        for channel in self._channels.values():
            channel.close()
        self._server.stop()

    @property
    def port(self) -> int:
        """The port the WebSocket server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """The WebSocket address to open in Foxglove."""
        return f"ws://{self.host}:{self.port}"

    @property
    def scenes(self) -> int:
        """``/scene`` messages served so far."""
        return self._visuals.counts.get(visuals.SCENE, 0)

    def _pump(self) -> None:
        while not self._stop.is_set():
            item = self._intake.receive()
            if item is None:
                continue
            key, data, _timestamp = item
            self.heard += 1
            sim_ns = sim_ns_of(data)
            try:
                message = reader.decode(key, data)
            except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError):
                self.malformed += 1
                continue
            if sim_ns is None:
                continue
            try:
                self._visuals.feed(sim_ns, message)
            except (ValueError, TypeError, ArithmeticError):  # a message whose numbers draw nothing
                self.malformed += 1

    def _channel(self, topic: str, schema: str) -> Any:
        channel = self._channels.get(topic)
        if channel is None:
            described = self._foxglove.Schema(name=schema, encoding="jsonschema", data=visuals.schema_text(schema))
            channel = self._channels[topic] = self._foxglove.Channel(
                topic, schema=described, message_encoding="json", context=self._context)
        return channel

    def _emit(self, topic: str, schema: str, sim_ns: int, sequence: int, payload: dict[str, Any]) -> None:
        self._channel(topic, schema).log(visuals.encode(payload), log_time=visuals.time_of(sim_ns))
