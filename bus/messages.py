"""Message types of a run: one msgspec Struct per key kind (see :mod:`bus.keys`).

Every message carries ``sim_ns``, the simulated time in nanoseconds (the recorder's MCAP
``log_time``). Fields that differ between identical runs (``pid``) use the names of
:data:`bus.codec.VOLATILE_FIELDS` so the recording digest leaves them out.

The lockstep protocol these messages carry (see :mod:`bus.lockstep` and :mod:`agents.world.clock`):

- world, tick k: ``join/<agent>`` for agents joining at k (the tick is announced only once they
  said ``hello``), ``links/<agent>``, ``sense/<agent>``, ``truths``, then ``Tick(k)`` on
  ``clock`` naming the agents expected to handle the tick;
- expected agent, tick k: waits for its wake-up (its sense reading if it has sensors, else its
  ``links`` row) and, if a row comes, for every radio message the row names; decides each one
  with the channel model (``channel/<agent>``), steps its behaviour and replies ``Done(k)``
  with its actuation, what it sent, when it wants to be woken, the agents it spawns, whether it
  leaves and its estimate of itself; an agent not expected skips the tick;
- a leaving agent gets ``leave/<agent>`` and exits; the last tick has ``final = True``: after
  every final ``Done`` the world publishes ``control/end``, agents publish ``stats/<agent>``
  and exit; the launcher publishes its stats and ``control/stop``.

Radio bodies are open: a behaviour declares the bodies it sends (:func:`register_body`), and
``Radio.body`` is decoded against every registered body (:func:`decode_body`).
"""

from __future__ import annotations

import functools
from typing import Any, Literal

import msgspec

from beaconswarm.bus import keys
from beaconswarm.bus.channel import Link
from beaconswarm.bus.tls import Identity

ProcessKind = Literal["world", "beacon", "robot", "launcher", "recorder"]


class Hello(msgspec.Struct, frozen=True):
    """``hello/<process>``: published once by every process when its subscribers are up."""

    sim_ns: int
    id: str
    kind: ProcessKind
    pid: int
    #: The agent's behaviour (its scenario ``behaviour.kind``); empty for other processes.
    behaviour: str = ""


class Tick(msgspec.Struct, frozen=True):
    """``clock``: the world announces tick ``tick``; sense and links for it are already out.

    ``expected`` lists the agents that handle this tick and answer ``Done`` (sorted): every
    agent woken each tick (robots), and another only when it has something to do (messages to
    decide, a delayed message or its own timer falling due, its first tick, the last tick); the
    others skip it. ``rows`` lists the agents sent a ``links`` row. ``final`` marks the last
    tick of the run (every agent is expected; they stop after it).
    """

    sim_ns: int
    tick: int
    expected: list[str]
    rows: list[str] = []
    final: bool = False


class Bearing(msgspec.Struct, frozen=True, array_like=True):
    """One bearing reading: ``[beacon id, angle in rad]`` (robot frame, counter-clockwise)."""

    beacon: str
    angle: float


class Sense(msgspec.Struct, frozen=True):
    """``sense/<agent>``: the world's sensor readings for one agent at one tick.

    Filled by the sensor models the agent's behaviour needs (:mod:`agents.world.sensors`):
    ``odometry`` ``(v, omega)`` (m/s, rad/s) with noise (a quadrotor's ``(phi, theta, r)``); ``bearings``, with noise, to the
    beacons in sensor range and field of view, sorted by beacon id; ``pose`` the true pose
    ``[x, y, theta]`` (a perfect positioning sensor); ``readings`` whatever a plug-in sensor
    model reports, by its name. For an agent with sensors the reading is its wake-up for the
    tick: ``row`` tells whether a ``links`` row comes with it, ``final`` marks the last tick.
    """

    sim_ns: int
    tick: int
    agent: str
    odometry: tuple[float, ...] | None = None
    bearings: list[Bearing] = []
    pose: tuple[float, float, float] | None = None
    readings: dict[str, Any] = {}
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
    """``truth/<agent>``: ground-truth pose ``[x, y, theta]`` (m, m, rad) of one agent.

    The world publishes :class:`Truths` (one message a tick); recordings made before that hold
    one of these per agent and tick (every tick for a moving body, at its first tick for a
    static one), and the readers take both.
    """

    sim_ns: int
    tick: int
    id: str
    pose: tuple[float, float, float]


class Truths(msgspec.Struct, frozen=True):
    """``truths``: the ground-truth poses ``[x, y, theta]`` of a tick, agent id -> pose: every
    moving body, and each static one at its first tick (or when a fault moved it).

    One message a tick instead of one per agent (a message costs ~0.25 ms of CPU end to end on
    2 cores: publisher, router, recorder). :meth:`each` gives them as :class:`Truth`, which is
    what the readers take (and what recordings made before held on ``truth/<agent>``).
    """

    sim_ns: int
    tick: int
    poses: dict[str, tuple[float, float, float]]

    def each(self) -> list[Truth]:
        """One :class:`Truth` per agent, in the message's (id) order."""
        return [Truth(sim_ns=self.sim_ns, tick=self.tick, id=agent, pose=pose) for agent, pose in self.poses.items()]


