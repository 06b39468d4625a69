"""The radio channel model: which agent-to-agent messages arrive, when, and how often.

Two halves, both pure and seeded (no I/O, no clock):

World side, once per tick — the link table. :class:`LinkModel` (or the functions it is made
of: :func:`in_range_pairs`, :func:`evolve_gilbert_elliott`, :func:`partition_labels`,
:func:`link_table`) turns the world's TRUE positions into a :class:`LinkTable`, a mapping
receiver id -> :class:`Row` ``{sender id: Link}`` of the senders within ``radio.range``
(distance <= range); ``row[src]`` of an unlisted sender is :data:`OUT_OF_RANGE`. In-range pairs
come from a KD-tree, never an N x N array (~2 ms per tick for 1000 agents and 7k links). The
Gilbert–Elliott state lives on each directed in-range link (sparse: a link entering range
starts in a state drawn from the chain's stationary distribution) and steps once per tick with
the world's RNG; :func:`link_table` also accepts a dense (N, N) state. Partitions active at the
tick mark the links between different groups ``partitioned``.

Receiver side, per message — :func:`decide`. Whether receiver ``dst`` gets message ``seq`` of
``src`` is a pure function of ``(run_seed, src, dst, seq, link)``: two uniforms come from a
``numpy.random.SeedSequence`` whose entropy is a blake2b hash of those values (never Python's
salted ``hash``), so every process on every machine takes the same decision. Rules, in order:

1. not ``in_range`` -> dropped, reason ``"out_of_range"``;
2. ``partitioned`` -> dropped, ``"partition"``;
3. ``jammed`` (a ``jam`` fault) -> dropped, ``"jam"``;
4. the sender's verdict on the message (``queued``, from the link's ``queue``): its queue was
   full -> ``"queue"``; it had spent its energy budget -> ``"energy"``;
5. ``u_loss < loss`` -> dropped, ``"burst"`` if the link is in the Gilbert–Elliott bad state
   else ``"loss"``;
6. with propagation (the link carries its ``snr``): ``u_per < PER(snr, bits)`` -> ``"error"``;
7. with collisions: ``u_col < 1 - (1 - q)^(contenders - 1)`` -> ``"collision"``;
8. else delivered, ``copies = 2`` if ``u_dup < duplicate`` else 1, and
   ``deliver_tick_offset = latency + queued + jitter(u_jit)``: ticks after the earliest tick
   the lockstep allows (the tick at which the receiver takes the decision); ``corrupt`` (a
   ``corrupt`` fault) when the link damages what it carries (:func:`corrupted` gives the bytes
   that arrive).

A message's channel conditions (SNR, contenders) are those of the tick it is decided at, the
tick after it was sent; its wait in the sender's queue adds to its delivery tick. The models
of rules 4, 6, 7 and the jitter are :mod:`bus.radio`'s; :class:`ReceiverModel` holds the
receiver's share of their parameters, and with none of them configured the decisions, their
random draws and every encoded message are exactly those of the range disk alone.

The scenario's ``radio`` section (:class:`agents.scenario.Radio`) parametrizes the world side;
this module reads it by attribute.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import msgspec
import numpy as np
from scipy.spatial import cKDTree

from beaconswarm.bus import radio as models

if TYPE_CHECKING:  # the scenario schema, for type hints only
    from beaconswarm.agents.scenario.schema import Partition, Radio

OUT_OF_RANGE_REASON = "out_of_range"
PARTITION_REASON = "partition"
LOSS_REASON = "loss"
BURST_REASON = "burst"
JAM_REASON = "jam"
QUEUE_REASON = "queue"
ENERGY_REASON = "energy"
ERROR_REASON = "error"
COLLISION_REASON = "collision"
#: Every drop reason :func:`decide` can give.
REASONS = (OUT_OF_RANGE_REASON, PARTITION_REASON, JAM_REASON, LOSS_REASON, BURST_REASON,
           QUEUE_REASON, ENERGY_REASON, ERROR_REASON, COLLISION_REASON)
#: A message's ``queued`` verdict (:attr:`Link.queue`) when its sender's queue was full, or when
#: the sender had spent its energy budget; a verdict >= 0 is its wait in the queue, in ticks.
QUEUE_FULL = -1
NO_ENERGY = -2


class Link(msgspec.Struct, frozen=True, kw_only=True, omit_defaults=True):
    """What receiver r knows about sender s at one tick (one entry of r's link-table row).

    ``loss``: this tick's drop probability (Bernoulli ``p``, or the Gilbert–Elliott state's
    ``loss_good`` / ``loss_bad``); ``burst``: the link is in the GE bad state; ``latency``:
    extra ticks before delivery; ``duplicate``: probability a delivered message arrives twice;
    ``jammed`` / ``corrupt``: a scripted fault holds on the link (module rules 3 and 8);
    ``snr``: the link's signal-to-noise ratio this tick (dB; None without propagation);
    ``contenders``: the transmissions the receiver heard in the tick these were sent, all
    senders together (0: collisions are off); ``queue``: the sender's verdict on each of its
    messages in the row, in seq order (empty: no verdicts, every message left at once).
    Encoded without its default fields (a row is mostly in-range, lossless links).
    """

    in_range: bool = False
    partitioned: bool = False
    loss: float = 0.0
    burst: bool = False
    latency: int = 0
    duplicate: float = 0.0
    jammed: bool = False
    corrupt: bool = False
    snr: float | None = None
    contenders: int = 0
    queue: tuple[int, ...] = ()


#: The link to a sender absent from the receiver's row.
OUT_OF_RANGE = Link()


class Decision(msgspec.Struct, frozen=True):
    """The channel's verdict on one message for one receiver.

    ``reason`` is None when delivered, else one of :data:`REASONS`; ``copies`` is 0 when
    dropped, 1 or 2 (duplicate) when delivered; ``deliver_tick_offset`` = the link's latency;
    ``corrupt``: what is delivered arrives damaged (:func:`corrupted`).
    """

    delivered: bool
    reason: str | None
    copies: int
    deliver_tick_offset: int
    corrupt: bool = False


_DROPPED = {reason: Decision(False, reason, 0, 0) for reason in REASONS}


def message_entropy(run_seed: int, src: str, dst: str, seq: int) -> int:
    """128-bit blake2b hash of ``(run_seed, src, dst, seq)``: the same in every process and run.

    The unit separator cannot occur in ids (``bus.keys.check_name``), so the encoding is unique.
    """
    text = f"{int(run_seed)}\x1f{src}\x1f{dst}\x1f{int(seq)}"
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=16).digest(), "little")


def message_uniforms(run_seed: int, src: str, dst: str, seq: int, n: int = 2) -> tuple[float, ...]:
    """The uniforms in [0, 1) of one (message, receiver): ``(u_loss, u_dup, u_per, u_col, u_jit)``,
    the first ``n`` of them. A SeedSequence's words do not depend on how many are asked for, so
    the first two are the same whatever ``n``."""
    words = np.random.SeedSequence(message_entropy(run_seed, src, dst, seq)).generate_state(n, np.uint64)
    return tuple(float(w >> np.uint64(11)) * 2.0**-53 for w in words)


class ReceiverModel:
    """The receiver's share of the optional radio models (:mod:`bus.radio`), from the scenario's
    ``radio`` section: the packet error curve, the collision law, the jitter, the receiver's
    own capacity, and whether the world needs each message's size (``sizes``: the sender's
    queue, a link's own queue or the energy ledger). None of them configured: :attr:`active`
    is False and :func:`decide` takes exactly the range disk's decisions."""

    def __init__(self, radio: Radio) -> None:
        self.propagation = radio.propagation
        self.collisions = radio.collisions
        self.jitter = radio.jitter
        capacity = radio.capacity
        self.receive_bits = capacity.receive_bits_per_tick if capacity is not None else None
        self.queue = capacity.queue if capacity is not None else 0
        self.sizes = (capacity is not None or radio.energy is not None
                      or any(o.bits_per_tick is not None for o in radio.links or ()))
        self.active = any(m is not None for m in (self.propagation, self.collisions, self.jitter)) or self.sizes
        self._per: dict[tuple[float, int], float] = {}

    def error_rate(self, snr: float, bits: int) -> float:
        """PER of a ``bits``-bit message at ``snr`` dB by the configured curve (rule 6)."""
        key = (snr, bits)
        per = self._per.get(key)
        if per is None:  # the messages of one link and tick share it: computed once
            p = self.propagation
            per = float(models.packet_error_rate(p.curve, snr, max(1, bits), snr50_db=p.snr50, slope_db=p.slope,
                                                reference_bits=p.reference_bits))
            if len(self._per) > 4096:
                self._per.clear()
            self._per[key] = per
        return per

    def collision_rate(self, contenders: int) -> float:
        """Probability that a message heard among ``contenders`` transmissions collides (rule 7)."""
        return float(models.collision_probability(contenders, self.collisions.per_contender))

    def jitter_ticks(self, u: float) -> int:
        """Extra latency from the message's jitter uniform (0 without jitter)."""
        j = self.jitter
        if j is None:
            return 0
        return int(models.jitter_ticks(u, j.distribution, max_ticks=j.max, p=j.p))


