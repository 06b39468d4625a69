"""A Foxglove-ready copy of a recording (``swarm export --foxglove IN OUT``).

The export is a new MCAP file, written with the ``mcap`` package's own writer; the recording it
is made from is only read (its bytes and digest are untouched). It holds:

- every original message unchanged: same topic (the key), payload, sequence and channel schema;
- visual channels, JSON encoded against Foxglove's published JSON schemas (vendored from the npm
  package ``@foxglove/schemas`` 2.1.0 in ``recordings/foxglove_schemas/``, see its PROVENANCE.md):

  ``/scene`` (foxglove.SceneUpdate)
      one per tick (``clock`` message), after every message of that tick: beacons (grey cubes at
      their true positions, an orange sphere at a beacon's own position belief), robots (a green
      arrow at the true pose, a blue arrow at the estimate with its 2-sigma position ellipse from
      the ``state`` covariance), a label per agent, and the radio links the receivers decided at
      that tick (``channel/<receiver>``, from the sender's to the receiver's true position):
      delivered green, dropped (loss, burst, partition) red, out of range faint grey;
  ``/poses/<robot>``, ``/truth/<robot>`` (foxglove.PosesInFrame)
      the robot's estimated / true path so far (its last :data:`MAX_PATH` poses), at each
      ``state`` / ``truth`` message;
  ``/tf`` (foxglove.FrameTransform)
      ``world`` -> ``<robot>`` (the true pose), at each robot ``truth`` message;
  ``/log`` (foxglove.Log)
      control events (``control/*``: crashed, stalled, refused, rejected are warnings or errors,
      the rest info), joins and leaves.

Time: Foxglove shows wall-clock dates, a recording has simulated time. Every message of the
export (copied and visual) has ``log_time = publish_time = EPOCH_NS + sim_ns`` and every Foxglove
``{sec, nsec}`` time is the same instant: simulated time 0 is :data:`EPOCH_NS`,
2023-11-14T22:13:20Z, a fixed date so that two exports of one recording are identical.
"""

from __future__ import annotations

import json
import math
import os
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from beaconswarm.bus.messages import ChannelReport, Control, Done, Hello, Join, Leave, State, Tick, Truth, Truths
from beaconswarm.recordings import reader
from beaconswarm.recordings.writer import MESSAGE_ENCODING, SCHEMA_ENCODING

#: Simulated time 0 in the export: 1 700 000 000 s after the Unix epoch (2023-11-14T22:13:20Z).
EPOCH_NS = 1_700_000_000 * 10**9
#: The fixed frame every visual is drawn in.
WORLD = "world"
#: How many poses a ``/poses`` or ``/truth`` path keeps (the latest ones).
MAX_PATH = 500
#: The Foxglove schemas the export uses, by name (files ``foxglove_schemas/<name>.json``).
SCHEMAS = ("foxglove.SceneUpdate", "foxglove.PosesInFrame", "foxglove.FrameTransform", "foxglove.Log")
SCHEMA_DIR = Path(__file__).with_name("foxglove_schemas")

SCENE = "/scene"
TF = "/tf"
LOG = "/log"

_LOG_LEVELS = {"crashed": 4, "rejected": 4, "stalled": 3, "refused": 3}  # else INFO (2)
_GREEN = {"r": 0.1, "g": 0.75, "b": 0.2, "a": 1.0}
_BLUE = {"r": 0.15, "g": 0.35, "b": 0.95, "a": 1.0}
_RED = {"r": 0.9, "g": 0.1, "b": 0.1, "a": 0.9}
_GREY = {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.25}
_BEACON = {"r": 0.45, "g": 0.45, "b": 0.45, "a": 1.0}
_BELIEF = {"r": 1.0, "g": 0.55, "b": 0.0, "a": 0.8}
_WHITE = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ELLIPSE_POINTS = 36


def schema_text(name: str) -> bytes:
    """The vendored JSON schema ``name`` (e.g. ``"foxglove.Log"``), as the file holds it."""
    return (SCHEMA_DIR / f"{name}.json").read_bytes()


def time_of(sim_ns: int) -> int:
    """The export's log time of simulated time ``sim_ns``."""
    return EPOCH_NS + sim_ns


def stamp(sim_ns: int) -> dict[str, int]:
    """Foxglove ``{sec, nsec}`` of simulated time ``sim_ns``."""
    sec, nsec = divmod(time_of(sim_ns), 10**9)
    return {"sec": sec, "nsec": nsec}