class Spawn(msgspec.Struct, frozen=True):
    """A new agent requested in a ``Done``: ``id`` (``<parent>.<n>``, n counting from 1),
    ``kind`` (``"beacon"`` or ``"robot"``), ``spec`` its scenario table (as in ``[[beacons]]``
    / ``[[robots]]``, without ``id``); ``here``: its true position is the parent's true
    position (a robot dropping a beacon), not the one in ``spec``."""

    id: str
    kind: Literal["beacon", "robot"]
    spec: dict[str, Any]
    here: bool = False


class Done(msgspec.Struct, frozen=True):
    """``done/<agent>``: the agent finished tick ``tick``.

    ``actuation`` is what its body model executes until the next tick (wheel speeds
    ``[w_right, w_left]`` in rad/s for a unicycle, a velocity ``[vx, vy]`` in m/s for a
    holonomic point; ``None``: stand still); ``sent`` lists this tick's transmissions as
    ``[seq, dst]``; ``wake`` is the next tick at which it wants to be woken — its own timer or a
    delayed message falling due (``None``: neither); ``spawn`` the agents it starts, joining at
    the next tick; ``leave`` that it is finished (it leaves after this tick); ``state`` its
    estimate of itself at this tick (:class:`State`), if its behaviour gave one; ``bits`` the
    size of each transmission of ``sent`` (:func:`bus.channel.message_bits`), only when the
    scenario's radio queues or meters them (absent from the message otherwise).

    The state rides here rather than on ``state/<agent>`` (recordings made before hold it there;
    the readers take both, :func:`carried_state`): one message out per agent and tick, where a
    message costs ~0.25 ms of CPU end to end on 2 cores.
    """

    sim_ns: int
    tick: int
    agent: str
    actuation: tuple[float, ...] | None = None
    sent: list[tuple[int, str]] = []
    wake: int | None = None
    spawn: list[Spawn] = []
    leave: bool = False
    idle: bool = False
    state: State | None = None
    bits: list[int] | msgspec.UnsetType = msgspec.UNSET


class Join(msgspec.Struct, frozen=True):
    """``join/<agent>``: an agent joins the run at tick ``tick`` (the world; the launcher starts
    its process on it). ``parent`` spawned it; ``spec`` is its scenario table (with ``id``),
    ``pose`` its true pose ``[x, y, theta]`` at the join."""

    sim_ns: int
    tick: int
    id: str
    kind: Literal["beacon", "robot"]
    behaviour: str
    parent: str
    spec: dict[str, Any]
    pose: tuple[float, float, float]


class Leave(msgspec.Struct, frozen=True):
    """``leave/<agent>``: the agent has left after tick ``tick`` (``reason``: ``"done"``, it said
    so; the agent process exits on it)."""

    sim_ns: int
    tick: int
    id: str
    reason: str = "done"


