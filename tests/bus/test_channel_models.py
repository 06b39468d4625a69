"""The radio models as the channel applies them: each against its analytic value on >= 10^4 pure
decisions (:func:`bus.channel.decide`) or ticks of the world's :class:`bus.channel.LinkModel`.

The models themselves (:mod:`bus.radio`) are tested in ``test_radio.py``; here what is checked is
that a decision follows them: the delivery ratio at an SNR is 1 - PER, a collision happens at the
configured rate for the number of contenders, shadowing in the link table has the configured
autocorrelation, overrides hold on their links only, and a scenario without models decides
exactly as the range disk did.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.bus import channel, radio

N = 10_000
Z99 = 2.576


def band(p: float, n: int) -> float:
    """Half-width of the binomial 99 % band of a fraction with probability ``p`` over ``n``."""
    return Z99 * math.sqrt(max(p * (1 - p), 1e-12) / n) + 1.0 / n


def radio_section(**tables) -> sc.Radio:
    return sc.Radio(**tables)


@pytest.mark.parametrize("curve", ["logistic", "bpsk"])
@pytest.mark.parametrize("snr", [4.0, 6.5, 7.1, 8.0])
def test_delivery_ratio_at_an_snr_is_one_minus_the_per(curve, snr):
    prop = sc.Propagation(curve=curve)
    model = channel.ReceiverModel(radio_section(propagation=prop))
    link = channel.Link(in_range=True, snr=snr)
    bits = 1024
    delivered = sum(channel.decide(7, "r1", "b1", seq, link, bits, model).delivered for seq in range(N))
    expected = 1.0 - float(radio.packet_error_rate(curve, snr, bits, snr50_db=prop.snr50, slope_db=prop.slope,
                                                    reference_bits=prop.reference_bits))
    assert abs(delivered / N - expected) <= band(expected, N)


@pytest.mark.parametrize("contenders", [1, 2, 4, 8])
def test_collision_rate_grows_with_the_contenders_as_configured(contenders):
    q = 0.15
    model = channel.ReceiverModel(radio_section(collisions=sc.Collisions(per_contender=q)))
    link = channel.Link(in_range=True, contenders=contenders)
    reasons = [channel.decide(3, "a", "b", seq, link, 800, model).reason for seq in range(N)]
    expected = 1.0 - (1.0 - q) ** (contenders - 1)
    assert abs(reasons.count(channel.COLLISION_REASON) / N - expected) <= band(expected, N)
    assert set(reasons) <= {None, channel.COLLISION_REASON}


def test_jitter_spreads_delivery_uniformly_over_the_configured_ticks():
    model = channel.ReceiverModel(radio_section(jitter=sc.Jitter(distribution="uniform", max=3)))
    link = channel.Link(in_range=True, latency=2)
    offsets = np.array([channel.decide(5, "a", "b", seq, link, 80, model).deliver_tick_offset for seq in range(N)])
    assert set(offsets.tolist()) == {2, 3, 4, 5}
    from scipy.stats import chisquare

    # one test over the four counts (four separate 99 % bands would fail together 4 % of the time)
    assert chisquare(np.bincount(offsets)[2:]).pvalue > 0.001


def test_the_senders_verdicts_drop_with_their_reasons():
    model = channel.ReceiverModel(radio_section(capacity=sc.Capacity(bits_per_tick=100)))
    link = channel.Link(in_range=True)
    assert channel.decide(1, "a", "b", 0, link, 8, model, channel.QUEUE_FULL).reason == channel.QUEUE_REASON
    assert channel.decide(1, "a", "b", 0, link, 8, model, channel.NO_ENERGY).reason == channel.ENERGY_REASON
    assert channel.decide(1, "a", "b", 0, link, 8, model, 3).deliver_tick_offset == 3


def test_without_models_the_decisions_are_the_range_disks():
    """A scenario with none of the models: the same decision, message by message, as the rules
    of the range disk alone (the uniforms' first two words do not depend on how many are drawn)."""
    model = channel.ReceiverModel(sc.Radio())
    assert not model.active
    link = channel.Link(in_range=True, loss=0.3, duplicate=0.2, latency=1)
    for seq in range(2000):
        plain = channel.decide(9, "x", "y", seq, link)
        assert channel.decide(9, "x", "y", seq, link, 123, model) == plain
        u_loss, u_dup = channel.message_uniforms(9, "x", "y", seq)
        assert plain.delivered == (u_loss >= 0.3)
        assert channel.message_uniforms(9, "x", "y", seq, 5)[:2] == (u_loss, u_dup)


def test_shadowing_in_the_link_table_has_the_configured_autocorrelation_and_spread():
    dt, tau, sigma = 0.1, 0.5, 4.0
    prop = sc.Propagation(shadowing=sigma, decorrelation=tau, reciprocal=False)
    s = sc.Radio(propagation=prop)
    model = channel.LinkModel(s, dt, np.random.default_rng(0), seed=11)
    positions = np.array([[0.0, 0.0], [3.0, 0.0]])
    mean = float(radio.snr_db(3.0, 0.0, prop.exponent, prop.reference_loss, prop.reference_distance, prop.noise_floor))
    series = np.array([model.step(k, ["a", "b"], positions).snr for k in range(N)])  # (N, 2): both directions
    fade = mean - series
    assert abs(fade.std() / sigma - 1.0) < 0.05
    rho = math.exp(-dt / tau)
    for lag in (1, 3):
        for link in (0, 1):
            x = fade[:, link] - fade[:, link].mean()
            r = float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))
            assert abs(r - rho ** lag) < 0.04, (lag, r, rho ** lag)
    # the two directions are independent without ``reciprocal``, equal with it
    assert abs(np.corrcoef(fade[:, 0], fade[:, 1])[0, 1]) < 0.04
    both = channel.LinkModel(sc.Radio(propagation=sc.Propagation(shadowing=sigma)), dt, np.random.default_rng(0), seed=11)
    table = both.step(0, ["a", "b"], positions)
    assert table.snr[0] == table.snr[1]


