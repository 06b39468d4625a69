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
4. ``u_loss < loss`` -> dropped, ``"burst"`` if the link is in the Gilbert–Elliott bad state
   else ``"loss"``;
5. else delivered, ``copies = 2`` if ``u_dup < duplicate`` else 1, and
   ``deliver_tick_offset = latency``: ticks after the earliest tick the lockstep allows (the
   tick at which the receiver takes the decision); ``corrupt`` (a ``corrupt`` fault) when the
   link damages what it carries (:func:`corrupted` gives the bytes that arrive).

The scenario's ``radio`` section (:class:`agents.scenario.Radio`) parametrizes the world side;
this module reads it by attribute.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import msgspec
import numpy as np
from scipy.spatial import cKDTree

if TYPE_CHECKING:  # the scenario schema, for type hints only
    from agents.scenario import Partition, Radio

OUT_OF_RANGE_REASON = "out_of_range"
PARTITION_REASON = "partition"
LOSS_REASON = "loss"
BURST_REASON = "burst"
JAM_REASON = "jam"
#: Every drop reason :func:`decide` can give.
REASONS = (OUT_OF_RANGE_REASON, PARTITION_REASON, JAM_REASON, LOSS_REASON, BURST_REASON)


class Link(msgspec.Struct, frozen=True, kw_only=True, omit_defaults=True):
    """What receiver r knows about sender s at one tick (one entry of r's link-table row).

    ``loss``: this tick's drop probability (Bernoulli ``p``, or the Gilbert–Elliott state's
    ``loss_good`` / ``loss_bad``); ``burst``: the link is in the GE bad state; ``latency``:
    extra ticks before delivery; ``duplicate``: probability a delivered message arrives twice;
    ``jammed`` / ``corrupt``: a scripted fault holds on the link (module rules 3 and 5).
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


def message_uniforms(run_seed: int, src: str, dst: str, seq: int) -> tuple[float, float]:
    """The two uniforms in [0, 1) of one (message, receiver): ``(u_loss, u_dup)``."""
    words = np.random.SeedSequence(message_entropy(run_seed, src, dst, seq)).generate_state(2, np.uint64)
    return float(words[0] >> np.uint64(11)) * 2.0**-53, float(words[1] >> np.uint64(11)) * 2.0**-53


def decide(run_seed: int, src: str, dst: str, seq: int, link: Link) -> Decision:
    """Deliver or drop message ``seq`` of ``src`` at receiver ``dst`` over ``link`` (module rules).

    A pure function of its arguments: the same in every process, any arrival order.
    """
    if not link.in_range:
        return _DROPPED[OUT_OF_RANGE_REASON]
    if link.partitioned:
        return _DROPPED[PARTITION_REASON]
    if link.jammed:
        return _DROPPED[JAM_REASON]
    if link.loss <= 0.0 and link.duplicate <= 0.0:
        return Decision(True, None, 1, link.latency, link.corrupt)  # nothing random left to decide
    u_loss, u_dup = message_uniforms(run_seed, src, dst, seq)
    if u_loss < link.loss:
        return _DROPPED[BURST_REASON if link.burst else LOSS_REASON]
    return Decision(True, None, 2 if u_dup < link.duplicate else 1, link.latency, link.corrupt)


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
    ``partitioned``, ``burst`` (M,) bool; ``loss`` (M,) float; ``latency`` and ``duplicate``
    are the same for every link.
    """

    def __init__(
        self,
        ids: Sequence[str],
        src: np.ndarray,
        dst: np.ndarray,
        partitioned: np.ndarray,
        loss: np.ndarray,
        burst: np.ndarray,
        latency: int,
        duplicate: float,
    ) -> None:
        self.ids = tuple(ids)
        self.index = {agent: i for i, agent in enumerate(self.ids)}
        self.src, self.dst = src, dst
        self.partitioned, self.loss, self.burst = partitioned, loss, burst
        self.latency, self.duplicate = latency, duplicate
        #: (M,) bool: links a scripted fault jams or corrupts this tick (:meth:`mark`).
        self.jammed = np.zeros(len(src), dtype=bool)
        self.corrupt = np.zeros(len(src), dtype=bool)
        self._bounds = np.searchsorted(dst, np.arange(len(self.ids) + 1))
        self._by_sender: tuple[np.ndarray, np.ndarray] | None = None

    def __getitem__(self, receiver: str) -> Row:
        """Receiver's row (senders in range only, in ``ids`` order); KeyError for an unknown id."""
        j = self.index[receiver]
        lo, hi = self._bounds[j], self._bounds[j + 1]
        return Row(
            (
                self.ids[int(self.src[m])],
                Link(
                    in_range=True,
                    partitioned=bool(self.partitioned[m]),
                    loss=float(self.loss[m]),
                    burst=bool(self.burst[m]),
                    latency=self.latency,
                    duplicate=self.duplicate,
                    jammed=bool(self.jammed[m]),
                    corrupt=bool(self.corrupt[m]),
                ),
            )
            for m in range(lo, hi)
        )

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
    """The link table of one tick from true positions (N, 2) and the radio parameters.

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


class LinkModel:
    """The world's link state across ticks: call :meth:`step` once per tick, in tick order.

    Holds the Gilbert–Elliott state of each directed in-range link, keyed by the pair of agent
    ids (each id gets a number the first time it is seen, never reused), so agents may join and
    leave between ticks. ``rng`` is the world's generator (its draws depend only on the
    positions and the agent set, so they are reproducible).
    """

    def __init__(self, radio: Radio, dt: float, rng: np.random.Generator) -> None:
        self.radio = radio
        self.dt = float(dt)
        self.rng = rng
        self._ge = _loss_model(radio.loss) == "gilbert_elliott"
        self._number: dict[str, int] = {}
        self._codes = np.empty(0, dtype=np.int64)  # in-range pairs of the last tick, (i << 32) | j
        self._bad = np.empty(0, dtype=bool)

    def step(self, tick: int, ids: Sequence[str], positions: np.ndarray) -> LinkTable:
        """Advance the link state to ``tick`` and return its link table for the agents ``ids``
        at their true positions (N, 2)."""
        ids = tuple(ids)
        pairs = in_range_pairs(positions, self.radio.range)
        bad = None
        if self._ge:
            for agent in ids:
                self._number.setdefault(agent, len(self._number))
            number = np.array([self._number[a] for a in ids], dtype=np.int64)
            codes = (number[pairs[:, 0]] << 32) | number[pairs[:, 1]]
            position = np.searchsorted(self._codes, codes)
            known = position < len(self._codes)
            known[known] = self._codes[position[known]] == codes[known]
            was_bad = np.zeros(len(codes), dtype=bool)
            was_bad[known] = self._bad[position[known]]
            loss = self.radio.loss
            u = self.rng.random(len(codes))
            bad = np.where(
                known,
                _transition(was_bad, u, loss.p_gb, loss.p_bg),
                u < stationary_bad(loss.p_gb, loss.p_bg),
            )
            order = np.argsort(codes, kind="stable")
            self._codes, self._bad = codes[order], bad[order]
        labels = partition_labels(self.radio.partitions, ids, tick, self.dt)
        return link_table(positions, ids, self.radio, bad=bad, labels=labels, pairs=pairs)
