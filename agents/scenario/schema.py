"""The scenario schema: what a scenario holds and its defaults (the Structs below).

This module is the ONE place that knows what a scenario holds, what its defaults are and how
large each part may be (the ``MAX_*`` / ``MIN_*`` bounds below, with why).
Loading and validation are :mod:`agents.scenario.load`, the canonical encoding
:mod:`agents.scenario.canonical`. A scenario file looks like::

    name = "demo"                 # run name; a valid key chunk (bus.keys.check_name), <= 64 chars
    seed = 7                      # run seed (0 .. 2^63 - 1)
    dt = 0.1                      # tick length, s (1e-6 .. 1e9)
    duration = 15.0               # simulated seconds (> 0, <= 1e9); n_ticks = ceil(duration / dt) <= 10^7
    mission = [[0, 0], [1, 0], [1, 1], [0, 1]]    # simple polygon, 3 .. 10 000 vertices, m

    [[beacons]]
    id = "b1"
    position = [0.65, 0.76]       # m, inside the mission polygon
    variance = 0.0001             # isotropic position variance, m^2 (>= 0)
    [[beacons]]                   # >= 3 beacons when a robot localizes
    id = "b2"
    position = [0.65, 0.24]
    [[beacons]]
    id = "b3"
    position = [0.2, 0.5]

    [[robots]]
    id = "r1"
    pose = [0.0, 0.0, 0.0]        # x, y (m), theta (rad); inside the mission polygon
    speed_noise = 0.01            # odometry variance of measured v, (m/s)^2
    behaviour = {kind = "path_follower"}   # a registered behaviour (agents.behaviours); the default
    body = "unicycle"             # "unicycle" | "holonomic"; default: the behaviour's
    [robots.path]
    kind = "thesis"               # the thesis's typical trajectory (Sec. 6.1.1)

    [[robots]]
    id = "r2"
    pose = [0.9, 0.9, 3.14]
    [robots.path]
    kind = "waypoints"
    points = [[0.2, 0.8], [0.5, 0.2]]
    speed = 0.5

    [sensors]
    bearing_var = 0.001           # rad^2
    range = inf                   # m
    fov = 6.283185307179586       # rad, in (0, 2 pi]

    [radio]
    range = 0.8                   # m
    latency = 0                   # extra ticks (0: delivered at the next tick)
    duplicate = 0.0               # probability that a delivered message arrives twice
    [radio.loss]
    model = "gilbert_elliott"     # "none" | "bernoulli" (p) | "gilbert_elliott"
    p_gb = 0.05                   # P(good -> bad) per tick
    p_bg = 0.5                    # P(bad -> good) per tick
    loss_good = 0.0
    loss_bad = 1.0
    [[radio.partitions]]          # links between groups are cut while start <= t < end (s)
    start = 5.0
    end = 8.0
    groups = [["r1", "b1"], ["r2"]]   # agents in no group form one more, implicit group

    [localization]
    trigger = 0.02                # m: update when sqrt(P_xx + P_yy) exceeds it
    method = "best"               # "best" | "fused" | "lsq" (agents.localization.fusion)
    integrity = true              # check a fix from >= 4 beacons for contradicting bearings first

Facts derived from a scenario: :func:`n_ticks`, :func:`tick_time_ns`, :func:`agent_ids`,
:func:`describe` (string metadata for the recording), :func:`loss_model`, :func:`mission_contains`.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

import msgspec
import numpy as np

from beaconswarm.agents.coverage import params as cover
from beaconswarm.agents.deployment import params as deploy
from beaconswarm.agents.localization import params as thesis
from beaconswarm.agents import polygon
from beaconswarm.bus import radio as radio_model
__all__ = ["TAU", "MAX_ID_LENGTH", "MAX_NAME_LENGTH", "MAX_AGENTS", "MAX_INT", "MAX_SEED", "MIN_DT", "MAX_DURATION", "MAX_TICKS", "MAX_TIME_NS", "MAX_VERTICES", "MAX_OBSTACLES", "MAX_LINK_OVERRIDES", "MAX_COORDINATE", "MAX_WAYPOINTS", "MAX_POINT_TESTS", "MAX_FILE_BYTES", "MAX_NESTING", "MAX_KEY_PARTS", "MAX_PATH_LENGTH", "MAX_GRID_CELLS", "MAX_DENSITY_FILE_BYTES", "MAX_PER_SIDE", "Probability", "Variance", "Positive", "NonNegative", "Count", "Point", "Id", "Vertices", "RESERVED_IDS", "ThesisPath", "WaypointPath", "RobotPath", "Beacon", "Robot", "Sensors", "NoLoss", "Bernoulli", "GilbertElliott", "Loss", "Partition", "Decibel", "Bits", "JoulesPerBit", "Propagation", "DEFAULT_QUEUE", "Capacity", "Jitter", "Collisions", "Energy", "LinkOverride", "Radio", "Localization", "Deployer", "Deployment", "deployment_separation", "deployment_self_range", "Bump", "UniformDensity", "BumpsDensity", "GridDensity", "DensitySpec", "StaticSensors", "Coverage", "COVERAGE_STRATEGIES", "MAX_FAULTS", "MAX_HANG_S", "MAX_SLOW_MS", "KillFault", "RestartFault", "HangFault", "RaiseFault", "DisplaceFault", "KidnapFault", "BlindFault", "SlipFault", "JamFault", "CorruptFault", "SlowFault", "Fault", "FAULT_KINDS", "Scenario", "ends_when_quiet", "n_ticks", "tick_time_ns", "agent_ids", "describe", "loss_model", "mission_contains"]

TAU = 2.0 * math.pi

# --------------------------------------------------------------------------- bounds
# Every limit a scenario is held to, in this one place (README "Scenario bounds" has the table).
# A scenario past one is refused by the loader before any process starts (agents.scenario.load),
# naming the file and the key: nothing below is a silent clamp.

#: Characters in an agent id (beacons, robots, deployers, partition members, spawned agents). An id
#: is one key chunk of every key the agent publishes on (``swarm/<run>/radio/<src>/<dst>`` holds
#: two), of its process title and of its log file name; Zenoh panics on very long chunks.
MAX_ID_LENGTH = 64
#: Characters in the scenario name: it makes the run id ``<name>-s<seed>`` (a key chunk) and the
#: default recording ``out/<name>-seed<seed>.mcap`` (a file name is at most 255 bytes).
MAX_NAME_LENGTH = 64
#: Agents in one run (beacons + robots, and a ``[deployment]`` budget's beacons on top). The
#: runtime targets 1000 agents per run (one process each); 4x that leaves room and still fits
#: one machine's process and socket limits. Counted on the parsed TOML, before any per-agent work.
MAX_AGENTS = 4096
#: Largest integer anywhere: TOML integers are signed 64-bit (the canonical TOML must stay TOML),
#: and numpy / msgpack hold nothing wider.
MAX_INT = 2**63 - 1
#: Largest run seed: the same int64 range (numpy's SeedSequence would take more, TOML would not).
MAX_SEED = MAX_INT
#: Shortest tick, s. Simulated time is integer ns (MCAP log_time), so a tick of 1 us is 1000 ns:
#: tick times stay distinct and exact to 0.1 %, where dt = 1e-12 would make every tick time 0.
MIN_DT = 1e-6
#: Longest run (and tick), simulated s: about 31.7 years. The last tick's time is below
#: 2 x duration (dt <= duration), so 2e18 ns, well inside the int64 ns that log_time is held in
#: (2^63 ns = 292 years); 1e300 s, or dt = 1e10 s, would overflow it.
MAX_DURATION = 1e9
#: Ticks in a run, ceil(duration / dt): 10^7 ticks of 0.1 s are 11.6 simulated days, which takes
#: days of wall time at the real-time factors measured; past that a run cannot end in practice.
MAX_TICKS = 10**7
#: Largest simulated time, ns: MCAP log_time is uint64; kept within int64 for signed readers.
MAX_TIME_NS = 2**63 - 1
#: Vertices of all polygons together (the mission and the ``[coverage]`` obstacles). The
#: simplicity check is O(K log K) (agents.polygon), but membership tests and the coverage world
#: are O(K) per point and tick: 10 000 vertices is any real site plan.
MAX_VERTICES = 10_000
#: ``[coverage]`` obstacles: each is a membership test per point and a set of edges per move.
MAX_OBSTACLES = 256
#: ``[[radio.links]]`` tables: each is matched against every in-range link of every tick.
MAX_LINK_OVERRIDES = 1024
#: Largest |coordinate| of a mission or obstacle vertex, m (1000 km): every position is inside
#: the mission, so this bounds them all, and keeps areas, grids and cross products finite.
MAX_COORDINATE = 1e6
#: Waypoints in one robot's path.
MAX_WAYPOINTS = 10_000
#: Positions the loader tests for being inside the mission (agents, waypoints, obstacle vertices)
#: times the vertices tested against: each pair costs ~0.1 us of numpy, so 10^7 pairs keep the
#: check under ~2 s (a 10 000-vertex mission admits 1000 positions; a square, any number).
MAX_POINT_TESTS = 10**7
#: Bytes of scenario TOML, also of its canonical form (every default written out), which a
#: recording attaches and reloads: MAX_AGENTS robots with 64-character ids and every default
#: written out are ~2.1 MiB. tomllib parses 1-3 MB/s (dense arrays of numbers are the slowest),
#: so the worst file costs a few seconds. A file of 10^6 agents (~32 MiB) is refused unread.
MAX_FILE_BYTES = 4 * 2**20
#: Arrays and inline tables nested in one another. The schema needs 4 (obstacles are arrays of
#: arrays of points); Python's tomllib recurses per level and dies near 300-1000 (RecursionError).
MAX_NESTING = 32
#: Parts of one dotted key or table header (``[coverage.density]`` has 2; the schema needs at
#: most 3). tomllib's memory grows with the square of a key's parts: 10^5 parts take > 20 GB.
MAX_KEY_PARTS = 8
#: Characters in a plugin module name or a density file path (Linux PATH_MAX).
MAX_PATH_LENGTH = 4096
#: Cells of the ``[coverage]`` grid over the mission's box (each is sensed and stored per robot).
MAX_GRID_CELLS = 4_000_000
#: Bytes of a ``[coverage]`` grid density ``.npy`` file: MAX_GRID_CELLS float64 values and a header.
MAX_DENSITY_FILE_BYTES = 8 * MAX_GRID_CELLS + 2**16
#: Sample points per side of ``[deployment]`` quality metrics: per_side^2 points, at most
#: MAX_GRID_CELLS like the coverage grid.
MAX_PER_SIDE = 2000

Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Variance = Annotated[float, msgspec.Meta(ge=0.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0)]
NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_INT)]
Point = tuple[float, float]
#: An agent id: a key chunk (checked by bus.keys.check_name in validation) of bounded length.
Id = Annotated[str, msgspec.Meta(max_length=MAX_ID_LENGTH)]
#: A polygon's vertices: at most MAX_VERTICES (the total over all polygons is checked in validation).
Vertices = Annotated[tuple[Point, ...], msgspec.Meta(max_length=MAX_VERTICES)]
#: A plugin module name or a file path.
_PathText = Annotated[str, msgspec.Meta(max_length=MAX_PATH_LENGTH)]

#: Process names that agents may not take (they name hello/stats keys of their own).
RESERVED_IDS = frozenset({"world", "launcher", "recorder"})

#: Float fields where ``inf`` means "unlimited" (every other float must be finite).
_INFINITE_OK = frozenset({"sensors.range", "radio.range"})

_UNIT_SQUARE: tuple[Point, ...] = polygon.UNIT_SQUARE



class _Schema(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base of every scenario Struct: unknown keys refused, values immutable."""


