"""The pure radio models (bus.radio), each against an analytic value.

Monte Carlo statements use >= 10^4 decisions, fixed seeds, and a stated band (99 % binomial /
normal bands unless said otherwise), so a pass is reproducible and a failure is a real change.
"""

import math

import numpy as np
import pytest
from scipy import integrate, special, stats

from beaconswarm.bus import radio
from beaconswarm.bus.radio import (
    SenderQueue,
    ber_bpsk,
    collision_probability,
    counter_normals,
    counter_uniforms,
    cutoff_distance,
    jitter_ticks,
    link_code,
    packet_error_rate,
    path_loss_db,
    per_bpsk,
    per_logistic,
    queue_delays,
    rx_energy,
    shadowing_correlation,
    shadowing_step,
    snr_db,
    splitmix64,
    tx_energy,
)

SEED = 20261212
Z99 = stats.norm.ppf(0.995)  # two-sided 99 %

# a plausible 2.4 GHz link budget: 0 dBm, PL(1 m) = 40 dB, n = 3, noise -95 dBm
BUDGET = dict(tx_power_dbm=0.0, exponent=3.0, reference_loss_db=40.0, reference_distance=1.0, noise_floor_dbm=-95.0)
LOGISTIC = dict(snr50_db=8.0, slope_db=1.5, reference_bits=1024)


def grid_codes(n: int) -> np.ndarray:
    """Codes of the directed links of a dense k x k block (structured, the hard case for a hash)."""
    k = int(math.ceil(math.sqrt(n)))
    src, dst = np.divmod(np.arange(k * k), k)
    return link_code(src, dst)[:n]


def within_mean_band(x: np.ndarray, mean: float, var: float) -> bool:
    return abs(x.mean() - mean) <= Z99 * math.sqrt(var / x.size)


def binomial_band(n: int, p: float) -> tuple[float, float]:
    low, high = stats.binom.interval(0.99, n, p)
    return low, high


# --------------------------------------------------------------------------- counter-based randomness


def test_splitmix64_matches_the_reference_generator():
    # splitmix64.c seeded with 0: its outputs are splitmix64(0), splitmix64(gamma), splitmix64(2 gamma)
    g = 0x9E3779B97F4A7C15
    states = np.array([0, g, (2 * g) % 2**64], dtype=np.uint64)
    assert [hex(int(w)) for w in splitmix64(states)] == ["0xe220a8397b1dcdaf", "0x6e789e6aa1b965f4", "0x6c45d188009454f"]
    assert splitmix64(states).dtype == np.uint64
    x = np.arange(100_000, dtype=np.uint64)
    assert len(np.unique(splitmix64(x))) == x.size  # a bijection: no collisions
    assert int(splitmix64(np.array([123], np.uint64))[0]) == radio._splitmix64_int(123)


def test_link_code_packs_sender_and_receiver():
    codes = link_code(np.array([0, 1, 2, 2**32 - 1]), np.array([1, 0, 7, 5]))
    assert codes.dtype == np.uint64
    assert codes.tolist() == [1, 2**32, 2 * 2**32 + 7, (2**32 - 1) * 2**32 + 5]
    with pytest.raises(ValueError, match="src"):
        link_code(np.array([-1]), np.array([0]))
    with pytest.raises(ValueError, match="dst"):
        link_code(np.array([0]), np.array([2**32]))


def test_counter_uniforms_are_pure_and_per_link():
    codes = grid_codes(5_000)
    u = counter_uniforms(SEED, codes, 17, 3)
    assert u.dtype == np.float64 and u.shape == codes.shape
    assert np.array_equal(u, counter_uniforms(SEED, codes.copy(), 17, 3))  # same input, same output
    # a subset, a permutation, or one changed code leaves every other link's value alone
    perm = np.random.default_rng(1).permutation(codes.size)
    assert np.array_equal(counter_uniforms(SEED, codes[perm], 17, 3), u[perm])
    assert np.array_equal(counter_uniforms(SEED, codes[::7], 17, 3), u[::7])
    changed = codes.copy()
    changed[10] = link_code(np.array([99_999]), np.array([3]))[0]
    v = counter_uniforms(SEED, changed, 17, 3)
    assert v[10] != u[10] and np.array_equal(np.delete(v, 10), np.delete(u, 10))
    # every argument matters
    for other in (counter_uniforms(SEED + 1, codes, 17, 3), counter_uniforms(SEED, codes, 18, 3),
                  counter_uniforms(SEED, codes, 17, 4)):
        assert np.count_nonzero(other == u) == 0
    # pinned: the draws are part of the determinism contract (a recording's content depends on them)
    first = counter_uniforms(1, link_code(np.array([0]), np.array([1])), 0, 0)[0]
    assert first == PINNED_FIRST_UNIFORM