def message_bits(body: Any) -> int:
    """The size of a radio message for the models: the bits of its body as JSON on the wire (8
    per byte), from the raw body a receiver holds or the Struct a sender sends (the same bytes)."""
    if not isinstance(body, (bytes, bytearray, memoryview, msgspec.Raw)):
        body = msgspec.json.encode(body)
    return 8 * len(body)


def decide(run_seed: int, src: str, dst: str, seq: int, link: Link, bits: int = 0,
           model: ReceiverModel | None = None, queued: int = 0) -> Decision:
    """Deliver or drop message ``seq`` of ``src`` at receiver ``dst`` over ``link`` (module rules).

    ``bits``: the message's size (for the PER); ``model``: the receiver's models (None: none);
    ``queued``: the sender's verdict on the message (:attr:`Link.queue`). A pure function of
    its arguments: the same in every process, any arrival order.
    """
    if not link.in_range:
        return _DROPPED[OUT_OF_RANGE_REASON]
    if link.partitioned:
        return _DROPPED[PARTITION_REASON]
    if link.jammed:
        return _DROPPED[JAM_REASON]
    if queued < 0:
        return _DROPPED[ENERGY_REASON if queued == NO_ENERGY else QUEUE_REASON]
    if model is None or not model.active:
        if link.loss <= 0.0 and link.duplicate <= 0.0:
            return Decision(True, None, 1, link.latency + queued, link.corrupt)  # nothing random left to decide
        u_loss, u_dup = message_uniforms(run_seed, src, dst, seq)
        if u_loss < link.loss:
            return _DROPPED[BURST_REASON if link.burst else LOSS_REASON]
        return Decision(True, None, 2 if u_dup < link.duplicate else 1, link.latency + queued, link.corrupt)
    u_loss, u_dup, u_per, u_col, u_jit = message_uniforms(run_seed, src, dst, seq, 5)
    if u_loss < link.loss:
        return _DROPPED[BURST_REASON if link.burst else LOSS_REASON]
    if link.snr is not None and model.propagation is not None and u_per < model.error_rate(link.snr, bits):
        return _DROPPED[ERROR_REASON]
    if model.collisions is not None and link.contenders > 1 and u_col < model.collision_rate(link.contenders):
        return _DROPPED[COLLISION_REASON]
    offset = link.latency + queued + model.jitter_ticks(u_jit)
    return Decision(True, None, 2 if u_dup < link.duplicate else 1, offset, link.corrupt)