# --------------------------------------------------------------------------- robots' paths


class ThesisPath(_Schema, tag_field="kind", tag="thesis"):
    """The thesis's typical trajectory (Sec. 6.1.1, Fig. 40), started from the robot's pose.

    ``straight_steps`` steps at ``straight_speed``, then ``turn_steps`` steps at ``turn_speed``
    turning ``turn_step`` rad per step (sign = direction, + is counter-clockwise); a step lasts
    ``step`` s (0.1 s: 8 cm, then 10 cm per step on a 0.4 m radius, design.md). Afterwards the
    robot stops (``after = "stop"``) or keeps turning (``"turn"``). The command depends on
    simulated time only, so the trajectory does not change with the tick length ``dt``.
    """

    straight_steps: Count = thesis.STRAIGHT_STEPS
    straight_speed: NonNegative = thesis.STRAIGHT_SPEED
    turn_steps: Count = thesis.TURN_STEPS
    turn_speed: NonNegative = thesis.TURN_SPEED
    turn_step: float = thesis.TURN_DTHETA
    step: Positive = thesis.DT
    after: Literal["stop", "turn"] = "turn"


class WaypointPath(_Schema, tag_field="kind", tag="waypoints"):
    """Go to each waypoint in turn (a go-to-goal controller on the robot's ESTIMATED pose).

    A waypoint counts as reached within ``tolerance`` m; then the next one is the target (after
    the last: stop, or start again at the first if ``loop``). Commands: ``omega =
    clip(turn_gain * heading_error, -max_turn, max_turn)``, ``v = speed * max(0,
    cos(heading_error))``, capped so one tick does not overshoot the waypoint.
    """

    points: Annotated[tuple[Point, ...], msgspec.Meta(max_length=MAX_WAYPOINTS)]
    speed: Positive = 0.5
    tolerance: Positive = 0.05
    turn_gain: Positive = 3.0
    max_turn: Positive = 2.5
    loop: bool = False