PINNED_FIRST_UNIFORM = np.float64(0.5187584379965524)  # counter_uniforms(1, link_code(0, 1), 0, 0): change it only knowingly


def test_counter_uniforms_and_normals_moments_in_99_bands():
    n = 100_000
    codes = grid_codes(n)
    u = counter_uniforms(SEED, codes, 5, 0)
    assert ((u >= 0) & (u < 1)).all()
    assert within_mean_band(u, 0.5, 1 / 12)
    # sample variance: its variance is (mu4 - sigma^4) / n = (1/80 - 1/144) / n
    assert abs(u.var() - 1 / 12) <= Z99 * math.sqrt((1 / 80 - 1 / 144) / n)
    counts = np.bincount((u * 20).astype(int), minlength=20)
    assert stats.chisquare(counts).pvalue > 0.01
    z = counter_normals(SEED, codes, 5, 0)
    assert np.isfinite(z).all()
    assert within_mean_band(z, 0.0, 1.0)
    assert abs(z.var() - 1.0) <= Z99 * math.sqrt(2.0 / n)  # (mu4 - sigma^4) / n = 2 / n
    assert stats.kstest(z, "norm").pvalue > 0.01


def test_counter_streams_ticks_and_neighbour_links_are_uncorrelated():
    n = 100_000
    codes = grid_codes(n)
    band = Z99 / math.sqrt(n)  # |Pearson r| of independent samples, 99 %
    base = counter_uniforms(SEED, codes, 9, 0)
    pairs = {
        "stream 0 vs 1": counter_uniforms(SEED, codes, 9, 1),
        "tick 9 vs 10": counter_uniforms(SEED, codes, 10, 0),
        "seed vs seed + 1": counter_uniforms(SEED + 1, codes, 9, 0),
        "dst vs dst + 1": counter_uniforms(SEED, codes + np.uint64(1), 9, 0),
        "src vs src + 1": counter_uniforms(SEED, codes + np.uint64(2**32), 9, 0),
    }
    for what, other in pairs.items():
        r = np.corrcoef(base, other)[0, 1]
        assert abs(r) < band, (what, r, band)
    # the two uniforms Box-Muller uses: normals of stream s are not the uniforms of stream s
    z0, z1 = counter_normals(SEED, codes, 9, 0), counter_normals(SEED, codes, 9, 1)
    assert abs(np.corrcoef(z0, z1)[0, 1]) < band


# --------------------------------------------------------------------------- propagation


def test_path_loss_is_log_distance_and_clamps_below_the_reference():
    d = np.array([0.0, 0.5, 1.0, 10.0, 100.0, np.inf])
    pl = path_loss_db(d, 3.0, 40.0, 1.0)
    assert pl == pytest.approx([40.0, 40.0, 40.0, 70.0, 100.0, np.inf])
    assert path_loss_db(20.0, 2.0, 47.0, 2.0) == pytest.approx(47.0 + 20.0)
    with pytest.raises(ValueError, match="distance"):
        path_loss_db(-1.0, 3.0, 40.0, 1.0)
    with pytest.raises(ValueError, match="exponent"):
        path_loss_db(1.0, 0.0, 40.0, 1.0)
    with pytest.raises(ValueError, match="reference_distance"):
        path_loss_db(1.0, 3.0, 40.0, 0.0)
    with pytest.raises(ValueError, match="reference_loss_db"):
        path_loss_db(1.0, 3.0, np.nan, 1.0)


def test_snr_subtracts_loss_shadowing_attenuation_and_noise():
    # 0 dBm - (40 + 30 * log10(10)) - 3 - 2 - (-95) = 20 dB
    assert snr_db(10.0, shadowing_db=3.0, attenuation_db=2.0, **BUDGET) == pytest.approx(20.0)
    # a negative shadowing value is the favourable side
    assert snr_db(10.0, shadowing_db=-4.0, **BUDGET) == pytest.approx(29.0)
    got = snr_db(np.array([1.0, 10.0, 100.0]), **BUDGET)
    assert got.shape == (3,) and got == pytest.approx([55.0, 25.0, -5.0])
    with pytest.raises(ValueError, match="attenuation_db"):
        snr_db(10.0, attenuation_db=-1.0, **BUDGET)
    with pytest.raises(ValueError, match="noise_floor_dbm"):
        snr_db(10.0, **{**BUDGET, "noise_floor_dbm": np.inf})