def corrupted(data: bytes, run_seed: int, src: str, dst: str, seq: int) -> bytes:
    """``data`` as a ``corrupt`` link delivers it: its first byte and one byte in 16 (positions
    drawn from the message's own entropy, like :func:`decide`'s) inverted. The first byte makes
    the damage certain to be seen: no JSON document starts with an inverted one."""
    if not data:
        return data
    rng = np.random.default_rng(np.random.SeedSequence([message_entropy(run_seed, src, dst, seq), 0xC0]))
    flipped = bytearray(data)
    for i in {0, *rng.integers(0, len(data), size=max(1, len(data) // 16)).tolist()}:
        flipped[i] ^= 0xFF
    return bytes(flipped)


# --------------------------------------------------------------------------- world side


def in_range_pairs(positions: np.ndarray, radio_range: float) -> np.ndarray:
    """Directed pairs ``(sender i, receiver j)``, i != j, with ``|p_i - p_j| <= radio_range``.

    positions (N, 2) -> (M, 2) int64, sorted by (receiver, sender). A KD-tree finds the pairs,
    so no N x N distance array is built (unless the range is infinite: then all pairs).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(positions)
    if n < 2:
        return np.empty((0, 2), dtype=np.int64)
    if math.isinf(radio_range):
        i, j = np.triu_indices(n, k=1)
        undirected = np.stack([i, j], axis=1).astype(np.int64)
    else:
        undirected = cKDTree(positions).query_pairs(float(radio_range), output_type="ndarray").astype(np.int64)
    pairs = np.concatenate([undirected, undirected[:, ::-1]])
    order = np.lexsort((pairs[:, 0], pairs[:, 1]))
    return pairs[order]


def evolve_gilbert_elliott(bad: np.ndarray, p_gb: float, p_bg: float, rng: np.random.Generator) -> np.ndarray:
    """One tick of the Gilbert–Elliott chain on every link: bad (any shape) bool -> bool.

    good -> bad with probability ``p_gb``, bad -> good with ``p_bg`` (one uniform per link).
    """
    bad = np.asarray(bad, dtype=bool)
    return _transition(bad, rng.random(bad.shape), p_gb, p_bg)


def _transition(bad: np.ndarray, u: np.ndarray, p_gb: float, p_bg: float) -> np.ndarray:
    """Next Gilbert–Elliott state from the current one and one uniform per link."""
    return np.where(bad, u >= p_bg, u < p_gb)


def stationary_bad(p_gb: float, p_bg: float) -> float:
    """Stationary probability of the bad state, ``p_gb / (p_gb + p_bg)`` (0 if both are 0)."""
    total = p_gb + p_bg
    return p_gb / total if total > 0 else 0.0


def first_tick(seconds: float, dt: float) -> int:
    """The first tick k with ``k * dt >= seconds`` (tolerant of float round-off)."""
    return max(0, math.ceil(seconds / dt - 1e-9))


def partition_labels(
    partitions: Sequence[Partition], ids: Sequence[str], tick: int, dt: float
) -> np.ndarray | None:
    """Group label of each agent under the partitions active at ``tick``; None if none is.

    A partition is active for ticks ``first_tick(start) <= tick < first_tick(end)``. Agents in
    no group of a partition share one extra group. With several active partitions two agents
    share a label only if they share a group in every one. Returns (N,) int or None.
    """
    index = {agent: i for i, agent in enumerate(ids)}
    columns = []
    for part in partitions:
        if not first_tick(part.start, dt) <= tick < first_tick(part.end, dt):
            continue
        label = np.full(len(ids), len(part.groups), dtype=np.int64)
        for g, group in enumerate(part.groups):
            for agent in group:
                if agent in index:
                    label[index[agent]] = g
        columns.append(label)
    if not columns:
        return None
    if len(columns) == 1:
        return columns[0]
    return np.unique(np.stack(columns, axis=1), axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)


def _loss_model(loss: Any) -> str:
    tag = getattr(getattr(type(loss), "__struct_config__", None), "tag", None)
    if tag is not None:
        return str(tag)
    if loss is None:
        return "none"
    raise ValueError(f"radio.loss: unknown loss model {loss!r}")


class Row(dict):
    """One receiver's row ``{sender id: Link}``; indexing an unlisted sender gives :data:`OUT_OF_RANGE`.

    (``row.get(src)`` still returns None for an unlisted sender, like any dict.)
    """

    def __missing__(self, src: str) -> Link:
        return OUT_OF_RANGE


class LinkTable(Mapping[str, Row]):
    """All in-range directed links of one tick: a mapping receiver id -> :class:`Row`.

    ``table[receiver][sender]`` is the :class:`Link` (``OUT_OF_RANGE`` if not in range).
    Array form, sorted by (receiver, sender): ``src``, ``dst`` (M,) indices into ``ids``;
    ``partitioned``, ``burst`` (M,) bool; ``loss`` (M,) float; ``latency`` (M,) int and
    ``duplicate`` (M,) float (or one number for every link); ``snr`` (M,) dB with propagation,
    else None; ``distance`` (M,) m.
    """

    def __init__(
        self,
        ids: Sequence[str],
        src: np.ndarray,
        dst: np.ndarray,
        partitioned: np.ndarray,
        loss: np.ndarray,
        burst: np.ndarray,
        latency: int | np.ndarray,
        duplicate: float | np.ndarray,
        snr: np.ndarray | None = None,
        distance: np.ndarray | None = None,
    ) -> None:
        self.ids = tuple(ids)
        self.index = {agent: i for i, agent in enumerate(self.ids)}
        self.src, self.dst = src, dst
        self.partitioned, self.loss, self.burst = partitioned, loss, burst
        self.latency = np.broadcast_to(np.asarray(latency, dtype=np.int64), src.shape)
        self.duplicate = np.broadcast_to(np.asarray(duplicate, dtype=float), src.shape)
        self.snr = snr
        self.distance = distance
        #: (M,) bool: links a scripted fault jams or corrupts this tick (:meth:`mark`).
        self.jammed = np.zeros(len(src), dtype=bool)
        self.corrupt = np.zeros(len(src), dtype=bool)
        self._bounds = np.searchsorted(dst, np.arange(len(self.ids) + 1))
        self._by_sender: tuple[np.ndarray, np.ndarray] | None = None

    def __getitem__(self, receiver: str) -> Row:
        """Receiver's row (senders in range only, in ``ids`` order); KeyError for an unknown id."""
        j = self.index[receiver]
        lo, hi = self._bounds[j], self._bounds[j + 1]
        return Row((self.ids[int(self.src[m])], self._link(m)) for m in range(lo, hi))

    def _link(self, m: int) -> Link:
        return Link(
            in_range=True,
            partitioned=bool(self.partitioned[m]),
            loss=float(self.loss[m]),
            burst=bool(self.burst[m]),
            latency=int(self.latency[m]),
            duplicate=float(self.duplicate[m]),
            jammed=bool(self.jammed[m]),
            corrupt=bool(self.corrupt[m]),
            snr=None if self.snr is None else round(float(self.snr[m]), 3),  # 0.001 dB: far finer than any curve
        )

    def pair(self, sender: str, receiver: str) -> int | None:
        """The array index of the link ``sender -> receiver`` (None if not in range)."""
        i, j = self.index.get(sender), self.index.get(receiver)
        if i is None or j is None:
            return None
        lo, hi = self._bounds[j], self._bounds[j + 1]
        m = lo + int(np.searchsorted(self.src[lo:hi], i))
        return m if m < hi and int(self.src[m]) == i else None

    def mark(self, jammed: np.ndarray | None = None, corrupt: np.ndarray | None = None) -> None:
        """Set the links (M,) bool, aligned with :attr:`src`) that faults jam or corrupt this tick."""
        if jammed is not None:
            self.jammed = np.asarray(jammed, dtype=bool)
        if corrupt is not None:
            self.corrupt = np.asarray(corrupt, dtype=bool)

    def __iter__(self) -> Iterator[str]:
        return iter(self.ids)

    def __len__(self) -> int:
        return len(self.ids)

    def hearers(self, sender: str) -> list[str]:
        """The receivers in radio range of ``sender`` (partitioned or not), in ``ids`` order:
        the agents a broadcast of ``sender`` can reach."""
        if self._by_sender is None:
            order = np.argsort(self.src, kind="stable")
            self._by_sender = (order, np.searchsorted(self.src[order], np.arange(len(self.ids) + 1)))
        order, bounds = self._by_sender
        i = self.index[sender]
        return [self.ids[int(self.dst[m])] for m in np.sort(order[bounds[i]:bounds[i + 1]])]


def _labels(groups: Sequence[Sequence[str]] | np.ndarray | None, ids: Sequence[str]) -> np.ndarray | None:
    """Partition labels (N,) from labels or from groups of ids (agents in none share one more)."""
    if groups is None:
        return None
    if isinstance(groups, np.ndarray) and groups.dtype.kind in "iu":
        return groups
    label = {agent: g for g, group in enumerate(groups) for agent in group}
    return np.array([label.get(agent, len(groups)) for agent in ids], dtype=np.int64)


def link_table(
    positions: np.ndarray,
    ids: Sequence[str],
    radio: Radio,
    bad: np.ndarray | None = None,
    labels: Sequence[Sequence[str]] | np.ndarray | None = None,
    pairs: np.ndarray | None = None,
) -> LinkTable:
    """The link table of one tick from true positions (N, 2) and the radio parameters (the
    global ones: per-link overrides and propagation are :class:`LinkModel`'s).

    ``pairs`` (M, 2): the in-range (sender, receiver) pairs (:func:`in_range_pairs` if None).
    ``bad``: Gilbert–Elliott state, either (M,) bool aligned with ``pairs`` or dense (N, N)
    bool indexed ``[sender, receiver]``; ignored unless the model is GE; None = all good.
    ``labels``: partition groups, (N,) int from :func:`partition_labels`, or groups of ids
    (agents in no group share one more); None = no partition active.
    """
    ids = tuple(ids)
    if pairs is None:
        pairs = in_range_pairs(positions, radio.range)
    src, dst = pairs[:, 0], pairs[:, 1]
    model = _loss_model(radio.loss)
    burst = np.zeros(len(pairs), dtype=bool)
    if model == "gilbert_elliott":
        if bad is not None:
            bad = np.asarray(bad, dtype=bool)
            burst = bad[src, dst] if bad.ndim == 2 else bad
        loss = np.where(burst, radio.loss.loss_bad, radio.loss.loss_good).astype(float)
    elif model == "bernoulli":
        loss = np.full(len(pairs), float(radio.loss.p))
    else:
        loss = np.zeros(len(pairs))
    label = _labels(labels, ids)
    partitioned = np.zeros(len(pairs), dtype=bool) if label is None else label[src] != label[dst]
    return LinkTable(ids, src, dst, partitioned, loss, burst, int(radio.latency), float(radio.duplicate))


#: Counter streams of the world's per-link draws (:func:`bus.radio.counter_normals`).
SHADOWING_STREAM = 1
#: The message size the propagation cutoff is computed for (bits; 32 bytes, below every body the
#: project sends, 43 bytes and up): a shorter one beyond it would get through more often than 1e-9.
CUTOFF_BITS = 256


class Overrides:
    """The ``[[radio.links]]`` tables resolved to directed id pairs: (src, dst) -> the settings
    that hold on that link, a later table's over an earlier one's, key by key."""

    KEYS = ("loss", "latency", "duplicate", "bits_per_tick")

    def __init__(self, links: Sequence[Any]) -> None:
        self.by_pair: dict[tuple[str, str], dict[str, Any]] = {}
        for override in links:
            settings = {k: getattr(override, k) for k in self.KEYS if getattr(override, k) is not None}
            for a in override.src:
                for b in override.dst:
                    for pair in ((a, b), (b, a)) if override.symmetric else ((a, b),):
                        if pair[0] != pair[1]:
                            self.by_pair.setdefault(pair, {}).update(settings)

    def bits_per_tick(self, src: str, dst: str) -> int | None:
        """A link's own capacity (None: only its sender's)."""
        return self.by_pair.get((src, dst), {}).get("bits_per_tick")


class LinkModel:
    """The world's link state across ticks: call :meth:`step` once per tick, in tick order.

    Holds the Gilbert–Elliott state and the shadowing of each directed in-range link, keyed by
    the pair of agent ids (each id gets a number the first time it is seen, never reused), so
    agents may join and leave between ticks. ``rng`` is the world's generator (its draws depend
    only on the positions and the agent set, so they are reproducible); shadowing is drawn from
    counters instead (:func:`bus.radio.counter_normals` of the run seed, the link and the tick),
    so a link's series does not depend on any other link. A link out of range for g ticks
    resumes its Gauss–Markov series exactly, correlation ``rho^g``.

    With ``[radio.propagation]`` each link carries its SNR (dB): path loss at its length,
    minus its shadowing, minus ``wall_loss`` for each obstacle it passes through (``walls(a, b)``:
    how many, for segments (M, 2) -> (M, 2); the world gives
    :func:`agents.localization.occlusion.obstacles_crossed` over ``sensors.occluders``), and links are in range
    up to ``min(radio.range, cutoff)`` (:func:`bus.radio.cutoff_distance`). ``[[radio.links]]``
    overrides the loss model, latency and duplication of the links they name.
    """

    def __init__(self, radio: Radio, dt: float, rng: np.random.Generator, seed: int = 0,
                 walls: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None) -> None:
        self.radio = radio
        self.dt = float(dt)
        self.rng = rng
        self.seed = int(seed)
        self.overrides = Overrides(radio.links or ())
        self._ge = _loss_model(radio.loss) == "gilbert_elliott" or any(
            _loss_model(o.get("loss")) == "gilbert_elliott" for o in self.overrides.by_pair.values() if "loss" in o)
        self._number: dict[str, int] = {}
        self._codes = np.empty(0, dtype=np.int64)  # in-range pairs of the last tick, (i << 32) | j
        self._bad = np.empty(0, dtype=bool)
        prop = radio.propagation
        self.range = float(radio.range)
        self._walls = walls if prop is not None and prop.wall_loss > 0 else None
        if prop is not None:
            self.tx_dbm = 10.0 * math.log10(prop.tx_power)
            self.range = min(self.range, _cutoff(prop, self.tx_dbm))
            self.rho = radio_rho(prop, self.dt)
        # shadowing of the links seen so far: code -> (tick last drawn, value in dB)
        self._shadow_codes = np.empty(0, dtype=np.int64)
        self._shadow_tick = np.empty(0, dtype=np.int64)
        self._shadow = np.empty(0, dtype=float)

    def numbers(self, ids: Sequence[str]) -> np.ndarray:
        """Each agent's link number (given at its first sight, never reused): (N,) int64."""
        for agent in ids:
            self._number.setdefault(agent, len(self._number))
        return np.array([self._number[a] for a in ids], dtype=np.int64)

    def step(self, tick: int, ids: Sequence[str], positions: np.ndarray) -> LinkTable:
        """Advance the link state to ``tick`` and return its link table for the agents ``ids``
        at their true positions (N, 2)."""
        ids = tuple(ids)
        positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        pairs = in_range_pairs(positions, self.range)
        number = self.numbers(ids)
        codes = (number[pairs[:, 0]] << 32) | number[pairs[:, 1]]
        labels = partition_labels(self.radio.partitions, ids, tick, self.dt)
        params = self._link_params(ids, pairs)
        bad = self._step_ge(codes, params) if self._ge else None
        table = link_table(positions, ids, self.radio, bad=bad, labels=labels, pairs=pairs)
        if params is not None:
            self._apply(table, params, bad)
        table.distance = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
        if self.radio.propagation is not None:
            table.snr = self._snr(tick, table, number, positions)
        return table

    # -- per-link overrides

    def _link_params(self, ids: tuple[str, ...], pairs: np.ndarray) -> dict[str, Any] | None:
        """Per pair (M,): the loss model, latency and duplication that hold on it, where an
        override names it (None: no override names any link)."""
        if not self.overrides.by_pair:
            return None
        found = [(m, self.overrides.by_pair.get((ids[int(i)], ids[int(j)])))
                 for m, (i, j) in enumerate(pairs.tolist())]
        found = [(m, o) for m, o in found if o]
        return {"rows": found} if found else None

    def _step_ge(self, codes: np.ndarray, params: dict[str, Any] | None) -> np.ndarray:
        """One tick of every in-range link's Gilbert–Elliott chain (its own parameters where an
        override gives it a GE model of its own); a link entering range starts stationary."""
        if params is not None:
            params["loss_by_m"] = {m: o["loss"] for m, o in params["rows"] if "loss" in o}
        p_gb = np.zeros(len(codes))
        p_bg = np.zeros(len(codes))
        if _loss_model(self.radio.loss) == "gilbert_elliott":
            p_gb[:], p_bg[:] = self.radio.loss.p_gb, self.radio.loss.p_bg
        if params is not None:
            for m, loss in params["loss_by_m"].items():
                ge = _loss_model(loss) == "gilbert_elliott"
                p_gb[m], p_bg[m] = (loss.p_gb, loss.p_bg) if ge else (0.0, 0.0)
        position = np.searchsorted(self._codes, codes)
        known = position < len(self._codes)
        known[known] = self._codes[position[known]] == codes[known]
        was_bad = np.zeros(len(codes), dtype=bool)
        was_bad[known] = self._bad[position[known]]
        u = self.rng.random(len(codes))
        total = p_gb + p_bg
        stationary = np.divide(p_gb, total, out=np.zeros(len(codes)), where=total > 0)
        bad = np.where(known, _transition(was_bad, u, p_gb, p_bg), u < stationary)
        order = np.argsort(codes, kind="stable")
        self._codes, self._bad = codes[order], bad[order]
        return bad

    def _apply(self, table: LinkTable, params: dict[str, Any], bad: np.ndarray | None) -> None:
        """Write the overrides' loss, latency and duplication into ``table``'s arrays."""
        latency = np.array(table.latency)
        duplicate = np.array(table.duplicate)
        loss, burst = table.loss.copy(), table.burst.copy()
        for m, o in params["rows"]:
            if "loss" in o:
                model = _loss_model(o["loss"])
                if model == "gilbert_elliott":
                    burst[m] = bool(bad[m]) if bad is not None else False
                    loss[m] = o["loss"].loss_bad if burst[m] else o["loss"].loss_good
                else:
                    burst[m] = False
                    loss[m] = float(o["loss"].p) if model == "bernoulli" else 0.0
            if "latency" in o:
                latency[m] = o["latency"]
            if "duplicate" in o:
                duplicate[m] = o["duplicate"]
        table.loss, table.burst, table.latency, table.duplicate = loss, burst, latency, duplicate

    # -- propagation

    def _snr(self, tick: int, table: LinkTable, number: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Each link's SNR (dB) this tick (class docstring)."""
        prop = self.radio.propagation
        a, b = number[table.src], number[table.dst]
        if prop.reciprocal:
            a, b = np.minimum(a, b), np.maximum(a, b)
        shadow = self._shadowing(tick, (a << 32) | b) if prop.shadowing > 0 else 0.0
        walls = 0.0
        if self._walls is not None:
            walls = prop.wall_loss * self._walls(positions[table.src], positions[table.dst])
        return models.snr_db(table.distance, self.tx_dbm, prop.exponent, prop.reference_loss,
                            prop.reference_distance, prop.noise_floor, shadow, walls)

    def _shadowing(self, tick: int, codes: np.ndarray) -> np.ndarray:
        """The Gauss–Markov shadowing (dB) of the links ``codes`` (M,) at ``tick``."""
        prop = self.radio.propagation
        w = models.counter_normals(self.seed, codes.astype(np.uint64), tick, SHADOWING_STREAM)
        unique, first = np.unique(codes, return_index=True)  # a reciprocal link appears twice
        position = np.searchsorted(self._shadow_codes, unique)
        known = position < len(self._shadow_codes)
        known[known] = self._shadow_codes[position[known]] == unique[known]
        previous = np.full(len(unique), np.nan)
        gap = np.ones(len(unique))
        previous[known] = self._shadow[position[known]]
        gap[known] = tick - self._shadow_tick[position[known]]
        value = models.shadowing_step(previous, w[first], self.rho ** gap, prop.shadowing)
        # keep every link ever seen (24 bytes each): one that leaves range resumes its series when
        # it comes back, whatever happened to the others meanwhile
        self._shadow[position[known]] = value[known]
        self._shadow_tick[position[known]] = tick
        fresh = ~known
        if fresh.any():  # sorted insertion: unique is sorted, so the positions are too
            at = position[fresh]
            self._shadow_codes = np.insert(self._shadow_codes, at, unique[fresh])
            self._shadow_tick = np.insert(self._shadow_tick, at, tick)
            self._shadow = np.insert(self._shadow, at, value[fresh])
        return value[np.searchsorted(unique, codes)]


def _cutoff(prop: Any, tx_dbm: float) -> float:
    """The distance beyond which no message gets through (:func:`bus.radio.cutoff_distance`)."""
    return models.cutoff_distance(prop.curve, tx_dbm, prop.exponent, prop.reference_loss, prop.reference_distance,
                                 prop.noise_floor, prop.shadowing, CUTOFF_BITS, snr50_db=prop.snr50,
                                 slope_db=prop.slope, reference_bits=prop.reference_bits)


def radio_rho(prop: Any, dt: float) -> float:
    """One tick's correlation of the shadowing, ``exp(-dt / decorrelation)``."""
    return models.shadowing_correlation(dt, prop.decorrelation)
