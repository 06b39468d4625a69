"""``swarm run --live``: Foxglove's WebSocket protocol served by foxglove-sdk, read by a real
WebSocket client (``websockets``) speaking the protocol as Foxglove does.

A recording is replayed onto a real router (``recordings.replay.Player``) while a live view
listens: the client receives as many scenes as ``swarm export --foxglove`` writes for the same
file, each valid against Foxglove's schema. A real multi-process run with ``live`` set has the
digest of the same run in one process (the view is outside the run).
"""

from __future__ import annotations

import json
import struct
import threading
import time
from pathlib import Path

import pytest

import beaconswarm.agents.scenario as scn
from beaconswarm.bus import session
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import foxglove, reader
from beaconswarm.recordings.digest import digest
from beaconswarm.recordings.live import FIXED_TOPICS, LiveView
from beaconswarm.recordings.replay import Player, recorded_run, select

websockets_sync = pytest.importorskip("websockets.sync.client")
jsonschema = pytest.importorskip("jsonschema")

SUBPROTOCOL = "foxglove.sdk.v1"  # foxglove-sdk 0.30 names its protocol so (it was foxglove.websocket.v1)
MESSAGE_DATA = 0x01  # the protocol's binary opcode of a message


class Viewer:
    """A Foxglove WebSocket client: subscribes to every channel advertised, keeps what arrives."""

    def __init__(self, url: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.ws = websockets_sync.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=2.0).__enter__()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        self.channels: dict[int, dict] = {}  # channel id -> advertised channel
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.messages: list[tuple[str, int, dict]] = []  # (topic, log time, payload)
        self.server_info: dict | None = None
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    self._control(json.loads(frame))
                elif frame[0] == MESSAGE_DATA:
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    with self._lock:
                        topic = self.channels[self.subscriptions[sub]]["topic"]
                        self.messages.append((topic, log_time, json.loads(frame[13:])))
        except Exception:  # the connection closed
            return

    def _control(self, op: dict) -> None:
        if op["op"] == "serverInfo":
            self.server_info = op
        elif op["op"] == "advertise":
            subscribe = []
            with self._lock:
                for channel in op["channels"]:
                    self.channels[channel["id"]] = channel
                    sub = len(self.subscriptions) + 1
                    self.subscriptions[sub] = channel["id"]
                    subscribe.append({"id": sub, "channelId": channel["id"]})
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscribe}))

    def topics(self) -> set[str]:
        with self._lock:
            return {c["topic"] for c in self.channels.values()}

    def on(self, topic: str) -> list[tuple[int, dict]]:
        with self._lock:
            return [(t, p) for top, t, p in self.messages if top == topic]

    def wait(self, predicate, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            time.sleep(0.02)
        return predicate()

    def close(self) -> None:
        self.ws.close()
        self._thread.join(timeout=2.0)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("live") / "demo.mcap"
    assert execute_inproc(scn.with_overrides(scenarios.demo(), duration=2.0), path).recording_complete
    return path


def test_a_replayed_recording_is_served_scene_by_scene(recording, tmp_path):
    exported = foxglove.export(recording, tmp_path / "demo.foxglove.mcap")
    recs = list(reader.records(recording))
    run = recorded_run(recs)
    with session.router() as where, LiveView(where, run, port=0) as view:
        viewer = Viewer(view.url)
        try:
            assert viewer.wait(lambda: {t for t, _ in FIXED_TOPICS} <= viewer.topics())
            assert viewer.server_info is not None and viewer.server_info["name"] == f"beaconswarm {run}"
            # subscribed (the server answers a subscription at once; give it a moment)
            time.sleep(0.3)
            with session.client(where) as zs:
                Player(zs, select(recs), run, max_speed=True).run()
            expected = exported["scenes"]
            # the last tick's scene waits for a later message: every scene but possibly that one
            assert viewer.wait(lambda: len(viewer.on(foxglove.SCENE)) >= expected - 1)
            time.sleep(0.2)
            scenes = viewer.on(foxglove.SCENE)
            assert expected - 1 <= len(scenes) <= expected
            clocks = len({r.sim_ns for r in recs})  # the player's replay/clock, one per simulated time
            assert view.heard == len(recs) + clocks and view.malformed == 0
            check = jsonschema.Draft7Validator(json.loads(foxglove.schema_text("foxglove.SceneUpdate")))
            for log_time, payload in scenes:
                assert not list(check.iter_errors(payload))
                assert log_time >= foxglove.EPOCH_NS
            times = [t for t, _ in scenes]
            assert times == sorted(times) and len(set(times)) == len(times)
            robots = {e["id"] for _, p in scenes for e in p["entities"] if e["id"].startswith("estimate/")}
            assert robots, "no estimate drawn"
            assert any(t.startswith("/poses/") for t in viewer.topics())
        finally:
            viewer.close()


def test_a_live_run_has_the_digest_of_the_same_run_without_it(tmp_path):
    from beaconswarm.launcher import runner

    s = scn.with_overrides(scenarios.demo(), duration=1.0)
    port = session.free_port()
    got: list[Viewer] = []

    def watch() -> None:
        got.append(Viewer(f"ws://127.0.0.1:{port}", timeout=60.0))

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    result = runner.execute(s, tmp_path / "live.mcap", live=port)
    watcher.join(timeout=5.0)
    assert result.recording_complete and not result.problems()
    assert got, "no viewer could connect while the run was live"
    try:
        assert len(got[0].on(foxglove.SCENE)) >= 1
    finally:
        got[0].close()
    inproc = execute_inproc(s, tmp_path / "inproc.mcap")
    assert digest(tmp_path / "live.mcap") == digest(inproc.path)
