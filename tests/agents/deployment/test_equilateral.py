import functools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import equilateral as E
from beaconswarm.agents.deployment import growth as G
from beaconswarm.agents.deployment.grid import arrangement_points, lattice, lattice_density
from beaconswarm.agents.deployment.quality import point_variance, visible_counts

UNIT = poly_.validate_polygon(poly_.UNIT_SQUARE)


@pytest.fixture
def registered(monkeypatch):
    """growth's registry (the strategy is in it), plus a "refuse" variant."""
    assert E.NAME in G.STRATEGIES
    choosers = {**G._CHOOSERS, "equilateral_refuse": functools.partial(E.chooser, border="refuse")}
    monkeypatch.setattr(G, "STRATEGIES", G.STRATEGIES + ("equilateral_refuse",))
    monkeypatch.setattr(G, "_CHOOSERS", choosers)
    return G


def _anchors(d, angle=0.0, centre=(0.5, 0.5)):
    """Equilateral anchors of side d, centroid at `centre`, first side along `angle`."""
    r = d / math.sqrt(3)
    ang = angle + np.array([-5, -1, 3]) * np.pi / 6  # vertices at -150, -30, 90 degrees
    return tuple(map(tuple, np.asarray(centre) + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)))


def _cfg(d=0.25, per_side=40, budget=120, angle=0.0):
    return G.Config(per_side=per_side, budget=budget, d_max=d, anchors=_anchors(d, angle),
                    self_range=2 * d, separation=d / math.sqrt(3))


def _sites(g):
    """Each beacon's lattice site, rebuilt from the steps: a clipped beacon's is its apex."""
    sites = list(g.network.positions[:3])
    for st in g.steps:
        a, b, c = st.triplet
        sites.append(E.apex(sites[a], sites[b], sites[c]))
    return np.asarray(sites)


def _dense_checks(poly, beacons, d):
    return np.concatenate([poly_.sample(poly, 300), poly_.boundary_points(poly, d / 50), arrangement_points(poly, beacons, d)])


# --------------------------------------------------------------------------- the pair's design


def test_apex_is_the_equilateral_point_away_from_the_third():
    a, b = np.array([0.2, 0.3]), np.array([0.45, 0.3])
    up = E.apex(a, b, [0.3, 0.1])
    np.testing.assert_allclose(up, [0.325, 0.3 + 0.25 * math.sqrt(3) / 2], rtol=0, atol=1e-15)
    down = E.apex(a, b, up)
    np.testing.assert_allclose(down, [0.325, 0.3 - 0.25 * math.sqrt(3) / 2], rtol=0, atol=1e-15)
    # from an equilateral tern the apex is the third mirrored through the edge's midpoint
    np.testing.assert_allclose(E.apex(a, b, down), a + b - down, rtol=0, atol=1e-15)
    for p in (up, down):
        assert np.linalg.norm(p - a) == pytest.approx(0.25, abs=1e-15)
        assert np.linalg.norm(p - b) == pytest.approx(0.25, abs=1e-15)
    # symmetric in the designers (each computes its own)
    np.testing.assert_allclose(E.apex(b, a, [0.3, 0.1]), up, rtol=0, atol=1e-15)
    # with a design spacing: isosceles, `side` from both
    iso = E.apex(a, b, [0.3, 0.1], side=0.3)
    np.testing.assert_allclose(np.linalg.norm(iso - np.stack([a, b]), axis=1), 0.3, rtol=0, atol=1e-15)


@pytest.mark.parametrize("args, match", [
    (([0, 0], [0, 0], [1, 1]), "coincide"),
    (([0, 0], [1, 0], [2, 0]), "line"),
    (([0, 0], [1, 0], [0, 1], 0.4), "side"),
])
def test_apex_rejects_degenerate_pairs(args, match):
    with pytest.raises(ValueError, match=match):
        E.apex(*args)


