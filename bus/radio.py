"""Physical radio models, pure and vectorized: numpy in, numpy out; no I/O, no global state, no clock.

What is here (the world and :mod:`bus.channel` compose it):

- **Counter-based randomness** — :func:`splitmix64`, :func:`link_code`, :func:`counter_uniforms`,
  :func:`counter_normals`. A draw is a pure function of ``(seed, link code, tick, stream)``:
  there is no RNG stream to share, so one link's value never depends on which other links exist,
  in which order they are listed, or which process computes it.
- **Propagation** — :func:`path_loss_db` (log-distance), :func:`snr_db`.
- **Packet errors** — :func:`ber_bpsk`, :func:`per_bpsk`, :func:`per_logistic`,
  :func:`packet_error_rate`, and :func:`cutoff_distance` (the range beyond which no message can
  get through, for the world's KD-tree).
- **Shadowing correlated in time** — :func:`shadowing_correlation`, :func:`shadowing_step`
  (Gudmundson's exponential autocorrelation as a Gauss–Markov AR(1) process).
- **Capacity and queueing** — :class:`SenderQueue`, :func:`queue_delays` (one sender's bounded
  FIFO served at ``bits_per_tick``).
- **Latency jitter** — :func:`jitter_ticks`; **collisions** — :func:`collision_probability`.
- **Energy** (thesis Appendix A) — :func:`tx_energy`, :func:`rx_energy` and the constants
  :data:`GAMMA`, :data:`BETA`, :data:`ETA`.

Units: distances in metres, powers in dBm, gains and losses in dB, sizes in bits, time in ticks
(or seconds where a name says so), energy in joules. Array arguments broadcast against each
other; every public function raises :class:`ValueError` naming the argument on a bad value.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np
from scipy.special import erfc

# --------------------------------------------------------------------------- validation


def _values(name: str, x, dtype=float) -> np.ndarray:
    """``x`` as an array of ``dtype``; NaN is never a valid radio quantity."""
    try:
        a = np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not numeric ({exc})") from None
    if a.dtype.kind == "f" and np.isnan(a).any():
        raise ValueError(f"{name}: NaN")
    return a


def _finite(name: str, x) -> np.ndarray:
    a = _values(name, x)
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: must be finite, got {_show(a)}")
    return a


def _nonnegative(name: str, x) -> np.ndarray:
    """>= 0; +inf allowed (an infinitely far receiver, a frozen process)."""
    a = _values(name, x)
    if (a < 0).any():
        raise ValueError(f"{name}: must be >= 0, got {_show(a)}")
    return a


def _positive(name: str, x, finite: bool = True) -> np.ndarray:
    a = _values(name, x)
    if not (a > 0).all() or (finite and not np.isfinite(a).all()):
        raise ValueError(f"{name}: must be > 0{' and finite' if finite else ''}, got {_show(a)}")
    return a


def _probability(name: str, x) -> np.ndarray:
    a = _values(name, x)
    if ((a < 0) | (a > 1)).any():
        raise ValueError(f"{name}: must be a probability in [0, 1], got {_show(a)}")
    return a


def _unit_interval(name: str, x) -> np.ndarray:
    """A uniform variate: in [0, 1), as :func:`counter_uniforms` gives."""
    a = _values(name, x)
    if ((a < 0) | (a >= 1)).any():
        raise ValueError(f"{name}: must lie in [0, 1), got {_show(a)}")
    return a


def _int_scalar(name: str, x, low: int = 0, high: int | None = None) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise ValueError(f"{name}: must be an integer, got {x!r}")
    x = int(x)
    if x < low or (high is not None and x >= high):
        raise ValueError(f"{name}: must lie in [{low}, {high if high is not None else 'inf'}), got {x}")
    return x


def _show(a: np.ndarray) -> str:
    """The offending values, briefly (an error message must not print 10^4 numbers)."""
    flat = a.ravel()
    return repr(flat[0].item()) if flat.size == 1 else f"array of {flat.size} (min {flat.min()!r}, max {flat.max()!r})"


# --------------------------------------------------------------------------- counter-based randomness

_MASK64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15  # 2^64 / phi: SplitMix64's increment (Steele, Lea & Flood 2014)
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 (Steele, Lea & Flood, OOPSLA 2014; Vigna's ``splitmix64.c``) of each word.

    uint64 (M,) -> uint64 (M,): the generator's output for state ``x``, i.e. the golden-ratio
    increment then the finalizer ``z ^= z >> 30; z *= 0xBF58476D1CE4E5B9; z ^= z >> 27;
    z *= 0x94D049BB133111EB; z ^= z >> 31``. The increment keeps 0 from mapping to 0
    (``splitmix64(0) == 0xE220A8397B1DCDAF``, the first output of ``splitmix64.c`` seeded with 0).
    A bijection of the 64-bit words, so distinct inputs never collide. Arithmetic wraps modulo
    2^64, as the algorithm intends.
    """
    z = np.asarray(x, dtype=np.uint64)
    with np.errstate(over="ignore"):  # wrapping multiplication is the algorithm, not an accident
        z = z + np.uint64(_GOLDEN)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(_M1)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(_M2)
        return z ^ (z >> np.uint64(31))