def test_ber_bpsk_known_values():
    assert ber_bpsk(0.0) == pytest.approx(0.5 * math.erfc(1.0))  # 0.0786...
    assert ber_bpsk(10 * math.log10(9.1)) == pytest.approx(0.5 * math.erfc(math.sqrt(9.1)))
    assert 0.9e-5 < ber_bpsk(9.6) < 1.1e-5  # the textbook "1e-5 at 9.6 dB"
    assert ber_bpsk(-np.inf) == 0.5 and ber_bpsk(np.inf) == 0.0
    assert np.all(np.diff(ber_bpsk(np.linspace(-20, 20, 200))) < 0)


def test_per_bpsk_one_bit_is_the_ber_and_grows_with_bits_stably():
    snr = np.linspace(-10, 15, 51)
    assert per_bpsk(snr, 1) == pytest.approx(ber_bpsk(snr), rel=1e-13)
    sizes = np.array([1, 8, 64, 512, 4096])[:, None]
    per = per_bpsk(snr[None, :], sizes)
    assert np.all(np.diff(per, axis=0) >= 0)
    open_ = (per[:-1] > 0) & (per[1:] < 1 - 1e-9)  # strictly, wherever neither end saturates
    assert open_.sum() > 100 and np.all(np.diff(per, axis=0)[open_] > 0)
    # tiny BER, many bits: PER ~ bits * BER (the naive 1 - (1 - BER)^bits would give 0)
    ber = float(ber_bpsk(17.0))
    assert 1e-25 < ber < 1e-22  # 1 - BER rounds to 1 in float64
    assert per_bpsk(17.0, 1e6) == pytest.approx(1e6 * ber, rel=1e-6)
    assert per_bpsk(-np.inf, 10) == pytest.approx(1 - 0.5**10)
    with pytest.raises(ValueError, match="bits"):
        per_bpsk(5.0, 0)


def test_per_logistic_is_half_at_snr50_and_scales_per_bit():
    s50, slope, ref = 8.0, 1.5, 1024
    assert abs(per_logistic(s50, ref, s50, slope, ref) - 0.5) < 1e-15
    snr = np.linspace(-5, 25, 61)
    ref_per = 1 / (1 + np.exp((snr - s50) / slope))
    assert per_logistic(snr, ref, s50, slope, ref) == pytest.approx(ref_per, rel=1e-12)
    for bits in (100, 4096):
        assert per_logistic(snr, bits, s50, slope, ref) == pytest.approx(1 - (1 - ref_per) ** (bits / ref), rel=1e-10)
    per = per_logistic(snr[None, :], np.array([64, 1024, 8192])[:, None], s50, slope, ref)
    assert np.all(np.diff(per, axis=0) > 0) and np.all(np.diff(per, axis=1) <= 0)
    assert np.all(np.diff(per, axis=1)[per[:, 1:] < 1 - 1e-9] < 0)
    # far tails: no overflow, the small probability is kept
    assert per_logistic(s50 + 1000 * slope, ref, s50, slope, ref) == pytest.approx(math.exp(-1000), rel=1e-9)
    assert per_logistic(-np.inf, 8, s50, slope, ref) == 1.0 and per_logistic(np.inf, 8, s50, slope, ref) == 0.0
    for bad, name in ((dict(slope_db=0.0), "slope_db"), (dict(reference_bits=0), "reference_bits"),
                      (dict(snr50_db=np.inf), "snr50_db")):
        with pytest.raises(ValueError, match=name):
            per_logistic(5.0, 8, **{**LOGISTIC, **bad})


def test_packet_error_rate_dispatches_by_curve():
    snr = np.array([0.0, 5.0, 10.0])
    assert np.array_equal(packet_error_rate("bpsk", snr, 256), per_bpsk(snr, 256))
    assert np.array_equal(packet_error_rate("logistic", snr, 256, **LOGISTIC), per_logistic(snr, 256, **LOGISTIC))
    # the defaults are fitted to BPSK at the reference size: the curves agree at 50 % within 0.1 dB
    s50 = radio.DEFAULT_SNR50_DB
    assert packet_error_rate("logistic", s50, radio.DEFAULT_REFERENCE_BITS) == pytest.approx(0.5)
    assert 0.45 < packet_error_rate("bpsk", s50, radio.DEFAULT_REFERENCE_BITS) < 0.55
    with pytest.raises(ValueError, match="curve"):
        packet_error_rate("qpsk", snr, 256)