RobotPath = Union[ThesisPath, WaypointPath]


# --------------------------------------------------------------------------- agents


class Beacon(_Schema):
    """A static beacon: its position and the isotropic variance of that position (m^2).

    ``behaviour``: what it does, ``{kind = "<name>", ...parameters}`` of a registered behaviour
    (:mod:`agents.behaviours`; default ``position_server``). After loading it holds that
    behaviour's validated parameter Struct.
    """

    id: Id
    position: Point
    variance: Variance = 0.0
    behaviour: Any = None


class Robot(_Schema):
    """A unicycle robot (Eq. 27), its noises and its path.

    ``speed_noise`` / ``turn_noise``: odometry variances of the measured v ((m/s)^2) and omega
    ((rad/s)^2) — the thesis's R_w = 0.01 is ``speed_noise``. ``motion_speed_noise`` /
    ``motion_turn_noise``: variances of the executed v and omega around the command (the world's
    ground truth). ``localize``: whether the robot runs ToTal + EKF (needs >= 3 beacons).
    ``behaviour``: as for a beacon (default ``path_follower``); ``body``: the body model the
    world moves it with, ``"unicycle"`` (wheel speeds), ``"holonomic"`` (a velocity),
    ``"quadrotor"`` (roll, pitch and yaw rate; Sec. 3.5.3) or a plug-in's
    (:mod:`agents.world.bodies`); default the behaviour's. On a quadrotor ``motion_speed_noise``
    is the variance of the executed roll and pitch (rad^2), ``motion_turn_noise`` of the yaw
    rate, and its odometry (the measured inputs) has ``tilt_noise`` (rad^2) on roll and pitch and
    ``yaw_rate_noise`` ((rad/s)^2) on the yaw rate (unset: the quadrotor model's defaults,
    :data:`agents.localization.quadrotor.TILT_VAR`, ``YAW_RATE_VAR``).
    """

    id: Id
    pose: tuple[float, float, float]
    wheel_radius: Positive = 0.05
    axle: Positive = 0.2
    speed_noise: Variance = thesis.ODOMETRY_SPEED_VAR
    turn_noise: Variance = thesis.ODOMETRY_TURN_VAR
    motion_speed_noise: Variance = 0.0
    motion_turn_noise: Variance = 0.0
    localize: bool = True
    path: RobotPath = ThesisPath()
    behaviour: Any = None
    body: Annotated[str, msgspec.Meta(max_length=MAX_ID_LENGTH)] | None = None
    tilt_noise: Variance | None = None
    yaw_rate_noise: Variance | None = None


