"""Message types of a run: one msgspec Struct per key kind (see :mod:`bus.keys`).

Every message carries ``sim_ns``, the simulated time in nanoseconds (the recorder's MCAP
``log_time``). Fields that differ between identical runs (``pid``) use the names of
:data:`bus.codec.VOLATILE_FIELDS` so the recording digest leaves them out.

The lockstep protocol these messages carry (see :mod:`bus.lockstep`):

- world, tick k: ``sense/<agent>``, ``links/<agent>``, ``truth/<robot>``, then ``Tick(k)`` on
  ``clock`` with every sender's radio high-water mark (highest seq reported in ``done``) and
  the agents expected to handle the tick;
- expected agent, tick k: waits for its sense + the tick + its links row (if listed) and for
  every radio message the row names; decides each one with the channel model
  (``channel/<agent>``), works, publishes ``state/<agent>`` and replies ``Done(k)`` with its
  commands and what it sent; an agent not expected skips the tick (see :mod:`bus.lockstep`);
- the last tick has ``final = True``: agents publish ``stats/<agent>`` and exit; the world
  publishes its own stats; the launcher publishes its stats and ``control/stop``.
"""

from __future__ import annotations

from typing import Literal

import msgspec

from bus import keys
from bus.channel import Link

ProcessKind = Literal["world", "beacon", "robot", "launcher", "recorder"]


class Hello(msgspec.Struct, frozen=True):
    """``hello/<process>``: published once by every process when its subscribers are up."""

    sim_ns: int
    id: str
    kind: ProcessKind
    pid: int


class Tick(msgspec.Struct, frozen=True):
    """``clock``: the world announces tick ``tick``; sense and links for it are already out.

    ``high_water`` maps every sender that has transmitted on the radio to its highest seq
    (as reported in its ``Done`` of the previous tick): before handling this tick an agent
    (informational: what each agent must wait for is in its ``links`` row). ``expected`` lists
    the agents that handle this tick and answer ``Done`` (sorted): every robot, and a beacon
    only when it has something to do (messages to decide, a delayed message falling due, the
    first and last tick); the others skip it. ``rows`` lists the agents sent a ``links`` row.
    ``final`` marks the last tick of the run (every agent is expected; they stop after it).
    """

    sim_ns: int
    tick: int
    high_water: dict[str, int]
    expected: list[str]
    rows: list[str] = []
    final: bool = False


class Bearing(msgspec.Struct, frozen=True, array_like=True):
    """One bearing reading: ``[beacon id, angle in rad]`` (robot frame, counter-clockwise)."""

    beacon: str
    angle: float


class Sense(msgspec.Struct, frozen=True):
    """``sense/<agent>``: the world's sensor readings for one agent at one tick.

    Robots get odometry ``(v, omega)`` (m/s, rad/s) with noise and bearings, with noise, to
    the beacons in sensor range and field of view, sorted by beacon id. Beacons get no readings.
    The reading is the robot's wake-up for the tick: ``row`` tells whether a ``links`` row comes
    with it, ``final`` marks the last tick.
    """

    sim_ns: int
    tick: int
    agent: str
    odometry: tuple[float, float] | None = None
    bearings: list[Bearing] = []
    row: bool = False
    final: bool = False


class Links(msgspec.Struct, frozen=True):
    """``links/<agent>``: what the receiver must decide at this tick, and over which links.

    ``messages`` are the transmissions ``[src, seq]`` addressed to it (or broadcast) in the
    previous tick, in canonical order; ``links`` its row of the link table for their senders,
    sender id -> :class:`bus.channel.Link` — a sender not listed is out of range. A robot
    gets one when it has messages to decide (the tick's ``rows`` say so). A beacon does not
    follow the clock at all: its row is its wake-up, sent whenever the tick expects it (then
    possibly with no messages); ``final`` marks the last tick.
    """

    sim_ns: int
    tick: int
    agent: str
    messages: list[tuple[str, int]]
    links: dict[str, Link]
    final: bool = False


class Truth(msgspec.Struct, frozen=True):
    """``truth/<robot>``: ground-truth pose ``[x, y, theta]`` (m, m, rad) of one robot."""

    sim_ns: int
    tick: int
    id: str
    pose: tuple[float, float, float]