@pytest.mark.parametrize("curve", ["bpsk", "logistic"])
def test_delivery_ratio_vs_distance_inside_binomial_99_band(curve):
    bits, n = 1024, 10_000
    args = LOGISTIC if curve == "logistic" else {}
    # ten distances spanning PER ~ 0.02 .. 0.98 for this curve
    grid = np.linspace(1.0, 400.0, 40_000)
    per_grid = packet_error_rate(curve, snr_db(grid, **BUDGET), bits, **args)
    targets = np.linspace(0.02, 0.98, 10)
    distances = grid[np.searchsorted(per_grid, targets)]
    codes = grid_codes(n)
    for tick, d in enumerate(distances):
        per = float(packet_error_rate(curve, snr_db(d, **BUDGET), bits, **args))
        u = counter_uniforms(SEED, codes, tick, 0)
        delivered = int(np.count_nonzero(u >= per))
        low, high = binomial_band(n, 1 - per)
        assert low <= delivered <= high, (curve, d, per, delivered, low, high)


def test_delivery_ratio_with_shadowing_matches_the_gaussian_average():
    """Shadowing drawn per link from counter_normals: the delivered fraction at distance d is
    E_Z[1 - PER(snr(d) - sigma Z)], Z ~ N(0, 1) (integrated numerically)."""
    bits, n, sigma = 1024, 10_000, 4.0
    codes = grid_codes(n)
    for tick, d in enumerate([120.0, 140.0, 160.0, 180.0]):
        snr0 = float(snr_db(d, **BUDGET))
        expected = integrate.quad(lambda z: (1 - per_bpsk(snr0 - sigma * z, bits)) * stats.norm.pdf(z), -12, 12)[0]
        shadow = sigma * counter_normals(SEED, codes, tick, 1)
        per = per_bpsk(snr_db(d, shadowing_db=shadow, **BUDGET), bits)
        delivered = int(np.count_nonzero(counter_uniforms(SEED, codes, tick, 0) >= per))
        low, high = binomial_band(n, expected)
        assert low <= delivered <= high, (d, expected, delivered / n)


@pytest.mark.parametrize("curve", ["bpsk", "logistic"])
def test_cutoff_distance_is_where_the_favoured_per_reaches_the_floor(curve):
    args = LOGISTIC if curve == "logistic" else {}
    sigma, bits, margin, floor = 4.0, 1024, 6.0, 1 - 1e-9
    d_c = cutoff_distance(curve, *BUDGET.values(), sigma, bits, margin_sigmas=margin, per_floor=floor, **args)
    assert 1.0 < d_c < math.inf

    def favoured_per(d):
        return float(packet_error_rate(curve, snr_db(d, shadowing_db=-margin * sigma, **BUDGET), bits, **args))

    assert favoured_per(d_c) >= floor
    assert favoured_per(d_c * (1 - 1e-6)) < floor
    assert favoured_per(d_c * (1 - 2 * radio.CUTOFF_RTOL)) < floor  # the documented tolerance
    assert all(favoured_per(d) >= floor for d in d_c * np.array([1.5, 10.0, 1e3]))
    # without the margin the range is shorter; a larger floor makes it longer
    assert cutoff_distance(curve, *BUDGET.values(), sigma, bits, margin_sigmas=0.0, **args) < d_c
    assert cutoff_distance(curve, *BUDGET.values(), sigma, bits, per_floor=1 - 1e-12, **args) > d_c


def test_cutoff_distance_matches_the_closed_form_for_the_logistic_curve():
    sigma, bits, margin, floor = 3.0, 2048, 6.0, 1 - 1e-9
    s50, slope, ref = LOGISTIC["snr50_db"], LOGISTIC["slope_db"], LOGISTIC["reference_bits"]
    # PER_L = floor  <=>  log(1 + exp(-x)) = -(ref / L) log(1 - floor), x = (snr - snr50) / slope
    x = -math.log(math.expm1(-(ref / bits) * math.log1p(-floor)))
    snr_c = s50 + slope * x
    pl_c = BUDGET["tx_power_dbm"] + margin * sigma - BUDGET["noise_floor_dbm"] - snr_c
    d_exact = 10 ** ((pl_c - BUDGET["reference_loss_db"]) / (10 * BUDGET["exponent"]))
    got = cutoff_distance("logistic", *BUDGET.values(), sigma, bits, margin_sigmas=margin, per_floor=floor, **LOGISTIC)
    assert got == pytest.approx(d_exact, rel=1e-8)