# --------------------------------------------------------------------------- sensing, radio


class Sensors(_Schema):
    """Bearing sensors of the robots: noise variance (rad^2), range (m), field of view (rad), and
    ``occluders``: polygons inside the mission that block the line of sight (walls, buildings; a
    bearing is read only if its sight line does not pass through one's interior,
    :mod:`agents.localization.occlusion`). The ``[coverage]`` obstacles block motion only: a wall
    that blocks both is listed in both."""

    bearing_var: Variance = thesis.BEARING_VAR
    range: Positive = math.inf
    fov: Annotated[float, msgspec.Meta(gt=0.0, le=TAU)] = TAU
    occluders: Annotated[tuple[Vertices, ...], msgspec.Meta(max_length=MAX_OBSTACLES)] = ()


class NoLoss(_Schema, tag_field="model", tag="none"):
    """Every in-range, unpartitioned message is delivered."""


class Bernoulli(_Schema, tag_field="model", tag="bernoulli"):
    """Each message is dropped independently with probability ``p``."""

    p: Probability


class GilbertElliott(_Schema, tag_field="model", tag="gilbert_elliott"):
    """Two-state Markov loss per directed link, stepped once per tick by the world.

    good -> bad with ``p_gb``, bad -> good with ``p_bg``; a message is lost with ``loss_good``
    or ``loss_bad`` in the link's current state. Bad runs last 1/p_bg ticks on average; the
    stationary bad fraction is p_gb / (p_gb + p_bg).
    """

    p_gb: Probability
    p_bg: Probability
    loss_good: Probability = 0.0
    loss_bad: Probability = 1.0


Loss = Union[NoLoss, Bernoulli, GilbertElliott]


class Partition(_Schema):
    """While ``start <= t < end`` (s), links between different ``groups`` are cut.

    Agents listed in no group form one more, implicit group.
    """

    start: NonNegative
    end: Positive
    groups: tuple[tuple[Id, ...], ...]


#: A level or a gain in dB (dBm for powers): finite, and far beyond any radio's.
Decibel = Annotated[float, msgspec.Meta(ge=-1000.0, le=1000.0)]
#: Bits (a capacity, a message size): at least one.
#: An energy per bit (J; per bit and m^n for beta): finite, and 1 J a bit is far beyond any radio.
JoulesPerBit = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Bits = Annotated[int, msgspec.Meta(ge=1, le=MAX_INT)]


class Propagation(_Schema):
    """Log-distance path loss with log-normal shadowing -> SNR -> packet error rate
    (:mod:`bus.radio`; the ``[radio.propagation]`` table; without it the radio is a range disk).

    ``tx_power`` (mW, > 0) at the sender; path loss ``reference_loss`` (dB) at
    ``reference_distance`` (m) growing as ``10 exponent log10(d / d0)``; ``shadowing`` the
    standard deviation (dB) of a zero-mean Gaussian per directed link (``reciprocal``: the same
    for both directions), correlated over time as ``exp(-dt / decorrelation)`` (s; 0: drawn
    afresh every tick, ``inf``: frozen); ``wall_loss`` (dB) for each ``sensors.occluders``
    polygon the link passes through; ``noise_floor`` (dBm). The SNR gives the
    packet error rate of a message of ``8 len(body)`` bits by ``curve``: ``"bpsk"`` (uncoded
    BPSK in white noise) or ``"logistic"`` (PER 1/2 at ``snr50`` dB for ``reference_bits``
    bits, width ``slope`` dB). ``radio.range`` still caps the links; beyond the distance at
    which even a 6-sigma fade leaves a one-bit message lost with probability 1 - 1e-9, links
    are out of range.
    """

    tx_power: Annotated[float, msgspec.Meta(gt=0.0, le=1e12)] = 1.0
    exponent: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = 3.0
    reference_loss: Decibel = 40.0
    reference_distance: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_COORDINATE)] = 1.0
    noise_floor: Decibel = -95.0
    shadowing: Annotated[float, msgspec.Meta(ge=0.0, le=100.0)] = 0.0
    decorrelation: NonNegative = 0.0
    reciprocal: bool = True
    wall_loss: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)] = 0.0
    curve: Literal["bpsk", "logistic"] = "logistic"
    snr50: Decibel = radio_model.DEFAULT_SNR50_DB
    slope: Annotated[float, msgspec.Meta(gt=0.0, le=1000.0)] = radio_model.DEFAULT_SLOPE_DB
    reference_bits: Bits = radio_model.DEFAULT_REFERENCE_BITS