def _quaternion(theta: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def _pose(x: float, y: float, theta: float = 0.0, z: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": _quaternion(theta)}


def _point(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _line(kind: int, points: list[dict[str, float]], color: dict[str, float], thickness: float) -> dict[str, Any]:
    return {"type": kind, "pose": _pose(0.0, 0.0), "thickness": thickness, "scale_invariant": False,
            "points": points, "color": color, "colors": [], "indices": []}


def _entity(sim_ns: int, id_: str, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    entity: dict[str, Any] = {"timestamp": stamp(sim_ns), "frame_id": WORLD, "id": id_,
                              "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": []}
    for name in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        entity[name] = primitives.get(name, [])
    return entity


def _arrow(x: float, y: float, theta: float, color: dict[str, float]) -> dict[str, Any]:
    return {"pose": _pose(x, y, theta, 0.01), "shaft_length": 0.06, "shaft_diameter": 0.012,
            "head_length": 0.03, "head_diameter": 0.03, "color": color}


def _label(x: float, y: float, text: str) -> dict[str, Any]:
    return {"pose": _pose(x, y, 0.0, 0.06), "billboard": True, "font_size": 14.0, "scale_invariant": True,
            "color": _WHITE, "text": text}


def ellipse(x: float, y: float, cov: list[list[float]], sigmas: float = 2.0) -> list[dict[str, float]] | None:
    """Points of the ``sigmas``-sigma ellipse of the 2x2 position covariance ``cov`` (upper-left
    block) around ``(x, y)``; ``None`` if it is not a finite positive semi-definite matrix."""
    try:
        a, b, c = float(cov[0][0]), float(cov[0][1]), float(cov[1][1])
    except (IndexError, TypeError, ValueError):
        return None
    if not _finite(a, b, c) or a < 0 or c < 0:
        return None
    mean, diff = (a + c) / 2, math.hypot((a - c) / 2, b)
    major, minor = mean + diff, mean - diff
    if minor < -1e-12:
        return None
    angle = 0.5 * math.atan2(2 * b, a - c)
    ra, rb = sigmas * math.sqrt(max(major, 0.0)), sigmas * math.sqrt(max(minor, 0.0))
    ca, sa = math.cos(angle), math.sin(angle)
    points = []
    for k in range(_ELLIPSE_POINTS):
        t = 2 * math.pi * k / _ELLIPSE_POINTS
        u, v = ra * math.cos(t), rb * math.sin(t)
        points.append(_point(x + u * ca - v * sa, y + u * sa + v * ca, 0.005))
    return points if all(_finite(p["x"], p["y"]) for p in points) else None


class _World:
    """What the scene shows, updated message by message."""

    def __init__(self) -> None:
        self.kinds: dict[str, str] = {}
        self.truth: dict[str, tuple[float, float, float]] = {}
        self.state: dict[str, State] = {}
        self.left: set[str] = set()
        self.reports: list[ChannelReport] = []
        self.tick: Tick | None = None

    def scene(self, tick: Tick) -> dict[str, Any]:
        t = tick.sim_ns
        links = self._links(t, tick.tick)  # before the leaving agents go: their last links show
        for agent in self.left:
            self.truth.pop(agent, None)
            self.state.pop(agent, None)
        entities = []
        for agent in sorted(set(self.truth) | set(self.state)):
            kind = self.kinds.get(agent) or (self.state[agent].kind if agent in self.state else "robot")
            entities.extend(self._agent(t, agent, kind))
        entities.append(links)
        deletions = [{"timestamp": stamp(t), "type": 0, "id": f"{part}/{agent}"}
                     for agent in sorted(self.left) for part in ("truth", "estimate")]
        self.left.clear()
        return {"deletions": deletions, "entities": entities}

    def _agent(self, t: int, agent: str, kind: str) -> Iterator[dict[str, Any]]:
        true = self.truth.get(agent)
        if true is not None and _finite(*true):
            x, y, theta = true
            if kind == "beacon":
                shape = {"cubes": [{"pose": _pose(x, y, 0.0, 0.015), "size": _point(0.03, 0.03, 0.03), "color": _BEACON}]}
            else:
                shape = {"arrows": [_arrow(x, y, theta, _GREEN)]}
            yield _entity(t, f"truth/{agent}", texts=[_label(x, y, agent)], **shape)
        state = self.state.get(agent)
        if state is None or len(state.pose) < 2 or not _finite(*state.pose):
            return
        x, y = state.pose[0], state.pose[1]
        outline = ellipse(x, y, state.covariance)
        lines = [_line(1, outline, _BLUE if kind == "robot" else _BELIEF, 0.004)] if outline else []
        if kind == "robot" and len(state.pose) >= 3:
            yield _entity(t, f"estimate/{agent}", arrows=[_arrow(x, y, state.pose[2], _BLUE)], lines=lines)
        else:
            sphere = {"pose": _pose(x, y, 0.0, 0.015), "size": _point(0.02, 0.02, 0.02), "color": _BELIEF}
            yield _entity(t, f"estimate/{agent}", spheres=[sphere], lines=lines)

    def _links(self, t: int, tick: int) -> dict[str, Any]:
        groups: dict[str, list[dict[str, float]]] = {"delivered": [], "dropped": [], "out_of_range": []}
        for report in self.reports:
            if report.tick != tick or report.receiver not in self.truth:
                continue
            rx, ry, _ = self.truth[report.receiver]
            pairs = [("delivered", src) for src, *_ in report.delivered]
            pairs += [("out_of_range" if reason == "out_of_range" else "dropped", src) for src, _, reason in report.dropped]
            for group, src in pairs:
                if src in self.truth:
                    sx, sy, _ = self.truth[src]
                    groups[group] += [_point(sx, sy, 0.002), _point(rx, ry, 0.002)]
        self.reports = [r for r in self.reports if r.tick > tick]
        colors = {"delivered": (_GREEN, 0.004), "dropped": (_RED, 0.004), "out_of_range": (_GREY, 0.002)}
        lines = [_line(2, points, *colors[group]) for group, points in groups.items() if points]
        return _entity(t, "links", lines=lines)


#: Where :class:`Visuals` sends each visual message: ``emit(topic, schema, sim_ns, sequence, payload)``.
Emit = Callable[[str, str, int, int, dict[str, Any]], None]


class Visuals:
    """The visual messages of a stream of recorded messages, handed to ``emit``.

    Feed messages in log-time order (:meth:`feed`); a tick's scene is emitted once a later
    message arrives or on :meth:`flush`, after every message of that tick. The export emits into
    an MCAP writer, the live view (:mod:`recordings.live`) into Foxglove's WebSocket server.
    """

    def __init__(self, emit: Emit) -> None:
        self.emit = emit
        self.world = _World()
        self.counts: dict[str, int] = {}
        self.paths: dict[str, deque[dict[str, Any]]] = {}

    def advance(self, sim_ns: int) -> None:
        """Emit the pending tick's scene if ``sim_ns`` is after it (its messages are all in)."""
        if self.world.tick is not None and sim_ns > self.world.tick.sim_ns:
            self.flush()

    def feed(self, sim_ns: int, message: Any) -> None:
        """Update the scene with ``message`` (logged at ``sim_ns``) and emit its own visuals."""
        self.advance(sim_ns)
        _visual(self, self.world, sim_ns, message)

    def flush(self) -> None:
        """Emit the scene of the pending tick."""
        if self.world.tick is not None:
            self.add(SCENE, "foxglove.SceneUpdate", self.world.tick.sim_ns, self.world.scene(self.world.tick))
            self.world.tick = None

    def add(self, topic: str, schema: str, sim_ns: int, payload: dict[str, Any]) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.emit(topic, schema, sim_ns, self.counts[topic], payload)

    def path(self, topic: str, sim_ns: int, x: float, y: float, theta: float) -> None:
        poses = self.paths.setdefault(topic, deque(maxlen=MAX_PATH))
        poses.append(_pose(x, y, theta))
        self.add(topic, "foxglove.PosesInFrame", sim_ns, {"timestamp": stamp(sim_ns), "frame_id": WORLD, "poses": list(poses)})

    def log(self, sim_ns: int, level: int, name: str, text: str) -> None:
        self.add(LOG, "foxglove.Log", sim_ns, {"timestamp": stamp(sim_ns), "level": level, "message": text,
                                               "name": name, "file": "", "line": 0})


def encode(payload: dict[str, Any]) -> bytes:
    """A visual message's JSON bytes (compact; NaN and infinity are refused)."""
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()


def export(src: Path, dst: Path) -> dict[str, Any]:
    """Write the Foxglove-ready copy of recording ``src`` to ``dst`` (see the module docstring).

    ``dst`` is written to a temporary file next to it and renamed when complete; an existing
    ``dst`` is replaced. Raises :class:`~recordings.errors.RecordingError` (a ``ValueError``) for
    a ``src`` that is not an intact recording, ``ValueError`` if ``dst`` is ``src``. Returns
    counts: ``copied`` messages, ``scenes``, messages by visual ``topics``.
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.exists() and os.path.samefile(src, dst):
        raise ValueError(f"{dst}: the export would overwrite the recording it is made from")
    with reader.open_recording(src) as seeking:
        summary = seeking.get_summary()
    assert summary is not None  # open_recording refuses a file without one
    meta, attached = reader.metadata(src), reader.attachments(src)
    partial = dst.with_name(f".{dst.name}.partial")
    try:
        with open(partial, "wb") as stream:
            copied = _write(src, stream, summary, meta, attached)
        os.replace(partial, dst)
    finally:
        if partial.exists():
            partial.unlink()
    return {"source": str(src), "output": str(dst), "epoch_ns": EPOCH_NS, **copied}


def _write(src: Path, stream: Any, summary: Any, meta: dict[str, dict[str, str]], attached: dict[str, bytes]) -> dict[str, Any]:
    writer = Writer(stream, compression=CompressionType.ZSTD, enable_data_crcs=True)
    writer.start(profile="", library="beaconswarm export --foxglove")
    visual_schemas = {name: writer.register_schema(name, SCHEMA_ENCODING, schema_text(name)) for name in SCHEMAS}
    visual_channels: dict[str, int] = {}

    def emit(topic: str, schema: str, sim_ns: int, sequence: int, payload: dict[str, Any]) -> None:
        channel = visual_channels.get(topic)
        if channel is None:
            channel = visual_channels[topic] = writer.register_channel(topic, MESSAGE_ENCODING, visual_schemas[schema])
        writer.add_message(channel, time_of(sim_ns), encode(payload), time_of(sim_ns), sequence)

    out = Visuals(emit)
    schema_ids: dict[int, int] = {}
    topics: dict[str, int] = {}
    for channel in sorted(summary.channels.values(), key=lambda c: c.id):
        schema = summary.schemas.get(channel.schema_id)
        if schema is not None and schema.id not in schema_ids:
            schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
        topics[channel.topic] = writer.register_channel(
            channel.topic, channel.message_encoding, schema_ids.get(channel.schema_id, 0), dict(channel.metadata))
    copied = last = 0
    for record in reader.records(src):
        out.advance(record.sim_ns)  # the scene of a finished tick comes before the next tick's messages
        channel = topics.get(record.key)
        if channel is None:  # the summary lists every channel (the reader checks); defensive
            channel = topics[record.key] = writer.register_channel(record.key, MESSAGE_ENCODING, 0)
        writer.add_message(channel, time_of(record.sim_ns), record.data, time_of(record.sim_ns), record.sequence)
        copied += 1
        last = max(last, record.sim_ns)
        try:
            message = reader.decode(record.key, record.data)
        except (ValueError, TypeError):
            continue
        out.feed(record.sim_ns, message)
    out.flush()
    for name, data in meta.items():
        writer.add_metadata(name, data)
    for name, data in attached.items():
        media = "application/toml" if name.endswith(".toml") else "application/octet-stream"
        writer.add_attachment(create_time=EPOCH_NS, log_time=EPOCH_NS, name=name, media_type=media, data=data)
    writer.finish()
    return {"copied": copied, "scenes": out.counts.get(SCENE, 0), "topics": dict(sorted(out.counts.items())),
            "duration_ns": last}


def _visual(out: Visuals, world: _World, sim_ns: int, message: Any) -> None:
    """Update the scene with ``message`` and write its own visual messages."""
    if isinstance(message, Tick):
        out.flush()  # a tick at the same simulated time as the one before
        world.tick = message
    elif isinstance(message, Hello):
        if message.kind in ("beacon", "robot"):
            world.kinds[message.id] = message.kind
    elif isinstance(message, Truths):
        for truth in message.each():
            _visual(out, world, sim_ns, truth)
    elif isinstance(message, Truth):
        if not _finite(*message.pose):
            return
        world.truth[message.id] = message.pose
        world.left.discard(message.id)
        if world.kinds.get(message.id) == "robot":
            x, y, theta = message.pose
            out.path(f"/truth/{message.id}", sim_ns, x, y, theta)
            out.add(TF, "foxglove.FrameTransform", sim_ns, {
                "timestamp": stamp(sim_ns), "parent_frame_id": WORLD, "child_frame_id": message.id,
                "translation": _point(x, y), "rotation": _quaternion(theta)})
    elif isinstance(message, Done):
        if message.state is not None:
            _visual(out, world, sim_ns, message.state)
    elif isinstance(message, State):
        world.kinds.setdefault(message.id, message.kind)
        world.state[message.id] = message
        if message.kind == "robot" and len(message.pose) >= 3 and _finite(*message.pose[:3]):
            out.path(f"/poses/{message.id}", sim_ns, *message.pose[:3])
    elif isinstance(message, ChannelReport):
        world.reports.append(message)
    elif isinstance(message, Join):
        world.kinds[message.id] = message.kind
        if _finite(*message.pose):
            world.truth.setdefault(message.id, message.pose)
        out.log(sim_ns, 2, message.parent or "world",
                f"{message.id} joins at tick {message.tick}: {message.kind} ({message.behaviour or 'no behaviour'})"
                f"{', spawned by ' + message.parent if message.parent else ''}")
    elif isinstance(message, Leave):
        world.left.add(message.id)  # gone from the scene of this tick on (see _World.scene)
        out.log(sim_ns, 2, message.id, f"{message.id} leaves after tick {message.tick} ({message.reason})")
    elif isinstance(message, Control):
        text = f"control/{message.verb}" + (f" {message.process}" if message.process else "") + \
               (f": {message.detail}" if message.detail else "")
        out.log(sim_ns, _LOG_LEVELS.get(message.verb, 2), message.process or "world", text)