def test_cutoff_distance_edge_cases():
    # BPSK's PER never exceeds 1 - 2^-bits: one bit never reaches a floor near 1
    assert cutoff_distance("bpsk", *BUDGET.values(), 4.0, 1) == math.inf
    # so weak a transmitter that even at d0 nothing gets through
    weak = {**BUDGET, "tx_power_dbm": -90.0}
    assert cutoff_distance("bpsk", *weak.values(), 0.0, 1024) == 0.0
    with pytest.raises(ValueError, match="curve"):
        cutoff_distance("fsk", *BUDGET.values(), 4.0, 1024)
    with pytest.raises(ValueError, match="per_floor"):
        cutoff_distance("bpsk", *BUDGET.values(), 4.0, 1024, per_floor=1.5)
    with pytest.raises(ValueError, match="shadowing_sigma_db"):
        cutoff_distance("bpsk", *BUDGET.values(), -1.0, 1024)
    with pytest.raises(ValueError, match="bits"):
        cutoff_distance("bpsk", *BUDGET.values(), 4.0, 0)


# --------------------------------------------------------------------------- shadowing


def test_shadowing_correlation_limits():
    assert shadowing_correlation(0.1, 1.0) == pytest.approx(math.exp(-0.1))
    assert shadowing_correlation(0.1, 0.0) == 0.0
    assert shadowing_correlation(0.1, math.inf) == 1.0
    with pytest.raises(ValueError, match="dt"):
        shadowing_correlation(0.0, 1.0)
    with pytest.raises(ValueError, match="decorrelation_time"):
        shadowing_correlation(0.1, -1.0)


def test_shadowing_ar1_autocorrelation_and_std():
    """8 links x 10^5 steps, rho = 0.9, sigma = 4 dB. Band for the lag-k sample autocorrelation:
    4 x Bartlett's standard error, var r_k ~ [(1 + rho^2)(1 - rho^2k) / (1 - rho^2) - 2k rho^2k] / N
    (N = 8 x 10^5 pooled), i.e. 0.0021 at k = 10; the std within 1 % (its standard error is 0.25 %)."""
    rho, sigma, steps, links = shadowing_correlation(1.0, 1 / math.log(1 / 0.9)), 4.0, 100_000, 8
    assert rho == pytest.approx(0.9)
    w = np.random.default_rng(SEED).standard_normal((steps, links))  # any N(0, 1) innovations
    series = np.empty((steps, links))
    x = None
    for t in range(steps):
        x = shadowing_step(x, w[t], rho, sigma)
        series[t] = x
    assert np.array_equal(series[0], sigma * w[0])  # the first value is a stationary draw
    assert abs(series.std() / sigma - 1) < 0.01
    centred = series - series.mean(axis=0)
    total = steps * links
    for k in (1, 5, 10):
        r = (centred[k:] * centred[:-k]).sum() / (centred**2).sum()
        var = ((1 + rho**2) * (1 - rho ** (2 * k)) / (1 - rho**2) - 2 * k * rho ** (2 * k)) / total
        assert abs(r - rho**k) < 4 * math.sqrt(var), (k, r, rho**k)


def test_shadowing_step_limits_new_links_and_purity():
    w = np.array([0.5, -1.0, 2.0])
    prev = np.array([1.0, np.nan, -3.0])
    assert shadowing_step(None, w, 0.7, 2.0) == pytest.approx(2.0 * w)
    got = shadowing_step(prev, w, 0.7, 2.0)
    assert got[1] == -2.0  # NaN: just entered range, a stationary draw
    assert got[[0, 2]] == pytest.approx(0.7 * prev[[0, 2]] + 2.0 * math.sqrt(1 - 0.49) * w[[0, 2]])
    assert np.array_equal(shadowing_step(prev[[0, 2]], w[[0, 2]], 1.0, 2.0), prev[[0, 2]])  # frozen
    assert shadowing_step(prev[[0, 2]], w[[0, 2]], 0.0, 2.0) == pytest.approx(2.0 * w[[0, 2]])  # independent
    # with counter_normals as innovations a link's series does not depend on the other links
    codes = grid_codes(50)
    full, sub = None, None
    for tick in range(30):
        full = shadowing_step(full, counter_normals(SEED, codes, tick, 2), 0.9, 4.0)
        sub = shadowing_step(sub, counter_normals(SEED, codes[10:20], tick, 2), 0.9, 4.0)
    assert np.array_equal(full[10:20], sub)
    with pytest.raises(ValueError, match="rho"):
        shadowing_step(None, w, 1.5, 2.0)
    with pytest.raises(ValueError, match="sigma_db"):
        shadowing_step(None, w, 0.5, -1.0)
    with pytest.raises(ValueError, match="previous_db"):
        shadowing_step(np.zeros(2), w, 0.5, 1.0)