#: Messages a radio FIFO holds waiting by default (``[radio.capacity]``'s ``queue``; a link's own FIFO).
DEFAULT_QUEUE = 16


class Capacity(_Schema):
    """What a radio can send (``[radio.capacity]``): ``bits_per_tick`` per sender through a FIFO
    of at most ``queue`` waiting messages (one that finds it full is dropped, reason ``queue``),
    and optionally ``receive_bits_per_tick`` per receiver (its own FIFO of ``queue``)."""

    bits_per_tick: Bits
    queue: Count = DEFAULT_QUEUE
    receive_bits_per_tick: Bits | None = None


class Jitter(_Schema):
    """Extra latency per message (``[radio.jitter]``), drawn from the message's own uniform:
    ``"uniform"`` on 0..``max`` ticks, or ``"geometric"`` (failures before a success of
    probability ``p``; capped at ``max`` if > 0). ``ordered``: a link never reorders (a message
    waits for the one before it from the same sender)."""

    distribution: Literal["uniform", "geometric"]
    max: Count = 0
    p: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.5
    ordered: bool = True


class Collisions(_Schema):
    """MAC-less collisions (``[radio.collisions]``): a message heard by a receiver together with
    n - 1 other transmissions of the same tick is lost with probability 1 - (1 - q)^(n - 1),
    ``q = per_contender`` (reason ``collision``)."""

    per_contender: Probability


class Energy(_Schema):
    """Radio energy (thesis Appendix A; ``[radio.energy]``): sending b bits over d m costs
    ``gamma b + beta b d^exponent`` J (d: to the addressee, or to the farthest agent in range for
    a broadcast), hearing them ``eta b`` J. An agent that has spent ``budget`` J stops
    transmitting (its messages are dropped, reason ``energy``; recorded)."""

    gamma: JoulesPerBit = cover.RadioEnergyParams.gamma
    beta: JoulesPerBit = cover.RadioEnergyParams.beta
    eta: JoulesPerBit = cover.RadioEnergyParams.eta
    exponent: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = cover.RadioEnergyParams.n
    budget: Positive = math.inf


class LinkOverride(_Schema):
    """Settings of the directed links from each of ``src`` to each of ``dst`` (agent ids; one
    ``[[radio.links]]`` table), over the global ones: ``loss``, ``latency``, ``duplicate``,
    ``bits_per_tick`` (a FIFO of its own for the unicasts on the link). ``symmetric``: the
    reverse links too. A later table wins over an earlier one for a link both name."""

    src: tuple[Id, ...]
    dst: tuple[Id, ...]
    symmetric: bool = False
    loss: Loss | None = None
    latency: Count | None = None
    duplicate: Probability | None = None
    bits_per_tick: Bits | None = None


class Radio(_Schema):
    """Agent-to-agent radio: range (m), loss model, latency (ticks), duplication, partitions;
    the optional models of :mod:`bus.radio` (``propagation``, ``capacity``, ``jitter``,
    ``collisions``, ``energy``) and per-link overrides (``links``). A model left out is off, and
    a scenario without any decides exactly as before they existed."""

    range: Positive = math.inf
    loss: Loss = NoLoss()
    latency: Count = 0
    duplicate: Probability = 0.0
    partitions: tuple[Partition, ...] = ()
    propagation: Propagation | None = None
    capacity: Capacity | None = None
    jitter: Jitter | None = None
    collisions: Collisions | None = None
    energy: Energy | None = None
    links: Annotated[tuple[LinkOverride, ...], msgspec.Meta(max_length=MAX_LINK_OVERRIDES)] | None = None


class Localization(_Schema):
    """EKF update trigger (m, on the filter's own covariance), the >3-beacon method, and whether a
    fix from 4 or more beacons is checked for bearings that contradict each other first
    (``integrity``: :mod:`agents.localization.integrity`; off, for comparison, every fix goes to
    the filter's gate)."""

    trigger: Positive = thesis.TRIGGER_THRESHOLD
    method: Literal["best", "fused", "lsq"] = "best"
    integrity: bool = True


# --------------------------------------------------------------------------- deployment


class Deployer(_Schema):
    """A robot that carries beacons to their designed locations (``placement = "carried"``)."""

    id: Id
    capacity: Count = 10