def test_design_refuses_outside_taken_too_far_and_degenerate():
    d = 0.25
    h = d * math.sqrt(3) / 2
    # a pair on the top edge whose tern lies below: the apex is above Omega
    a, b, c = np.array([0.3, 1.0]), np.array([0.55, 1.0]), np.array([0.425, 1.0 - h])
    out = E.design(a, b, c, [a, b, c], UNIT, d, d / math.sqrt(3))
    assert out.status == "outside" and out.position is None
    np.testing.assert_allclose(out.apex, [0.425, 1.0 + h], atol=1e-15)
    # the same pair designing downwards (tern above it): inside, but the site is taken by c
    taken = E.design(a, b, [0.425, 1.0 + h], [a, b, c], UNIT, d, d / math.sqrt(3))
    assert taken.status == "taken" and taken.position is None
    # once c is not there, accepted, exactly
    ok = E.design(a, b, [0.425, 1.0 + h], [a, b], UNIT, d, d / math.sqrt(3))
    assert ok.status == "ok"
    np.testing.assert_allclose(ok.position, c, atol=1e-15)
    # a pair farther apart than d_MAX designs nothing
    far = E.design([0.1, 0.5], [0.4, 0.5], [0.25, 0.3], [], UNIT, d, 0.1)
    assert far.status == "too_far" and far.position is None
    # a lattice pair exactly d_MAX apart (up to rounding) is not too far
    assert E.design([0.1, 0.5], [0.1 + d, 0.5], [0.225, 0.3], [], UNIT, d, 0.1).status == "ok"
    assert E.design([0.1, 0.5], [0.2, 0.5], [0.3, 0.5], [], UNIT, d, 0.1).status == "degenerate"


# --------------------------------------------------------------------------- growth


@pytest.mark.parametrize("d, angle", [(0.25, 0.0), (0.2, 0.3)])
def test_refused_border_growth_is_exactly_the_lattice_in_omega(registered, d, angle):
    cfg = _cfg(d, angle=angle)
    g = registered.grow("equilateral_refuse", cfg, seed=3)
    pos = g.network.positions
    # every new beacon is at its designers' separation from both (Figs. 52-53)
    for k, st in enumerate(g.steps, start=3):
        da, db = pos[list(st.designers)]
        s = np.linalg.norm(da - db)
        assert abs(np.linalg.norm(pos[k] - da) - s) <= 1e-12
        assert abs(np.linalg.norm(pos[k] - db) - s) <= 1e-12
        assert abs(s - d) <= 1e-12
        # both designers designed the same point: consensus changes nothing
        assert np.abs(st.candidates - pos[k]).max() <= 1e-15
    # all nearest-neighbour distances equal d_MAX: an exact lattice ...
    dist, _ = cKDTree(pos).query(pos, 2)
    np.testing.assert_allclose(dist[:, 1], d, rtol=0, atol=1e-12)
    # ... namely the whole lattice spanned by the anchors inside Omega, nothing outside refused
    want = lattice(UNIT, d, origin=cfg.anchors[0], angle=angle)
    assert len(pos) == len(want)
    match, _ = cKDTree(want).query(pos)
    assert match.max() <= 1e-12
    assert poly_.contains(UNIT, pos, 1e-9 * d).all()
    # the bare lattice leaves the border strip uncovered (Fig. 51): growth stops there
    assert g.covered_at is None and not np.isfinite(g.variance).all()


@pytest.fixture(scope="module")
def covering():
    """Clipped growth at d_MAX = 0.25 run until no border beacon reaches a deficit."""
    cfg = _cfg(0.25, budget=120)
    full = G.grow(E.NAME, cfg, seed=0, min_beacons=cfg.budget)
    stop = G.grow(E.NAME, cfg, seed=0)
    again = G.grow(E.NAME, cfg, seed=0)
    other = G.grow(E.NAME, cfg, seed=7)
    return cfg, full, stop, again, other


def test_clipped_growth_keeps_the_exact_lattice_inside_and_puts_the_rest_on_the_border(covering):
    cfg, g, *_ = covering
    d = cfg.d_max
    pos, sites = g.network.positions, _sites(g)
    on_lattice = np.linalg.norm(pos - sites, axis=1) <= 1e-12
    inside = lattice(UNIT, d, origin=cfg.anchors[0])
    # the lattice part is exactly the lattice in Omega, designed at the designers' separation
    assert on_lattice.sum() == len(inside)
    assert cKDTree(inside).query(pos[on_lattice])[0].max() <= 1e-12
    for k, st in enumerate(g.steps, start=3):
        s = np.linalg.norm(sites[st.designers[0]] - sites[st.designers[1]])
        assert abs(s - d) <= 1e-12
        assert np.abs(np.linalg.norm(sites[k] - sites[list(st.designers)], axis=1) - s).max() <= 1e-12
    # the others: refused designs (sites outside Omega) clipped onto its boundary, all distinct
    border = ~on_lattice
    assert not poly_.contains(UNIT, sites[border], 1e-9).any()
    assert poly_.distance_to_boundary(UNIT, pos[border]).max() <= 1e-12
    np.testing.assert_allclose(pos[border], poly_.project(UNIT, sites[border]), atol=1e-15)
    assert cKDTree(pos).query(pos, 2)[0][:, 1].min() >= E.CLIP_SEPARATION * d - 1e-12
    # every site is a lattice point within d_MAX of Omega (one ring past the border)
    ring = lattice(UNIT, d, origin=cfg.anchors[0], margin=d)
    assert cKDTree(ring).query(sites)[0].max() <= 1e-12