# --------------------------------------------------------------------------- queueing


def test_queue_fluid_schedule_exactly():
    q = SenderQueue(bits_per_tick=100, queue_limit=None)
    assert q.offer(0, [100]) == [0]
    assert q.offer(1, [250]) == [2]  # bits 100..350: last bit in tick 3
    assert q.offer(1, [50, 60]) == [2, 3]  # 350..400 (tick 3), 400..460 (tick 4)
    assert q.backlog_bits(2) == 460 - 200
    assert q.offer(10, [30, 30, 40]) == [0, 0, 0]  # idle ticks drained everything
    assert q.offer(20, [1]) == [0]
    with pytest.raises(ValueError, match="tick"):
        q.offer(19, [1])
    with pytest.raises(ValueError, match="sizes_bits"):
        q.offer(20, [0])


def test_queue_limit_counts_the_messages_waiting_behind_the_one_in_service():
    q = SenderQueue(bits_per_tick=10, queue_limit=2)
    # 1 in service + 2 waiting accepted, the 4th dropped
    assert q.offer(0, [10, 10, 10, 10]) == [0, 1, 2, -1]
    # tick 1: the first has left; 2 remain (1 in service, 1 waiting): room for one more
    assert q.offer(1, [10, 10]) == [2, -1]
    none = SenderQueue(bits_per_tick=10, queue_limit=0)  # no buffer: only an idle radio accepts
    assert none.offer(0, [25, 5]) == [2, -1]
    assert none.offer(2, [5]) == [-1]  # the first still in service in tick 2
    assert none.offer(3, [5]) == [0]
    with pytest.raises(ValueError, match="bits_per_tick"):
        SenderQueue(0, 1)
    with pytest.raises(ValueError, match="queue_limit"):
        SenderQueue(10, -1)