class Deployment(_Schema):
    """Beacons that deploy beacons (thesis ch. 4, Sec. 6.2): the ``[deployment]`` table.

    The scenario's beacons are the anchors (>= 3, inside the mission); with this table they
    run the ``designer`` behaviour (:mod:`agents.behaviours.designer`). Each edge of the
    anchors' triangles is a design task of its two beacons (Fig. 29): both design a candidate
    with Algorithm ``algorithm`` (4 or 5) within ``d_max`` (m) of both, at least ``separation``
    (m; default d_max / sqrt(3)) from every beacon and claim they know, and agree on it by the
    acknowledged consensus; the lower id claims it from its neighbours and places it.
    ``placement``: ``"direct"`` (the new beacon appears at the agreed point, Sec. 6.2) or
    ``"carried"`` (the ``deployers``, robots with a ``capacity`` of beacons, bid for the job and
    the winner drops it where it really is). A new beacon localizes itself from the beacons
    within ``self_range`` (m; default 2 d_max) — ToTal on the best triplet (``localize =
    "triplet"``, the thesis's), or from every older beacon in view (``"all"``: a smaller error,
    but a covariance that ignores the correlation of neighbours with common ancestors, hence
    optimistic) — and becomes a designer. A task whose candidate
    set is empty while its neighbourhood has holes is retried with the exclusion radius shrunk
    by ``repair_shrink`` down to ``repair_floor`` x separation: no two beacons are ever closer
    than that. ``refine``: beacons re-estimate their positions jointly with their neighbours
    from all the bearings between them (:mod:`agents.deployment.refine`). ``budget``: beacons
    to add at most. ``stop``: ``"covered"`` ends the run once every task is finished (or the
    budget is spent), ``"duration"`` runs the whole duration. ``threshold`` (m^2) and
    ``per_side`` (sample points per side of the mission's box) are the quality metrics'.
    """

    algorithm: Literal[4, 5] = 5
    d_max: Positive = deploy.D_MAX
    threshold: Positive = deploy.GOOD_VARIANCE
    budget: Count = deploy.BUDGET
    placement: Literal["direct", "carried"] = "direct"
    deployers: tuple[Deployer, ...] = ()
    refine: bool = False
    localize: Literal["triplet", "all"] = "triplet"
    stop: Literal["covered", "duration"] = "covered"
    separation: Positive | None = None
    self_range: Positive | None = None
    repair_shrink: Annotated[float, msgspec.Meta(gt=0.0, lt=1.0)] = deploy.REPAIR_SHRINK
    repair_floor: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = deploy.REPAIR_FLOOR
    per_side: Annotated[int, msgspec.Meta(ge=2, le=MAX_PER_SIDE)] = deploy.GRID_POINTS


def deployment_separation(d: Deployment) -> float:
    """The exclusion radius of designs, m (default d_max / sqrt(3), ``params.SEPARATION``)."""
    return d.separation if d.separation is not None else deploy.separation(d.d_max)


def deployment_self_range(d: Deployment) -> float:
    """How far a beacon's bearing sensor sees other beacons, m (default 2 d_max)."""
    return d.self_range if d.self_range is not None else deploy.self_range(d.d_max)


# --------------------------------------------------------------------------- coverage


#: What a coverage robot does each tick (``agents.coverage.exploration.STRATEGIES``).
COVERAGE_STRATEGIES = ("gradient", "lloyd", "F1", "F2", "F3")


class Bump(_Schema):
    """One Gaussian bump of the event density: ``weight`` x N(x; centre(t), spread^2 I).

    ``spread`` is the standard deviation per axis (m; the thesis's peaks have spread^2 = 0.02,
    0.025, 0.03). The bump exists while ``start <= t < end`` (s; ``end`` absent: for ever) and its
    centre moves at ``velocity`` (m/s) from ``centre`` at t = 0: a moving target.
    """

    centre: Point
    spread: Positive
    weight: Positive = 1.0
    start: NonNegative = 0.0
    end: Positive | None = None
    velocity: Point = (0.0, 0.0)


class UniformDensity(_Schema, tag_field="kind", tag="uniform"):
    """R(x) = 1 / |Omega| on the free part of the mission."""


class BumpsDensity(_Schema, tag_field="kind", tag="bumps"):
    """R(x, t) = sum_k w_k N(x; c_k(t), s_k^2 I) / sum_k w_k over the bumps alive at t (Eq. 55 with
    weights; the default is the thesis's three peaks, Eq. 56)."""

    bumps: tuple[Bump, ...] = tuple(
        Bump(centre=c, spread=math.sqrt(v)) for c, v in cover.THESIS_PEAKS
    )


class GridDensity(_Schema, tag_field="kind", tag="grid"):
    """R given per cell by a ``.npy`` file of shape (ny, nx) over the mission's bounding box
    (row 0 at the bottom), sampled at the nearest cell. ``file`` is relative to the scenario's
    folder (the loader makes it absolute and records its ``sha256``, so a changed file is a
    different scenario)."""

    file: _PathText
    sha256: Annotated[str, msgspec.Meta(max_length=64)] = ""  # a hex sha256 digest


DensitySpec = Union[UniformDensity, BumpsDensity, GridDensity]


class StaticSensors(_Schema):
    """Mixed coverage (thesis Sec. 5.5): once the planner robot (the first coverage robot) has
    visited every cell, it places up to ``count`` static sensing beacons on the peaks of its model
    R-hat, then greedily until every cell with R-hat > ``r_min`` is covered with probability
    >= ``threshold`` (C_th, Eq. 51) by the range model of Eq. 50 (``r``, ``r_l``, ``lam``,
    ``beta``; m). The robots then cover the residual R-hat (1 - C_static)."""

    count: Annotated[int, msgspec.Meta(ge=1, le=MAX_INT)] = 10
    threshold: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = cover.CoverageParams().coverage_threshold
    r_min: Positive = cover.CoverageParams().r_min
    r: Positive = cover.RangeSensorParams().r
    r_l: NonNegative = cover.RangeSensorParams().r_l
    lam: NonNegative = cover.RangeSensorParams().lam
    beta: Positive = cover.RangeSensorParams().beta