def _splitmix64_int(x: int) -> int:
    """:func:`splitmix64` of one Python int (for the scalar key: no numpy scalar overhead)."""
    z = (x + _GOLDEN) & _MASK64
    z = ((z ^ (z >> 30)) * _M1) & _MASK64
    z = ((z ^ (z >> 27)) * _M2) & _MASK64
    return z ^ (z >> 31)


def link_code(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 64-bit code of directed links: int (M,) sender and receiver numbers -> uint64 (M,)
    ``(src << 32) | dst``. Agent numbers must lie in [0, 2^32); (a, b) and (b, a) differ."""
    s = np.asarray(src)
    d = np.asarray(dst)
    for name, a in (("src", s), ("dst", d)):
        if a.dtype.kind not in "iu" and not (a.dtype.kind == "f" and np.array_equal(a, np.floor(a))):
            raise ValueError(f"{name}: agent numbers must be integers, got dtype {a.dtype}")
        if a.size and (a.min() < 0 or a.max() >= 2**32):
            raise ValueError(f"{name}: agent numbers must lie in [0, 2^32), got {_show(a)}")
    s, d = np.broadcast_arrays(s.astype(np.uint64), d.astype(np.uint64))
    return (s << np.uint64(32)) | d


def _key(seed: int, tick: int, stream: int) -> int:
    """One 64-bit word from (seed, tick, stream): chained splitmix64, each stage a bijection of
    the previous word XOR the next input, so for a fixed seed distinct ticks give distinct keys,
    and for a fixed (seed, tick) distinct streams do."""
    k = _splitmix64_int(seed)
    k = _splitmix64_int(k ^ tick)
    return _splitmix64_int(k ^ stream)


def _words(seed: int, codes: np.ndarray, tick: int, stream: int) -> np.ndarray:
    seed = _int_scalar("seed", seed, 0, 2**64)
    tick = _int_scalar("tick", tick, 0, 2**64)
    stream = _int_scalar("stream", stream, 0, 2**64)
    c = np.asarray(codes)
    if c.dtype.kind not in "iu":
        raise ValueError(f"codes: must be integer link codes (link_code), got dtype {c.dtype}")
    if c.dtype.kind == "i" and c.size and c.min() < 0:
        raise ValueError(f"codes: must be >= 0, got {_show(c)}")
    k = _key(seed, tick, stream)
    # Two rounds: link codes differ in few, structured bits ((src << 32) | dst), and one
    # round of the finalizer does not quite avalanche such differences; the second round,
    # keyed again, makes neighbouring codes' outputs look independent.
    h = splitmix64(c.astype(np.uint64) ^ np.uint64(k))
    return splitmix64(h ^ np.uint64(_splitmix64_int(k ^ _GOLDEN)))


def counter_uniforms(seed: int, codes: np.ndarray, tick: int, stream: int) -> np.ndarray:
    """Uniforms in [0, 1), one per link: float64 (M,) from uint64 link codes (M,).

    ``u = (w >> 11) * 2^-53`` for the word ``w`` of ``splitmix64`` applied twice to the code
    XOR a key hashed from ``(seed, tick, stream)`` (all ints >= 0, < 2^64): 53 random bits, the
    full float64 mantissa, so ``u`` takes every multiple of 2^-53 in [0, 1) and never 1.
    The same arguments give the same value in any process; changing, adding or removing other
    links changes nothing for this one. Use one ``stream`` per purpose (loss, duplicate,
    jitter, ...) so the purposes are independent of each other.
    """
    w = _words(seed, codes, tick, stream)
    return (w >> np.uint64(11)).astype(np.float64) * 2.0**-53


def counter_normals(seed: int, codes: np.ndarray, tick: int, stream: int) -> np.ndarray:
    """Standard normals N(0, 1), one per link: float64 (M,) (Box & Muller 1958).

    ``z = sqrt(-2 ln(1 - u1)) cos(2 pi u2)`` with ``u1``, ``u2`` the :func:`counter_uniforms` of
    streams ``2 stream`` and ``2 stream + 1``; ``1 - u1`` lies in (0, 1], so the log is never
    of 0 (|z| <= sqrt(2 * 53 ln 2) ~ 8.6, a tail cut far below any test's resolution).
    """
    stream = _int_scalar("stream", stream, 0, 2**63)  # 2 stream + 1 must stay a 64-bit word
    u1 = counter_uniforms(seed, codes, tick, 2 * stream)
    u2 = counter_uniforms(seed, codes, tick, 2 * stream + 1)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)


# --------------------------------------------------------------------------- propagation


def path_loss_db(distance, exponent: float, reference_loss_db: float, reference_distance: float) -> np.ndarray:
    """Log-distance path loss (dB), shape of ``distance`` broadcast with the parameters.

    ``PL(d) = PL(d0) + 10 n log10(max(d, d0) / d0)`` (Rappaport, *Wireless Communications*,
    2nd ed., eq. 4.68). The model only holds in the far field, so distances below the
    reference distance ``d0`` clamp to ``d0``: a receiver closer than ``d0`` (or at the
    sender, d = 0) sees ``PL(d0)``, never a gain. ``distance`` (m) >= 0, +inf allowed (-> +inf
    loss); ``exponent`` n > 0 (2 in free space, 2.7–5 in buildings); ``reference_loss_db``
    finite; ``reference_distance`` d0 (m) > 0.
    """
    d = _nonnegative("distance", distance)
    n = _positive("exponent", exponent)
    pl0 = _finite("reference_loss_db", reference_loss_db)
    d0 = _positive("reference_distance", reference_distance)
    with np.errstate(divide="ignore"):
        return pl0 + 10.0 * n * np.log10(np.maximum(d, d0) / d0)


def snr_db(
    distance,
    tx_power_dbm,
    exponent,
    reference_loss_db,
    reference_distance,
    noise_floor_dbm,
    shadowing_db=0.0,
    attenuation_db=0.0,
) -> np.ndarray:
    """Signal-to-noise ratio (dB) at the receiver, broadcast shape of the arguments.

    ``P_rx = P_tx - PL(d) - shadowing - attenuation`` (dBm), ``SNR = P_rx - noise floor`` (dB),
    PL from :func:`path_loss_db`. Sign convention: ``shadowing_db`` is an extra *loss* — a
    positive value is a fade, a negative one a favourable (constructive) deviation; it is a
    zero-mean Gaussian in dB (log-normal shadowing, Rappaport eq. 4.69a), e.g.
    ``sigma * counter_normals(...)`` or :func:`shadowing_step`. ``attenuation_db`` >= 0 is a
    deterministic extra loss (walls, obstacles, a jammer's raised floor as an equivalent).
    """
    pl = path_loss_db(distance, exponent, reference_loss_db, reference_distance)
    p_tx = _finite("tx_power_dbm", tx_power_dbm)
    noise = _finite("noise_floor_dbm", noise_floor_dbm)
    shadow = _finite("shadowing_db", shadowing_db)
    att = _nonnegative("attenuation_db", attenuation_db)
    return p_tx - pl - shadow - att - noise


# --------------------------------------------------------------------------- packet errors

#: Logistic curve defaults: fitted to :func:`per_bpsk` at 1024 bits (a 128-byte frame; its 50 %
#: point, and its 10 %–90 % width = 2 ln 9 slope), so both curves agree at the reference size.
DEFAULT_SNR50_DB = 7.1
DEFAULT_SLOPE_DB = 0.53
DEFAULT_REFERENCE_BITS = 1024

CURVES = ("bpsk", "logistic")


def _snr(snr_db) -> np.ndarray:
    """SNR in dB: any value but NaN (-inf: no signal at all, +inf: no noise)."""
    return _values("snr_db", snr_db)


def ber_bpsk(snr_db) -> np.ndarray:
    """Bit error rate of coherent BPSK in AWGN (Proakis, *Digital Communications*, eq. 5.2-5):
    ``Q(sqrt(2 Eb/N0)) = 0.5 erfc(sqrt(Eb/N0))``, shape of ``snr_db``.

    One bit per symbol and a matched filter, so Eb/N0 is taken equal to the SNR:
    ``Eb/N0 = 10^(snr_db / 10)``. In [0, 0.5]; -inf dB gives 0.5 (a coin toss), +inf gives 0.
    """
    snr = _snr(snr_db)
    with np.errstate(over="ignore"):  # above ~3000 dB the linear SNR is inf: BER 0, as it should
        return 0.5 * erfc(np.sqrt(np.power(10.0, snr / 10.0)))


def _bits(bits) -> np.ndarray:
    return _positive("bits", bits)


def per_bpsk(snr_db, bits) -> np.ndarray:
    """Packet error rate of ``bits`` independent BPSK bits, no coding: ``1 - (1 - BER)^bits``.

    Computed as ``-expm1(bits * log1p(-BER))``: the naive form rounds ``1 - BER`` to 1 for
    BER < 1e-16 and reports PER = 0 for any message size; this one keeps ``bits * BER``.
    ``bits`` > 0 (any real: a mean size is allowed); broadcast shape of the arguments.
    """
    b = _bits(bits)
    return -np.expm1(b * np.log1p(-ber_bpsk(snr_db)))


def per_logistic(snr_db, bits, snr50_db: float, slope_db: float, reference_bits: int) -> np.ndarray:
    """An empirical (fitted) packet error curve: logistic in SNR, shape of the arguments.

    At ``reference_bits``: ``PER_ref = 1 / (1 + exp((snr - snr50) / slope))`` (0.5 at
    ``snr50_db``; ``slope_db`` > 0 sets the width of the transitional region, 10 %–90 % in
    ``2 ln 9 slope``; cf. Zuniga & Krishnamachari, SECON 2004, for such measured curves). For
    other sizes the per-bit success probability is kept, so
    ``PER_L = 1 - (1 - PER_ref)^(L / reference_bits)``. Computed in logs,
    ``log(1 - PER_ref) = -log(1 + exp(-x))`` with ``x = (snr - snr50) / slope`` via ``logaddexp``,
    and ``PER_L = -expm1((L / ref) log(1 - PER_ref))``: stable for tiny PER and huge L.
    """
    snr = _snr(snr_db)
    b = _bits(bits)
    s50 = _finite("snr50_db", snr50_db)
    slope = _positive("slope_db", slope_db)
    ref = _positive("reference_bits", reference_bits)
    with np.errstate(invalid="ignore"):  # inf - inf cannot occur: snr50 is finite
        x = (snr - s50) / slope
    log_success = -np.logaddexp(0.0, -x)  # log(1 - PER_ref), <= 0
    return -np.expm1((b / ref) * log_success)


def packet_error_rate(
    curve: str,
    snr_db,
    bits,
    *,
    snr50_db: float = DEFAULT_SNR50_DB,
    slope_db: float = DEFAULT_SLOPE_DB,
    reference_bits: int = DEFAULT_REFERENCE_BITS,
) -> np.ndarray:
    """PER by name: ``curve`` ``"bpsk"`` (:func:`per_bpsk`; the logistic arguments are ignored)
    or ``"logistic"`` (:func:`per_logistic` with them). ValueError naming ``curve`` otherwise."""
    if curve == "bpsk":
        return per_bpsk(snr_db, bits)
    if curve == "logistic":
        return per_logistic(snr_db, bits, snr50_db, slope_db, reference_bits)
    raise ValueError(f"curve: must be one of {CURVES}, got {curve!r}")


#: :func:`cutoff_distance`'s relative tolerance: the returned distance d_c satisfies
#: PER(d_c) >= per_floor and PER(d_c (1 - CUTOFF_RTOL)) < per_floor (when d_c > d0).
CUTOFF_RTOL = 1e-9


def cutoff_distance(
    curve,
    tx_power_dbm,
    exponent,
    reference_loss_db,
    reference_distance,
    noise_floor_dbm,
    shadowing_sigma_db,
    bits,
    *,
    margin_sigmas=6.0,
    per_floor=1 - 1e-9,
    **curve_args,
) -> float:
    """The radio range (m): beyond it no message of ``bits`` bits gets through, even favoured.

    The smallest distance ``d_c`` such that for every ``d >= d_c`` the PER with a favourable
    shadowing deviation of ``margin_sigmas`` standard deviations (``shadowing_db =
    -margin_sigmas * shadowing_sigma_db`` in :func:`snr_db`; no attenuation, which could only
    shorten the range) is ``>= per_floor``. A KD-tree query at ``d_c`` then drops only links
    that would lose the message with probability >= ``per_floor`` (for a Gaussian, a fade
    beyond 6 sigma has probability ~1e-9).

    PER is non-decreasing in distance, so the set is ``[d_c, inf)``; ``d_c`` is found by
    doubling from ``d0`` then bisection, to the relative tolerance :data:`CUTOFF_RTOL`,
    returning the upper end (so ``PER(d_c) >= per_floor`` holds exactly as evaluated).
    Returns 0.0 when even at ``d0`` (and closer: the path loss clamps there) the PER reaches
    the floor, and ``math.inf`` when it never does (the BPSK curve tends to ``1 - 2^-bits``,
    below a floor near 1 for very short messages). ``curve_args`` go to
    :func:`packet_error_rate` (``snr50_db``, ``slope_db``, ``reference_bits``).
    """
    sigma = float(_nonnegative("shadowing_sigma_db", shadowing_sigma_db))
    margin = float(_nonnegative("margin_sigmas", margin_sigmas))
    if not math.isfinite(sigma * margin):
        raise ValueError(f"shadowing_sigma_db * margin_sigmas must be finite, got {sigma} * {margin}")
    floor = float(_probability("per_floor", per_floor))
    if floor <= 0.0:
        raise ValueError(f"per_floor: must be > 0, got {floor}")
    d0 = float(_positive("reference_distance", reference_distance))
    unknown = set(curve_args) - {"snr50_db", "slope_db", "reference_bits"}
    if unknown:
        raise ValueError(f"curve_args: unknown argument(s) {sorted(unknown)}")

    def per(d: float) -> float:
        snr = snr_db(d, tx_power_dbm, exponent, reference_loss_db, d0, noise_floor_dbm, -margin * sigma)
        return float(packet_error_rate(curve, snr, bits, **curve_args))

    if per(d0) >= floor:
        return 0.0
    if float(packet_error_rate(curve, -math.inf, bits, **curve_args)) < floor:
        return math.inf  # the curve's supremum (no signal at all) stays below the floor
    lo, hi = d0, 2.0 * d0
    while per(hi) < floor:  # PER(lo) < floor <= PER(hi) once this ends
        lo, hi = hi, 2.0 * hi
        if not math.isfinite(hi):
            return math.inf  # only reached in the limit: no finite distance does it
    while hi - lo > CUTOFF_RTOL * hi:
        mid = 0.5 * (lo + hi)
        if per(mid) >= floor:
            hi = mid
        else:
            lo = mid
    return hi


# --------------------------------------------------------------------------- shadowing in time


def shadowing_correlation(dt: float, decorrelation_time: float) -> float:
    """Correlation of a link's shadowing one tick apart: ``rho = exp(-dt / tau)``.

    Gudmundson (Electronics Letters 27(23), 1991) measured an exponential autocorrelation
    ``R(delta) = sigma^2 exp(-|delta| / d_corr)`` in distance; for a link whose geometry changes at
    a steady rate it is exponential in time, with ``tau = d_corr / speed``. ``dt`` (s) > 0 is
    the tick; ``decorrelation_time`` tau (s) >= 0: 0 -> 0 (independent each tick), +inf -> 1
    (frozen for the link's life).
    """
    dt = float(_positive("dt", dt))
    tau = float(_nonnegative("decorrelation_time", decorrelation_time))
    if tau == 0.0:
        return 0.0
    return math.exp(-dt / tau)  # tau = inf -> exp(-0) = 1


def shadowing_step(previous_db: np.ndarray | None, innovations: np.ndarray, rho: float, sigma_db: float) -> np.ndarray:
    """One tick of the Gauss–Markov (AR(1)) shadowing of each link (dB), shape of ``innovations``.

    ``previous_db`` None (every link just entered range) -> ``sigma w``: a draw from the
    stationary law N(0, sigma^2), so a new link needs no warm-up. Otherwise
    ``rho prev + sigma sqrt(1 - rho^2) w``, which keeps the variance sigma^2 and gives the
    lag-k autocorrelation ``rho^k`` (= Gudmundson's ``exp(-k dt / tau)`` with ``rho`` from
    :func:`shadowing_correlation`). NaN entries of ``previous_db`` mark individual links that
    just entered range: they get the stationary draw too. ``innovations`` w: N(0, 1) per link,
    e.g. :func:`counter_normals` (so the series of one link is a pure function of seed and link);
    ``rho`` in [0, 1], one value or one per link (a link seen again after g ticks steps by rho^g:
    the process sampled g ticks apart); ``sigma_db`` >= 0, finite.
    """
    w = _finite("innovations", innovations)
    rho = _probability("rho", rho)  # one for all links, or one per link (a link back after g ticks: rho^g)
    sigma = float(_finite("sigma_db", sigma_db))
    if sigma < 0:
        raise ValueError(f"sigma_db: must be >= 0, got {sigma}")
    fresh = sigma * w
    if previous_db is None:
        return fresh
    prev = np.asarray(previous_db, dtype=float)
    if prev.shape != w.shape:
        raise ValueError(f"previous_db: shape {prev.shape} differs from innovations' {w.shape}")
    if np.isinf(prev).any():
        raise ValueError("previous_db: must be finite (or NaN for a new link)")
    stepped = rho * prev + sigma * np.sqrt(1.0 - rho * rho) * w
    return np.where(np.isnan(prev), fresh, stepped)


# --------------------------------------------------------------------------- capacity and queueing


class SenderQueue:
    """One sender's radio: a FIFO served at ``bits_per_tick``, with room for ``queue_limit``
    messages waiting behind the one in service.

    Conventions (exact integer arithmetic, no per-tick stepping):

    - A message offered at tick t arrives at the start of tick t and may be served during
      tick t. The server is a fluid, work-conserving FIFO: tick t serves the bits
      ``[t C, (t + 1) C)`` of its cumulative schedule (C = ``bits_per_tick``), crossing message
      boundaries within a tick. A message leaves in the tick in which its last bit is served:
      its delay is that tick minus t (0 = leaves in the tick it was offered; a message of
      ``L`` bits offered to an idle radio has delay ``ceil(L / C) - 1``).
    - In the system at an arrival: the accepted messages not yet gone (leaving at tick >= t),
      including the ones offered earlier in the same tick. The oldest of them is *in service*
      (it gets this tick's bits first); the others are *waiting*. An arrival is dropped
      (delay -1) when ``queue_limit`` messages are already waiting, i.e. when the system holds
      ``queue_limit + 1``. So ``queue_limit = 0`` is no buffer at all: only an idle radio
      accepts. ``queue_limit=None``: unbounded.
    - Ticks never go back; ticks without a call drain the queue all the same (the state is the
      schedule's end, so an idle stretch needs no call).
    """

    def __init__(self, bits_per_tick: int, queue_limit: int | None):
        self.bits_per_tick = _int_scalar("bits_per_tick", bits_per_tick, 1)
        self.queue_limit = None if queue_limit is None else _int_scalar("queue_limit", queue_limit, 0)
        self._end = 0  # where the schedule's last accepted bit ends (bits since tick 0's start)
        self._leaving: deque[int] = deque()  # departure ticks of accepted messages, oldest first
        self.last_tick: int | None = None

    def offer(self, tick: int, sizes_bits: Sequence[int]) -> list[int]:
        """The messages the sender hands to its radio at ``tick``, in order: their queue delays
        in ticks (0 = leaves in this tick), -1 for a message dropped because the queue was full
        on its arrival (class docstring). ``tick`` >= 0 and >= the last call's; sizes > 0."""
        tick = _int_scalar("tick", tick, 0)
        if self.last_tick is not None and tick < self.last_tick:
            raise ValueError(f"tick: must not decrease, got {tick} after {self.last_tick}")
        sizes = [_int_scalar("sizes_bits", s, 1) for s in sizes_bits]
        self.last_tick = tick
        c = self.bits_per_tick
        leaving = self._leaving
        while leaving and leaving[0] < tick:  # gone before this tick
            leaving.popleft()
        out: list[int] = []
        for size in sizes:
            if self.queue_limit is not None and len(leaving) > self.queue_limit:
                out.append(-1)
                continue
            self._end = max(self._end, tick * c) + size
            departure = (self._end - 1) // c  # the tick serving the last bit
            leaving.append(departure)
            out.append(departure - tick)
        return out

    def backlog_bits(self, tick: int) -> int:
        """Bits accepted but not yet served at the start of ``tick`` (>= the last call's)."""
        tick = _int_scalar("tick", tick, 0)
        if self.last_tick is not None and tick < self.last_tick:
            raise ValueError(f"tick: must not decrease, got {tick} after {self.last_tick}")
        return max(self._end - tick * self.bits_per_tick, 0)


def queue_delays(ticks: Sequence[int], sizes: Sequence[int], bits_per_tick: int, queue_limit: int | None) -> list[int]:
    """:meth:`SenderQueue.offer` over a whole arrival sequence: message i (``sizes[i]`` bits,
    offered at ``ticks[i]``, ticks non-decreasing) -> its delay in ticks, or -1 if dropped."""
    if len(ticks) != len(sizes):
        raise ValueError(f"sizes: {len(sizes)} sizes for {len(ticks)} ticks")
    queue = SenderQueue(bits_per_tick, queue_limit)
    out: list[int] = []
    i, n = 0, len(ticks)
    while i < n:  # one offer per tick, the tick's messages in order
        j = i
        while j < n and ticks[j] == ticks[i]:
            j += 1
        out.extend(queue.offer(ticks[i], sizes[i:j]))
        i = j
    return out


# --------------------------------------------------------------------------- latency jitter

JITTER_DISTRIBUTIONS = ("none", "uniform", "geometric")


def jitter_ticks(u: np.ndarray | float, distribution: str, *, max_ticks: int = 0, p: float = 0.0) -> np.ndarray:
    """Extra latency (int64 ticks, shape of ``u``) by inverse CDF from the message's own uniform.

    ``u`` in [0, 1) (e.g. a :func:`counter_uniforms` stream reserved for jitter), and:

    - ``"none"``: 0;
    - ``"uniform"``: uniform on 0..``max_ticks``, ``floor(u (max_ticks + 1))``;
    - ``"geometric"``: failures before the first success, success probability ``p`` in (0, 1]
      (mean ``(1 - p) / p``): ``floor(log(1 - u) / log(1 - p))`` since
      ``P(X <= k) = 1 - (1 - p)^(k + 1)``; capped at ``max_ticks`` if ``max_ticks`` > 0.
    """
    uu = _unit_interval("u", u)
    max_ticks = _int_scalar("max_ticks", max_ticks, 0)
    p = float(_probability("p", p))
    if distribution == "none":
        return np.zeros(uu.shape, dtype=np.int64)
    if distribution == "uniform":
        # u < 1 so the floor is <= max_ticks; the minimum guards a rounding up of u (max + 1)
        return np.minimum(np.floor(uu * (max_ticks + 1)), max_ticks).astype(np.int64)
    if distribution == "geometric":
        if p <= 0.0:
            raise ValueError(f"p: the geometric distribution needs p in (0, 1], got {p}")
        with np.errstate(divide="ignore"):
            k = np.floor(np.log1p(-uu) / np.log1p(-p))  # p = 1: x / -inf = -0 -> 0
        k = np.minimum(k, 2.0**62)  # a tiny p must not overflow the integer cast
        if max_ticks > 0:
            k = np.minimum(k, max_ticks)
        return (k + 0.0).astype(np.int64)  # + 0.0 turns -0.0 into 0.0
    raise ValueError(f"distribution: must be one of {JITTER_DISTRIBUTIONS}, got {distribution!r}")


# --------------------------------------------------------------------------- collisions


def collision_probability(contenders: np.ndarray | int, per_contender: float) -> np.ndarray:
    """Probability that a given transmission collides at a receiver that hears ``contenders``
    transmissions in the tick (itself included), without a MAC: each of the other ``n - 1``
    overlaps it independently with probability ``q`` = ``per_contender``, so
    ``1 - (1 - q)^(n - 1)`` (0 for n <= 1); the ALOHA vulnerable-period argument (Abramson 1970)
    with the overlap chance as a parameter. Shape of ``contenders`` (ints >= 0)."""
    n = _nonnegative("contenders", contenders)
    if not np.array_equal(n, np.floor(n)):
        raise ValueError(f"contenders: must be whole numbers, got {_show(n)}")
    q = _probability("per_contender", per_contender)
    others = np.maximum(n - 1.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = -np.expm1(others * np.log1p(-q))  # stable for small q; q = 1 gives 0 * -inf = NaN
    return np.where(others == 0, 0.0, np.where(q >= 1.0, 1.0, p))


# --------------------------------------------------------------------------- energy (thesis Appendix A)

# The thesis quotes gamma = 180 nJ/bit and beta = 10 pJ/bit/m^2 (n = 2) and gives eta no value;
# agents.coverage.params.RadioEnergyParams holds the same numbers (eta = gamma there too), but
# bus/ may import only agents.scenario of agents/ (tests/test_layering.py), so they are restated
# here and tests/bus/test_radio.py checks that the two stay equal.
#: Transmitter electronics, J/bit.
GAMMA = 180e-9
#: Transmit amplifier, J/bit/m^n (10 pJ/bit/m^2 for n = 2).
BETA = 10e-12
#: Receiver electronics, J/bit: the thesis gives no value; taken equal to GAMMA, as
#: agents.coverage.params does (the usual first-order radio model, Heinzelman et al. 2000).
ETA = 180e-9


def tx_energy(bits, distance, gamma=GAMMA, beta=BETA, exponent=2.0) -> np.ndarray:
    """Energy (J) to send ``bits`` over ``distance`` (m): ``bits (gamma + beta d^n)`` (thesis
    Appendix A, ``E_tx = gamma + beta d^n`` per bit with a 1/d^n path loss). Broadcast shape."""
    b = _bits(bits)
    d = _nonnegative("distance", distance)
    g = _nonnegative("gamma", gamma)
    be = _nonnegative("beta", beta)
    n = _positive("exponent", exponent)
    return b * (g + be * d**n)


def rx_energy(bits, eta=ETA) -> np.ndarray:
    """Energy (J) to receive ``bits``: ``eta bits`` (thesis Appendix A, ``E_rx = eta``)."""
    return _bits(bits) * _nonnegative("eta", eta)
