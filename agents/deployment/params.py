"""Default parameters of the deployment experiments (design.md, "Parameters"): the ONE place.

Units: metres, m^2, rad^2.
"""

from __future__ import annotations

import math

from beaconswarm.agents.localization import params as thesis

D_MAX = 0.25
"""Maximum beacon-to-robot sensing distance d_MAX (Sec. 4.3.2); triangle-grid side (Fig. 50)."""

BEACON_VAR = thesis.BEACON_VAR
"""sigma_B^2 of the anchor beacons' positions, m^2 (isotropic)."""

BEARING_VAR = thesis.BEARING_VAR
"""sigma_A^2 of every bearing measurement, rad^2 (Fig. 45)."""

GOOD_VARIANCE = 0.1
"""A point is well localized when its predicted variance is below this, m^2 (Sec. 6.2.1)."""

VARIANCE_CAP = thesis.MAP_SATURATION
"""Variances are saturated here for metrics and display (uncovered points count as the cap)."""

def self_range(d_max: float) -> float:
    """A beacon's bearing range for a given d_MAX, m (see ``SELF_RANGE``)."""
    return 2.0 * d_max


def separation(d_max: float) -> float:
    """The exclusion radius for a given d_MAX, m (see ``SEPARATION``)."""
    return d_max / math.sqrt(3.0)


SELF_RANGE = self_range(D_MAX)
"""How far a static beacon's bearing sensor sees other beacons when it localizes itself.

A new vertex of the triangle grid is sqrt(3) d_MAX from the third beacon of its designing
triplet (Fig. 29): with d_MAX alone no new beacon could triangulate, so beacons (static, free to
integrate) get a longer range; robots keep d_MAX.
"""

SEPARATION = separation(D_MAX)
"""Omega-bar excludes points closer than this to an existing beacon ("taken locations").

d_MAX / sqrt(3) is the circumradius of a grid triangle: a beacon nearer than that to another lies
in cells that beacon already serves. Anything <= d_MAX / 2 admits the midpoint of the designers'
edge, where (with the correct variance, finite on the beacon lines) Algorithm 4's minimum sits.
"""

GRID_POINTS = 100
"""Sample points per side of the unit square for maps and metrics (cell centres)."""

BUDGET = 150
"""Beacon budget of one growth run (anchors included)."""

ANCHORS = (
    (0.5 - D_MAX / 2, 0.5 - D_MAX * math.sqrt(3) / 6),
    (0.5 + D_MAX / 2, 0.5 - D_MAX * math.sqrt(3) / 6),
    (0.5, 0.5 + D_MAX * math.sqrt(3) / 3),
)
"""Three anchors: an equilateral triangle of side d_MAX with its centroid at the square's centre."""

CONSENSUS_LOSS = (0.0, 0.2, 0.5)
"""Message-loss probabilities of the consensus demonstration."""

GROWTH_LOSS = 0.2
"""Message loss on the designers' link while the self-configuring networks grow."""

CONSENSUS_TICKS = 200
"""Tick limit of one consensus run (the acknowledged exchange needs a handful)."""

SEARCH_COARSE = 41
"""Coarse-to-fine candidate search: points per side of the first lattice (about 6 mm apart)."""

SEARCH_FINE = 9
"""Coarse-to-fine candidate search: points per side of each refinement lattice."""

SEARCH_LEVELS = 6
"""Coarse-to-fine candidate search: refinement levels after the coarse one."""

SEARCH_KEEP = 8
"""Coarse-to-fine candidate search: best points refined at each level."""

REPAIR_SHRINK = 0.8
"""Self-configuring growth stalled before coverage: shrink the exclusion radius by this ..."""

REPAIR_FLOOR = 0.4
"""... down to this fraction of SEPARATION."""

CONSENSUS_TRIALS = 200
"""Agreements per loss probability in the experiment's consensus statistics."""

HOP_RUNS = 400
"""Monte Carlo re-deployments of Algorithm 5's network in the hop analysis."""

TICK_BUDGET_S = 0.050
"""One beacon tick: a candidate design must fit in it (benchmark)."""

# --------------------------------------------------------------------------- the designer protocol
# (agents.deployment.node), in ticks of the run

ANNOUNCE_REPEATS = 6
"""A beacon repeats a changed announcement after 1, 2, 4, ... ticks, this many times (lossy radio)."""

AGREE_TICKS = 60
"""An attempt whose consensus has not decided after this many ticks is retried (partner silent)."""

CLAIM_TICKS = 40
"""A claim not answered by every voter within this many ticks is withdrawn."""

SILENT_VOTER_CLAIMS = 2
"""A voter that left this many claims in a row unanswered (each asked again and again for
``CLAIM_TICKS`` ticks: over a lossy radio a live beacon answers one of them) is presumed dead and
no longer asked to vote; it still stands where it was (the taken set keeps it) and is asked
again as soon as anything of it is heard."""

CLAIM_LEASE = 150
"""A pending claim not heard of for this many ticks may have been placed: it counts as a beacon."""

CLAIM_RENEW = 20
"""While a deployer carries a beacon, its claim's leader repeats the claim this often."""

RETRY_TICKS = 10
"""First back-off before a withdrawn or timed-out attempt is retried (doubles, up to 16x)."""

MAX_ATTEMPTS = 4
"""Failed attempts after which a task is dropped (recorded)."""

REPAIR_DELAY = 30
"""A task with no acceptable point retries with a smaller exclusion radius after this many ticks
(so the growth front fills what it can first, as the library repairs only once stalled)."""

PARTNER_TIMEOUT = 300
"""A partner that has not heard its leader on a task for this many ticks drops it (recorded)."""

RESOLVED_KEPT = 8
"""Announcements carry this many of the beacon's most recently resolved claims."""

RELOCALIZE = 0.8
"""A placed beacon localizes itself again when a triplet it has come to know predicts less than
this fraction of its current variance (its first neighbours are rarely its best)."""

WANT_RETRY = 4
"""A beacon that lacks a neighbour's announcement to design asks for it (``Announce.want``) this often ..."""

WANT_REPEATS = 5
"""... this many times per neighbour, then every ``WANT_SLOW`` ticks while it still lacks it (a
partition may heal; a dead neighbour keeps it asking, so such a run lasts its duration)."""

WANT_SLOW = 50

DELIVERY_TICKS = 50
"""A carried beacon reported dropped that has not announced itself after this many ticks is
taken as lost (its drop refused): the claim is withdrawn and the task retried."""

REFINE_TOL = 1e-4
"""refine: a beacon re-announces a refined estimate only if it moved by more than this, m."""

NEED_REPEATS = 10
"""A new beacon that cannot localize asks its neighbours to announce themselves this many more
times (every 32 ticks), then gives up (recorded ``unlocalized``)."""

HOLE_MARGIN = 0.015
"""A designer's local map counts a sample point covered only within d_max minus this (m) of
three believed beacons: the beliefs are off by about this much (beacon RMS error ~4 cm at the
far hops), and a repair left undone for a point believed covered leaves a hole in truth."""