class Coverage(_Schema):
    """Robots that cover and explore (thesis ch. 5, Sec. 6.3): the ``[coverage]`` table.

    Robots default to the ``coverage`` behaviour (:mod:`agents.behaviours.coverage`), which runs
    ``agents.coverage.robot.step`` once per tick: ``strategy`` (``"gradient"``: Eq. 37;
    ``"lloyd"``; ``"F1"``/``"F2"``/``"F3"``: Eqs. 41, 58, 59; a robot's own ``behaviour.strategy``
    overrides it), at most ``speed`` (m/s) x dt per tick. The world senses R(x, t) (``density``)
    at the grid cells (side ``grid``, m) within ``radius`` (D, m) of each robot's TRUE position;
    the robot models detection as p0 exp(-lam |x - s|) (Eq. 57) and uses its estimated position
    (EKF + ToTal, on a unicycle) unless ``localization = "perfect"`` (the truth, on a holonomic
    body). ``obstacles``: polygons inside the mission that block motion (a move stops where it
    would cross one) and sensing (their cells are not free). ``cells`` Voronoi cells (a CVT of
    the free grid, ``lloyd_iterations``, seeded by the run seed) are what exploration visits; a
    visit counts for ``memory`` s (0: for ever). ``merge``: robots that hear each other exchange
    their maps as deltas. ``settle`` (s): at the end of the run the robots hold still, stop
    sensing and only exchange maps. ``static``: mixed coverage (:class:`StaticSensors`).
    """

    strategy: Literal["gradient", "lloyd", "F1", "F2", "F3"] = "F3"
    speed: Positive = round(cover.MotionParams().max_step / cover.ITERATION_S, 12)
    merge: bool = True
    localization: Literal["estimated", "perfect"] = "estimated"
    density: DensitySpec = BumpsDensity()
    grid: Positive = cover.CoverageParams().grid_spacing
    radius: Positive = cover.SensingParams().radius
    p0: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = cover.SensingParams().p0
    lam: NonNegative = cover.SensingParams().lam
    obstacles: Annotated[tuple[Vertices, ...], msgspec.Meta(max_length=MAX_OBSTACLES)] = ()
    cells: Annotated[int, msgspec.Meta(ge=1, le=MAX_INT)] = cover.ExplorationParams().cells
    lloyd_iterations: Count = cover.ExplorationParams().lloyd_iterations
    memory: NonNegative = float(cover.ExplorationParams().memory or 0) * cover.ITERATION_S
    settle: NonNegative = 0.0
    static: StaticSensors | None = None


# --------------------------------------------------------------------------- faults

#: Faults a scenario may script (``[[faults]]``; the same grammar as ``swarm run --fault``).
MAX_FAULTS = 10_000
#: Wall seconds a ``hang`` may stop a process (the world's stall bound is 60 s by default).
MAX_HANG_S = 600.0
#: Wall milliseconds a ``slow`` agent may wait before each answer.
MAX_SLOW_MS = 60_000.0


class _Fault(_Schema, tag_field="kind"):
    """A fault applied at simulated time ``at`` (s; > 0 and before the run ends), at the first
    tick at or after it (``ceil(at / dt)``). Faults with a ``duration`` hold for the ticks
    ``[ceil(at / dt), ceil((at + duration) / dt))``. Every fault is recorded on
    ``control/fault`` at its tick with what was done (:mod:`agents.world.faults`)."""

    at: Positive


class KillFault(_Fault, tag="kill"):
    """SIGKILL the agent's process (in one process: its core is dropped). The world counts the
    agent gone from this tick (``control/killed``); its body stays where it is."""

    agent: Id


class RestartFault(_Fault, tag="restart"):
    """Kill the agent, then start a fresh process with the same id and cold state (its
    scenario entry: a robot believes it is at its initial pose) ``down`` s later (at least
    one tick). Its body kept moving as the world moved it (it stands still while down)."""

    agent: Id
    down: NonNegative = 0.0


class HangFault(_Fault, tag="hang"):
    """Stop the agent's process for ``wall`` wall-clock seconds (SIGSTOP, then SIGCONT): the
    lockstep waits for it, so nothing recorded changes (beyond ``stall`` s it is dropped as
    stalled). Without processes (``--inproc``) nothing is stopped."""

    agent: Id
    wall: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_HANG_S)]


class RaiseFault(_Fault, tag="raise"):
    """The agent's behaviour throws at its first step at or after ``at``: the agent records the
    traceback (``event/<agent>``, kind ``exception``) and its process ends; the world records it
    crashed."""

    agent: Id
    message: Annotated[str, msgspec.Meta(max_length=256)] = "injected fault"


class DisplaceFault(_Fault, tag="displace"):
    """A beacon's TRUE position moves (``to`` a point, or ``by`` an offset, m); its belief, and
    what it tells the robots, does not."""

    agent: Id
    to: Point | None = None
    by: Point | None = None


class KidnapFault(_Fault, tag="kidnap"):
    """A robot's TRUE pose jumps to ``pose`` (x, y m; theta rad); its estimate does not."""

    agent: Id
    pose: tuple[float, float, float]


class BlindFault(_Fault, tag="blind"):
    """The agent's ``sensor`` (a sensor model's name, or ``"all"``) returns nothing for ``duration`` s."""

    agent: Id
    duration: Positive
    sensor: Annotated[str, msgspec.Meta(max_length=MAX_ID_LENGTH)] = "all"