def test_a_link_out_of_range_resumes_its_shadowing_series():
    """A link away for g ticks picks up its Gauss-Markov series with correlation rho^g: its
    value does not restart from a fresh draw (nor depend on the other links)."""
    prop = sc.Propagation(shadowing=6.0, decorrelation=math.inf)  # frozen: rho = 1
    s = sc.Radio(propagation=prop)
    model = channel.LinkModel(s, 0.1, np.random.default_rng(0), seed=2)
    near, far = np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[0.0, 0.0], [2 * model.range, 0.0]])
    first = model.step(0, ["a", "b"], near).snr.copy()
    assert len(model.step(1, ["a", "b"], far).src) == 0  # beyond the cutoff: no link
    again = model.step(5, ["a", "b", "c"], np.vstack([near, [[1.0, 1.0]]]))
    m = again.pair("a", "b")
    assert again.snr[m] == pytest.approx(first[0], abs=1e-12)


def test_a_wall_takes_its_loss_off_the_snr_of_the_links_through_it():
    s = sc.Radio(propagation=sc.Propagation(wall_loss=12.5))
    from beaconswarm.agents.localization import occlusion

    wall = [np.array([[0.9, -1.0], [1.1, -1.0], [1.1, 1.0], [0.9, 1.0]])]
    model = channel.LinkModel(s, 0.1, np.random.default_rng(0), walls=lambda a, b: occlusion.obstacles_crossed(a, b, wall))
    free = channel.LinkModel(s, 0.1, np.random.default_rng(0))
    positions = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.5]])
    walled, open_ = model.step(0, "abc", positions), free.step(0, "abc", positions)
    for src, dst, through in (("a", "b", True), ("a", "c", False), ("b", "c", True)):
        m = walled.pair(src, dst)
        assert open_.snr[m] - walled.snr[m] == pytest.approx(12.5 if through else 0.0)


def test_an_override_holds_on_its_links_only():
    s = sc.Radio(loss=sc.Bernoulli(p=0.1), latency=1, links=(
        sc.LinkOverride(src=("a",), dst=("b",), loss=sc.Bernoulli(p=0.7), latency=4),
        sc.LinkOverride(src=("c",), dst=("a",), symmetric=True, duplicate=0.5),
    ))
    table = channel.LinkModel(s, 0.1, np.random.default_rng(0)).step(0, "abc", np.zeros((3, 2)))
    assert table["b"]["a"].loss == 0.7 and table["b"]["a"].latency == 4
    assert table["a"]["b"].loss == 0.1 and table["a"]["b"].latency == 1  # asymmetric: b -> a unchanged
    assert table["a"]["c"].duplicate == 0.5 and table["c"]["a"].duplicate == 0.5
    assert table["b"]["c"].duplicate == 0.0 and table["b"]["c"].loss == 0.1
    dropped = sum(not channel.decide(1, "a", "b", q, table["b"]["a"]).delivered for q in range(N))
    assert abs(dropped / N - 0.7) <= band(0.7, N)


def test_an_override_gives_its_link_a_gilbert_elliott_chain_of_its_own():
    ge = sc.GilbertElliott(p_gb=0.1, p_bg=0.3, loss_good=0.0, loss_bad=1.0)
    s = sc.Radio(links=(sc.LinkOverride(src=("a",), dst=("b",), loss=ge),))
    model = channel.LinkModel(s, 0.1, np.random.default_rng(4))
    bad = []
    for k in range(N):
        table = model.step(k, "ab", np.zeros((2, 2)))
        bad.append(table["b"]["a"].burst)
        assert not table["a"]["b"].burst and table["a"]["b"].loss == 0.0
    stationary = 0.1 / 0.4
    # runs of a Markov chain: the band is wider than a binomial one by sqrt((1 + l) / (1 - l)), l = 1 - p_gb - p_bg
    lam = 1 - 0.4
    assert abs(np.mean(bad) - stationary) <= band(stationary, N) * math.sqrt((1 + lam) / (1 - lam))


def test_the_cutoff_bounds_the_links_by_the_curve():
    prop = sc.Propagation(shadowing=3.0)
    model = channel.LinkModel(sc.Radio(propagation=prop), 0.1, np.random.default_rng(0))
    cutoff = model.range
    assert 1.0 < cutoff < math.inf
    table = model.step(0, "ab", np.array([[0.0, 0.0], [cutoff * 0.999, 0.0]]))
    assert len(table.src) == 2
    assert len(model.step(1, "ab", np.array([[0.0, 0.0], [cutoff * 1.001, 0.0]])).src) == 0