class Done(msgspec.Struct, frozen=True):
    """``done/<agent>``: the agent finished tick ``tick``.

    ``command`` is a robot's wheel speeds ``[w_right, w_left]`` (rad/s) for the next tick
    (``None`` for a beacon); ``high_water`` is the highest radio seq it has sent (-1: none);
    ``sent`` lists this tick's transmissions as ``[seq, dst]``; ``wake`` is the next tick at
    which a delayed message falls due for it (``None``: none held).
    """

    sim_ns: int
    tick: int
    agent: str
    high_water: int
    command: tuple[float, float] | None = None
    sent: list[tuple[int, str]] = []
    wake: int | None = None


class State(msgspec.Struct, frozen=True):
    """``state/<agent>``: an agent's estimate of itself.

    Robot: ``pose = [x, y, theta]`` with a 3x3 ``covariance``; ``updated`` tells whether a
    ToTal fix was fused this tick and ``known_beacons`` how many beacon positions it holds.
    Beacon: ``pose = [x, y]`` (its position belief) with a 2x2 covariance (``variance`` * I).
    """

    sim_ns: int
    tick: int
    id: str
    kind: Literal["beacon", "robot"]
    pose: list[float]
    covariance: list[list[float]]
    updated: bool = False
    known_beacons: int = 0


class PositionRequest(msgspec.Struct, frozen=True, tag="position_request"):
    """Radio body: "beacons ``wanted`` that hear me, tell me where you are" (sorted ids)."""

    wanted: list[str]


class PositionReply(msgspec.Struct, frozen=True, tag="position_reply"):
    """Radio body: a beacon's position belief ``[x, y]`` and its isotropic variance (m^2)."""

    position: tuple[float, float]
    variance: float


RadioBody = PositionRequest | PositionReply


class Radio(msgspec.Struct, frozen=True):
    """``radio/<src>`` (broadcast) or ``radio/<src>/<dst>``: one transmission, sent at tick
    ``tick`` with the sender's ``seq`` (one counter per sender).

    ``dst`` is ``"*"`` (broadcast) or one agent id. Zenoh carries it reliably to the addressees;
    whether each receives it is the channel model's decision, taken at the receiver.
    """

    sim_ns: int
    src: str
    seq: int
    tick: int
    dst: str
    body: RadioBody


class ChannelReport(msgspec.Struct, frozen=True):
    """``channel/<receiver>``: every channel decision receiver took this tick.

    ``delivered``: ``[src, seq, copies, deliver_tick]``; ``dropped``: ``[src, seq, reason]``
    with the reasons of :mod:`bus.channel` (``out_of_range``, ``partition``, ``loss``, ``burst``).
    """

    sim_ns: int
    tick: int
    receiver: str
    delivered: list[tuple[str, int, int, int]] = []
    dropped: list[tuple[str, int, str]] = []


class Stats(msgspec.Struct, frozen=True):
    """``stats/<process>``: what a process published, by full key, sent just before it exits.

    ``malformed`` counts inbound messages it could not decode (counted, logged, dropped).
    """

    sim_ns: int
    process: str
    published: dict[str, int]
    malformed: int = 0


class Control(msgspec.Struct, frozen=True):
    """``control/<verb>``: launcher and supervision events.

    Verbs: ``stop`` (the recorder finishes), ``crashed`` (a process's liveliness token vanished
    before it finished; ``process`` names it, ``detail`` says how), ``stalled`` (the world gave
    up waiting for an agent's ``done``), ``end`` (the world has taken every agent's final
    ``done``: agents may leave).
    """

    sim_ns: int
    verb: str
    process: str = ""
    detail: str = ""


_BY_KIND: dict[str, type[msgspec.Struct]] = {
    keys.HELLO: Hello,
    keys.CLOCK: Tick,
    keys.SENSE: Sense,
    keys.LINKS: Links,
    keys.TRUTH: Truth,
    keys.DONE: Done,
    keys.STATE: State,
    keys.RADIO: Radio,
    keys.CHANNEL: ChannelReport,
    keys.STATS: Stats,
    keys.CONTROL: Control,
}


def message_type(kind: str) -> type[msgspec.Struct]:
    """The Struct carried by keys of ``kind`` (a :mod:`bus.keys` kind, e.g. ``"clock"``).

    Raises ``ValueError`` for a kind that carries no recorded message (``alive``) or is unknown.
    """
    try:
        return _BY_KIND[kind]
    except KeyError:
        raise ValueError(f"key kind {kind!r} carries no message type (known: {sorted(_BY_KIND)})") from None


def kinds() -> list[str]:
    """Every key kind that carries a message."""
    return sorted(_BY_KIND)