@pytest.mark.parametrize("d", [0.25, 0.2])
def test_clipped_growth_covers_the_square_with_a_count_bounded_by_the_lattice_density(registered, d):
    cfg = _cfg(d, per_side=30)
    g = registered.grow(E.NAME, cfg, seed=0, min_beacons=cfg.budget)
    pos = g.network.positions
    n = len(pos)
    # every point of Omega sees 3 beacons within d_MAX: raster, boundary and every face of the
    # arrangement of the d_MAX circles (grid.arrangement_points)
    assert visible_counts(_dense_checks(UNIT, pos, d), pos, d).min() >= 3
    assert np.isfinite(g.variance).all() and g.covered_at is not None and g.covered_at <= n
    # count versus the analytic density rho = 2 / (sqrt(3) d^2): each lattice site's Voronoi
    # hexagon (area 1 / rho, circumradius R = d / sqrt(3)) lies within R of it, and every site
    # is in Omega + disc(d) (previous test), so
    #   rho |Omega - disc(R)| <= #lattice in Omega <= n <= #sites <= rho |Omega + disc(d + R)|
    rho, r = lattice_density(d), d / math.sqrt(3)
    n_in = len(lattice(UNIT, d, origin=cfg.anchors[0]))
    n_ring = len(lattice(UNIT, d, origin=cfg.anchors[0], margin=d))
    assert rho * (1 - 2 * r) ** 2 <= n_in <= n <= n_ring <= rho * (1 + 4 * (d + r) + math.pi * (d + r) ** 2)
    # the border's cost: the excess over rho S is a strip along the perimeter of width w d with
    # w measured 0.79 (d = 0.25: 33 beacons, rho S = 18.5), 1.00 (0.2: 52 vs 28.9), 0.82 (0.137:
    # 89 vs 61.5), 0.94 (0.1: 159 vs 115.5); the rigorous bound above allows w <= 2.07 at 0.25
    w = (n - rho * 1.0) / (rho * 4 * d)
    assert 0.5 < w < 1.25


def test_growth_is_deterministic_and_independent_of_the_link_losses(covering):
    _, full, stop, again, other = covering
    np.testing.assert_array_equal(stop.network.positions, again.network.positions)
    assert [s.consensus_ticks for s in stop.steps] == [s.consensus_ticks for s in again.steps]
    # the seed only drives the lossy consensus: ticks change, the exact design does not
    np.testing.assert_array_equal(stop.network.positions, other.network.positions)
    assert [s.consensus_ticks for s in stop.steps] != [s.consensus_ticks for s in other.steps]
    # grow's sample-raster stop is a prefix of the run to exhaustion
    np.testing.assert_array_equal(full.network.positions[: len(stop.network)], stop.network.positions)


def test_quality_against_the_grid_baseline_and_algorithm5(registered):
    cfg = G.Config(per_side=40)  # the experiment's configuration (anchors, d_MAX 0.25)
    polygon = cfg.validated()
    runs = {s: registered.grow(s, cfg, seed=0) for s in (E.NAME, "grid", "algorithm5")}
    m = {s: g.metrics(cfg, polygon) for s, g in runs.items()}
    eq = m[E.NAME]
    # measured (per_side 40, seed 0): beacons 33 / 48 / 42; U 0.25 / 2.0 / 0.66 m^2;
    # mean 0.050 / 0.069 / 0.043 m^2; fraction < 0.1: 0.919 / 0.850 / 0.954
    assert all(x["covered"] == 1.0 for x in m.values())
    assert eq["beacons"] + 5 <= m["algorithm5"]["beacons"] and eq["beacons"] + 5 <= m["grid"]["beacons"]
    assert eq["U"] < 0.5 * m["algorithm5"]["U"] and eq["U"] < 0.5 * m["grid"]["U"]
    # with the equilateral deployment's beacon count neither baseline covers Omega yet
    for s in ("grid", "algorithm5"):
        at = runs[s].at(eq["beacons"])
        assert at["beacons"] == eq["beacons"] and at["covered"] < 0.99
    # the default config's anchors are the lattice of the first tests
    np.testing.assert_allclose(np.asarray(cfg.anchors), np.asarray(_anchors(0.25)), atol=1e-15)


def test_bad_border():
    with pytest.raises(ValueError, match="border"):
        E.chooser(G.Config(), UNIT, np.random.default_rng(0), border="wrap")


def test_it_grows_through_the_registry_in_the_experiments_seed_order():
    assert G.STRATEGIES[-1] == E.NAME  # appended: every other strategy keeps its seed (seed + index)
    g = G.grow(E.NAME, _cfg(0.25), seed=0)
    assert g.covered_at is not None