class SlipFault(_Fault, tag="slip"):
    """A robot's odometry reads ``bias`` (dv m/s, domega rad/s) more than it moved, for ``duration`` s."""

    agent: Id
    duration: Positive
    bias: tuple[float, float] = (0.05, 0.0)


class JamFault(_Fault, tag="jam"):
    """Loss 1 inside a circle for ``duration`` s: a link with either end within ``radius`` m of
    ``center`` (true positions) drops every message (reason ``jam``)."""

    center: Point
    radius: Positive
    duration: Positive


class CorruptFault(_Fault, tag="corrupt"):
    """Bytes flipped on the links from ``sender`` to ``receiver`` (either omitted: any) for
    ``duration`` s: a delivered message arrives damaged and the receiver counts it malformed
    and drops it (its ``Stats.malformed``)."""

    duration: Positive
    sender: Id | None = None
    receiver: Id | None = None


class SlowFault(_Fault, tag="slow"):
    """The agent answers each tick ``ms`` wall-clock milliseconds late for ``duration`` s
    (nothing recorded changes: the lockstep waits)."""

    agent: Id
    duration: Positive
    ms: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_SLOW_MS)]


Fault = Union[KillFault, RestartFault, HangFault, RaiseFault, DisplaceFault, KidnapFault, BlindFault, SlipFault,
              JamFault, CorruptFault, SlowFault]
#: Fault kind -> its Struct (the ``kind`` tag of ``[[faults]]`` and of ``--fault KIND:...``).
FAULT_KINDS: dict[str, type] = {f.__struct_config__.tag: f for f in Fault.__args__}  # type: ignore[attr-defined]


class Scenario(_Schema):
    """One run: mission polygon, agents, sensors, radio, tick length, duration, seed.

    ``plugins``: modules to import before the agents' behaviours are resolved (each may
    register behaviours; a scenario file's folder is searched first).
    """

    name: Annotated[str, msgspec.Meta(max_length=MAX_NAME_LENGTH)]
    plugins: tuple[_PathText, ...] = ()
    seed: Annotated[int, msgspec.Meta(ge=0, le=MAX_SEED)] = 0
    dt: Annotated[float, msgspec.Meta(ge=MIN_DT, le=MAX_DURATION)] = 0.1
    duration: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_DURATION)] = 15.0
    mission: Vertices = _UNIT_SQUARE
    beacons: Annotated[tuple[Beacon, ...], msgspec.Meta(max_length=MAX_AGENTS)] = ()
    robots: Annotated[tuple[Robot, ...], msgspec.Meta(max_length=MAX_AGENTS)] = ()
    sensors: Sensors = Sensors()
    radio: Radio = Radio()
    localization: Localization = Localization()
    deployment: Deployment | None = None
    coverage: Coverage | None = None
    faults: Annotated[tuple[Fault, ...], msgspec.Meta(max_length=MAX_FAULTS)] = ()



# --------------------------------------------------------------------------- derived facts


def ends_when_quiet(s: Scenario) -> bool:
    """Whether the run ends once nothing can happen any more (``[deployment] stop = "covered"``)."""
    return s.deployment is not None and s.deployment.stop == "covered"


def n_ticks(s: Scenario) -> int:
    """Number of ticks in the run: ``ceil(duration / dt)`` (tolerant of float round-off)."""
    return max(1, math.ceil(s.duration / s.dt - 1e-9))


def tick_time_ns(s: Scenario, tick: int) -> int:
    """Simulated time of ``tick`` in integer ns (``round(tick * dt * 1e9)``), the MCAP log_time."""
    return round(tick * s.dt * 1e9)


def agent_ids(s: Scenario, kind: Literal["beacon", "robot"] | None = None) -> list[str]:
    """Agent ids of one kind in file order, or all (beacons first, then robots)."""
    beacons = [b.id for b in s.beacons]
    robots = [r.id for r in s.robots]
    if kind == "beacon":
        return beacons
    if kind == "robot":
        return robots
    if kind is None:
        return beacons + robots
    raise ValueError(f"kind must be 'beacon', 'robot' or None, got {kind!r}")


def describe(s: Scenario) -> dict[str, str]:
    """String metadata of a run's scenario (for the MCAP ``run`` metadata record)."""
    return {
        "scenario": s.name,
        "seed": str(s.seed),
        "dt": repr(s.dt),
        "duration": repr(s.duration),
        "ticks": str(n_ticks(s)),
        "beacons": str(len(s.beacons)),
        "robots": str(len(s.robots)),
        "loss_model": loss_model(s.radio.loss),
    }


def loss_model(loss: Loss) -> str:
    """The ``model`` tag of a loss model: ``"none"``, ``"bernoulli"`` or ``"gilbert_elliott"``."""
    return str(type(loss).__struct_config__.tag)



# --------------------------------------------------------------------------- geometry


def mission_contains(s: Scenario, points: np.ndarray) -> np.ndarray:
    """Whether points (..., 2) lie in the mission polygon (boundary included): bool (...)."""
    return polygon.contains(np.asarray(s.mission, dtype=float), np.asarray(points, dtype=float))