def brute_force_delays(ticks, sizes, c, limit):
    """An independent tick-by-tick simulation: a FIFO of remaining bits, c bits served per tick."""
    delays = [None] * len(ticks)
    fifo: list[list[int]] = []  # [message index, remaining bits]
    i = 0
    for t in range(max(ticks) + 1 + sum(sizes) // c + 2):
        while i < len(ticks) and ticks[i] == t:
            if limit is not None and len(fifo) - 1 >= limit:
                delays[i] = -1
            else:
                fifo.append([i, sizes[i]])
            i += 1
        budget = c
        while fifo and budget > 0:
            served = min(budget, fifo[0][1])
            fifo[0][1] -= served
            budget -= served
            if fifo[0][1] == 0:
                delays[fifo[0][0]] = t - ticks[fifo[0][0]]
                fifo.pop(0)
    return delays


@pytest.mark.parametrize("limit", [None, 0, 3])
def test_queue_matches_a_bit_by_bit_simulation(limit):
    rng = np.random.default_rng(SEED)
    ticks = np.sort(rng.integers(0, 2_000, 3_000)).tolist()
    sizes = rng.integers(1, 300, len(ticks)).tolist()
    got = queue_delays(ticks, sizes, 100, limit)
    assert got == brute_force_delays(ticks, sizes, 100, limit)
    assert (-1 in got) == (limit is not None)


def poisson_ticks(rho: float, n_ticks: int, seed: int) -> tuple[np.ndarray, list[int]]:
    arrivals = np.random.default_rng(seed).poisson(rho, n_ticks)
    return arrivals, np.repeat(np.arange(n_ticks), arrivals).tolist()


@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_md1_mean_delay(rho):
    """Slotted M/D/1: Poisson(rho) arrivals at the start of each tick, messages of exactly
    bits_per_tick (one served per tick), unbounded queue. With Q_t the messages left from earlier
    ticks, Q_{t+1} = max(Q_t + A_t - 1, 0) (Lindley), and the j-th arrival of a tick (j from 0)
    waits Q_t + j ticks (0 = leaves in the tick it came: the convention of bus.radio). Stationary
    E[Q] = rho^2 / (2 (1 - rho)) (square the recursion and take expectations), and the
    size-biased E[j] = E[A (A - 1)] / (2 E[A]) = rho / 2, so the mean delay is
    rho / (2 (1 - rho)) — the Pollaczek–Khinchine M/D/1 wait with unit service time.
    Tolerance 5 % relative: over 20 seeds, 2 x 10^5 ticks gave a spread (1 sd) of ~1.5 %.
    """
    n_ticks = 200_000
    arrivals, ticks = poisson_ticks(rho, n_ticks, SEED)
    assert len(ticks) >= 10_000
    delays = queue_delays(ticks, [64] * len(ticks), 64, None)
    # the same arrivals through the Lindley recursion give exactly the same delays
    q, expected = 0, []
    for a in arrivals.tolist():
        expected.extend(range(q, q + a))
        q = max(q + a - 1, 0)
    assert delays == expected
    mean = float(np.mean(delays))
    assert mean == pytest.approx(rho / (2 * (1 - rho)), rel=0.05)


def bounded_chain_drop_fraction(rho: float, limit: int) -> float:
    """Drop fraction of the slotted queue with room for limit + 1 messages, from the stationary law
    of N = messages in the system at the start of a tick (before arrivals), N in 0..limit:
    accepted = min(A, limit + 1 - N), N' = max(N + accepted - 1, 0), drops = (A - (limit + 1 - N))^+."""
    cap, a_max = limit + 1, 80
    pa = stats.poisson.pmf(np.arange(a_max), rho)
    states = limit + 1
    p = np.zeros((states, states))
    drops = np.zeros(states)
    for n in range(states):
        for a in range(a_max):
            accepted = min(a, cap - n)
            p[n, max(n + accepted - 1, 0)] += pa[a]
            drops[n] += pa[a] * (a - accepted)
    # pi P = pi, sum pi = 1: the left eigenvector of eigenvalue 1
    values, vectors = np.linalg.eig(p.T)
    pi = np.real(vectors[:, np.argmin(abs(values - 1))])
    pi /= pi.sum()
    return float(pi @ drops) / rho


@pytest.mark.parametrize("rho, limit", [(0.9, 2), (1.3, 4)])
def test_bounded_queue_drop_fraction_matches_the_markov_chain(rho, limit):
    """Tolerance: 4 % relative. Drops come in correlated bursts, so the binomial band does not
    apply; over 20 seeds the drop fraction of 10^5 ticks (> 5 x 10^3 drops) spread by <= 1 % (1 sd)."""
    n_ticks = 100_000
    arrivals, ticks = poisson_ticks(rho, n_ticks, SEED + limit)
    delays = queue_delays(ticks, [64] * len(ticks), 64, limit)
    # a direct simulation of the chain on the same arrivals drops exactly the same count
    n, direct = 0, 0
    for a in arrivals.tolist():
        accepted = min(a, limit + 1 - n)
        direct += a - accepted
        n = max(n + accepted - 1, 0)
    dropped = delays.count(-1)
    assert dropped == direct and dropped > 5_000
    assert dropped / len(delays) == pytest.approx(bounded_chain_drop_fraction(rho, limit), rel=0.04)


# --------------------------------------------------------------------------- jitter


def test_jitter_uniform_values_equally_likely():
    n, top = 100_000, 7
    u = counter_uniforms(SEED, grid_codes(n), 0, 5)
    j = jitter_ticks(u, "uniform", max_ticks=top)
    assert j.dtype == np.int64 and j.min() == 0 and j.max() == top
    counts = np.bincount(j, minlength=top + 1)
    assert stats.chisquare(counts).pvalue > 0.01
    low, high = binomial_band(n, 1 / (top + 1))
    assert ((counts >= low) & (counts <= high)).all(), counts
    assert jitter_ticks(np.nextafter(1.0, 0.0), "uniform", max_ticks=top) == top
    assert jitter_ticks(0.9, "uniform", max_ticks=0) == 0


def test_jitter_geometric_mean_and_cap():
    n, p = 100_000, 0.3
    u = counter_uniforms(SEED, grid_codes(n), 1, 5)
    j = jitter_ticks(u, "geometric", p=p)
    assert within_mean_band(j.astype(float), (1 - p) / p, (1 - p) / p**2)
    # the law itself: P(X = k) = (1 - p)^k p, the tail beyond 12 pooled
    k = np.arange(13)
    expected = np.append((1 - p) ** k * p, (1 - p) ** 13) * n
    observed = np.bincount(np.minimum(j, 13), minlength=14)
    assert stats.chisquare(observed, expected).pvalue > 0.01
    capped = jitter_ticks(u, "geometric", p=p, max_ticks=3)
    assert capped.max() == 3 and np.array_equal(capped, np.minimum(j, 3))
    assert np.count_nonzero(capped == 3) == pytest.approx((1 - p) ** 3 * n, rel=0.05)
    assert np.array_equal(jitter_ticks(u[:5], "geometric", p=1.0), np.zeros(5))
    assert np.array_equal(jitter_ticks(u[:5], "none"), np.zeros(5))
    with pytest.raises(ValueError, match="distribution"):
        jitter_ticks(u, "pareto")
    with pytest.raises(ValueError, match="p"):
        jitter_ticks(u, "geometric", p=0.0)
    with pytest.raises(ValueError, match="u"):
        jitter_ticks(1.0, "uniform", max_ticks=3)


# --------------------------------------------------------------------------- collisions


def test_collision_fraction_matches_one_minus_q_to_the_n_minus_1():
    """The mechanism, simulated: each of the other n - 1 transmissions overlaps the given one
    with probability q (one counter uniform per contender); collided if any overlaps."""
    n_decisions, q = 10_000, 0.15
    codes = grid_codes(n_decisions)
    assert collision_probability(np.arange(0, 3), q).tolist() == [0.0, 0.0, q]
    for n in range(1, 9):
        overlaps = [counter_uniforms(SEED, codes, n, stream) < q for stream in range(n - 1)]
        collided = int(np.count_nonzero(np.logical_or.reduce(overlaps))) if overlaps else 0
        p = float(collision_probability(n, q))
        assert p == pytest.approx(1 - (1 - q) ** (n - 1))
        low, high = binomial_band(n_decisions, p)
        assert low <= collided <= high, (n, collided, p)
    assert collision_probability(np.array([1, 2, 5]), 1.0).tolist() == [0.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="per_contender"):
        collision_probability(3, 1.2)
    with pytest.raises(ValueError, match="contenders"):
        collision_probability(-1, 0.1)


# --------------------------------------------------------------------------- energy


def test_energy_by_hand_and_consistent_with_the_coverage_model():
    # 1000 bits over 100 m, n = 2: 1000 (180e-9 + 10e-12 * 1e4) = 2.8e-4 J
    assert tx_energy(1000, 100.0) == pytest.approx(2.8e-4)
    assert tx_energy(1000, 0.0) == pytest.approx(1000 * radio.GAMMA)
    assert tx_energy(8, 10.0, gamma=50e-9, beta=100e-12, exponent=3.0) == pytest.approx(8 * (50e-9 + 100e-12 * 1e3))
    assert rx_energy(1000) == pytest.approx(1000 * radio.ETA)
    assert tx_energy(np.array([1, 2]), np.array([[0.0], [10.0]])).shape == (2, 2)
    # bus/ cannot import agents.coverage (layering), so the constants are restated: they must agree
    from beaconswarm.agents.coverage.communication import receive_energy, transmit_energy
    from beaconswarm.agents.coverage.params import RadioEnergyParams

    params = RadioEnergyParams()
    assert (radio.GAMMA, radio.BETA, radio.ETA) == (params.gamma, params.beta, params.eta)
    d = np.array([0.0, 3.0, 40.0])
    assert tx_energy(1, d) == pytest.approx(transmit_energy(d, params))
    assert rx_energy(1) == pytest.approx(receive_energy(params))
    for call, name in ((lambda: tx_energy(0, 1.0), "bits"), (lambda: tx_energy(8, -1.0), "distance"),
                       (lambda: tx_energy(8, 1.0, exponent=0), "exponent"), (lambda: rx_energy(8, eta=-1), "eta")):
        with pytest.raises(ValueError, match=name):
            call()


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: counter_uniforms(-1, np.array([1], np.uint64), 0, 0), "seed"),
        (lambda: counter_uniforms(1, np.array([1], np.uint64), -1, 0), "tick"),
        (lambda: counter_uniforms(1, np.array([1], np.uint64), 0, -2), "stream"),
        (lambda: counter_uniforms(1, np.array([1.5]), 0, 0), "codes"),
        (lambda: counter_normals(1, np.array([1], np.uint64), 0, 2**63), "stream"),
        (lambda: ber_bpsk(np.nan), "snr_db"),
        (lambda: per_bpsk(3.0, -8), "bits"),
        (lambda: snr_db(-1.0, **BUDGET), "distance"),
        (lambda: jitter_ticks(0.5, "uniform", max_ticks=-1), "max_ticks"),
        (lambda: jitter_ticks(0.5, "geometric", p=2.0), "p"),
        (lambda: queue_delays([0, 1], [8], 8, None), "sizes"),
    ],
)
def test_bad_values_raise_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()