class State(msgspec.Struct, frozen=True):
    """An agent's estimate of itself, in its ``Done`` (on ``state/<agent>`` in older recordings).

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


def carried_state(message: Any) -> State | None:
    """The agent's estimate ``message`` carries: a :class:`State` itself, or a :class:`Done`'s."""
    if isinstance(message, State):
        return message
    if isinstance(message, Done):
        return message.state
    return None


class Event(msgspec.Struct, frozen=True):
    """``event/<agent>``: one thing an agent's behaviour did, with the inputs it did it from.

    ``kind`` names the event (a behaviour's own vocabulary, e.g. ``"design"``, ``"placed"``);
    ``data`` is plain JSON, so a recording can be checked offline without the behaviour's code
    (floats round-trip exactly through msgspec's JSON).
    """

    sim_ns: int
    tick: int
    agent: str
    kind: str
    data: dict[str, Any] = {}


class PositionRequest(msgspec.Struct, frozen=True, tag="position_request"):
    """Radio body: "beacons ``wanted`` that hear me, tell me where you are" (sorted ids)."""

    wanted: list[str]


class PositionReply(msgspec.Struct, frozen=True, tag="position_reply"):
    """Radio body: a beacon's position belief ``[x, y]`` and its isotropic variance (m^2)."""

    position: tuple[float, float]
    variance: float


_BODIES: dict[str, type[msgspec.Struct]] = {}


def register_body(body: type[msgspec.Struct]) -> type[msgspec.Struct]:
    """Make ``body`` (a Struct with a ``tag``) a radio body every agent can decode; returns it.

    Raises ``ValueError`` if another body already has the tag.
    """
    tag = body.__struct_config__.tag
    if not isinstance(tag, str) or body.__struct_config__.tag_field != "type":
        raise ValueError(f"radio body {body.__name__} needs a string tag (msgspec.Struct, tag=...)")
    known = _BODIES.get(tag)
    if known is not None and known is not body:
        if (known.__module__, known.__qualname__) != (body.__module__, body.__qualname__):
            raise ValueError(f"radio body tag {tag!r} of {body.__qualname__} is taken by {known.__qualname__}")
    _BODIES[tag] = body
    body_decoder.cache_clear()
    return body


def body_types() -> tuple[type[msgspec.Struct], ...]:
    """Every registered radio body, by tag."""
    return tuple(_BODIES[tag] for tag in sorted(_BODIES))


@functools.cache
def body_decoder() -> msgspec.json.Decoder:
    """The decoder of every registered radio body (rebuilt when a body is registered)."""
    bodies = body_types()
    union: Any = bodies[0] if len(bodies) == 1 else functools.reduce(lambda a, b: a | b, bodies)
    return msgspec.json.Decoder(union)


def decode_body(raw: msgspec.Raw | bytes) -> msgspec.Struct:
    """The registered body in ``raw``; raises ``msgspec.DecodeError`` / ``ValidationError``."""
    return body_decoder().decode(raw)


register_body(PositionRequest)
register_body(PositionReply)


class Radio(msgspec.Struct, frozen=True):
    """``radio/<src>`` (broadcast) or ``radio/<src>/<dst>``: one transmission, sent at tick
    ``tick`` with the sender's ``seq`` (one counter per sender).

    ``dst`` is ``"*"`` (broadcast) or one agent id. Zenoh carries it reliably to the addressees;
    whether each receives it is the channel model's decision, taken at the receiver. ``body``
    is any registered radio body (a Struct when sent; raw JSON when received, until
    :func:`decode_body`).
    """

    sim_ns: int
    src: str
    seq: int
    tick: int
    dst: str
    body: msgspec.Raw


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
    ``energy`` (the world's, with ``[radio.energy]``): each agent's radio ledger, ``tx`` and
    ``rx`` (J), ``bits_tx``, ``bits_rx``, ``depleted`` (the tick it ran out at, or None).
    """

    sim_ns: int
    process: str
    published: dict[str, int]
    malformed: int = 0
    energy: dict[str, dict[str, float | int | None]] | msgspec.UnsetType = msgspec.UNSET


class Control(msgspec.Struct, frozen=True):
    """``control/<verb>``: launcher and supervision events.

    Verbs: ``stop`` (the recorder finishes), ``crashed`` (a process's liveliness token vanished
    before it finished; ``process`` names it, ``detail`` says how), ``stalled`` (the world gave
    up waiting for an agent's ``done`` or ``hello``), ``refused`` (the world refused an agent's
    spawn request; ``detail`` says why), ``end`` (the world has taken every agent's final
    ``done``: agents may leave).
    """

    sim_ns: int
    verb: str
    process: str = ""
    detail: str = ""


class ReplayClock(msgspec.Struct, frozen=True):
    """``replay/clock``: the simulated time a ``swarm replay`` has reached (before its messages)."""

    sim_ns: int


# ---------------------------------------------------------------- the mesh of hosts (no run's keys)


class Capacity(msgspec.Struct, frozen=True):
    """A worker's answer on ``swarm-hosts/<host>/capacity``: what it offers a run."""

    host: str
    address: str  # where the other hosts reach this one (its run routers listen there)
    cores: int
    memory_bytes: int
    pid: int


class Credentials(msgspec.Struct, frozen=True):
    """A user and password of a run's dictionary (empty: the run has no access control)."""

    user: str = ""
    password: str = ""


class AssignRouter(msgspec.Struct, frozen=True):
    """``swarm-hosts/<host>/assign``: run ``run``'s router for this host, linked to the router
    at ``launcher`` (the launcher's, or another host's: the run's topology) and ``also``, as
    ``router`` (``credentials``), enforcing ``access`` (:meth:`bus.access.Access.router_settings`;
    None: none), and the run's scenario (canonical TOML, validated again where it lands: never a
    pickle over the network)."""

    run: str
    router: str
    launcher: str
    credentials: Credentials
    scenario: str
    access: dict[str, Any] | None = None
    also: list[str] = []
    tls: Identity | None = None  # the router's certificate: its links to the others are mutual TLS


class StartAgents(msgspec.Struct, frozen=True):
    """``swarm-hosts/<host>/start``: start these agents of ``run`` on this host, each with its
    credentials, connected to the router :class:`AssignRouter` started here."""

    run: str
    agents: dict[str, Credentials]


class Release(msgspec.Struct, frozen=True):
    """``swarm-hosts/<host>/release``: stop every process of ``run`` on this host."""

    run: str


class HostReply(msgspec.Struct, frozen=True):
    """A worker's reply to ``assign``, ``start`` and ``release``: ``ok``, else ``error`` says why;
    ``router`` is the endpoint the other routers link to the run's router here at (after ``assign``)."""

    ok: bool
    error: str = ""
    router: str = ""


_BY_KIND: dict[str, type[msgspec.Struct]] = {
    keys.HELLO: Hello,
    keys.CLOCK: Tick,
    keys.SENSE: Sense,
    keys.LINKS: Links,
    keys.TRUTH: Truth,
    keys.TRUTHS: Truths,
    keys.DONE: Done,
    keys.STATE: State,
    keys.RADIO: Radio,
    keys.CHANNEL: ChannelReport,
    keys.STATS: Stats,
    keys.CONTROL: Control,
    keys.JOIN: Join,
    keys.LEAVE: Leave,
    keys.EVENT: Event,
    keys.REPLAY: ReplayClock,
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

