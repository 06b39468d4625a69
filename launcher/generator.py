"""``swarm new`` / ``swarm run --beacons N --robots M``: scenarios of any size from a few options.

:func:`generate` builds a scenario (:class:`agents.scenario.Scenario`, validated) from an
:class:`Options`; :func:`render` writes it as commented TOML (a header naming the command and
every option that made it, a short comment on each section); :func:`scenario` is what ``swarm
run --beacons`` runs: the TOML :func:`render` writes, parsed back, so a run without a file is
the run of the file ``swarm new`` writes (same digest). Every random draw comes from one
``numpy.random.default_rng(seed)`` in a fixed order: the same options give the same bytes.

Defaults hold at any size: an auto-sized mission has one beacon per ``CELL_M``^2 = 0.25 m^2 (the
density of :func:`launcher.scenarios.sized.swarm_scenario`); sensor and radio range are twice the
beacon pitch (``RANGE_M / CELL_M``, the bench's), widened until every point of the mission has 3
beacons in range; beacon variance, coverage grid, radius and speed scale with the mission.

The argparse part (:func:`add_arguments`, :func:`options_from_args`, :func:`given`) imports
nothing heavy, so ``swarm --help`` stays instant; the geometry imports numpy when it runs.
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beaconswarm.launcher.errors import UsageError

if TYPE_CHECKING:
    import numpy as np

    from beaconswarm.agents import scenario as scn

#: Beacon layouts (``--layout``): an equilateral-triangle lattice, uniform random positions, or a
#: square grid jittered by +-JITTER of its pitch.
LAYOUTS = ("triangle", "random", "jittered")
#: What the robots do (``--paths``): the thesis's typical trajectory, a loop of random
#: waypoints, or the ``coverage`` behaviour with a ``[coverage]`` table.
PATHS = ("thesis", "waypoints", "coverage")
#: Built-in missions (``--mission``); anything else is a ``.toml`` / ``.json`` polygon file.
MISSIONS = ("square", "L", "corridor")
MISSION_FILES = (".toml", ".json")
#: Radio presets (``--radio``).
RADIOS = ("ideal", "lossy", "bursty", "partitioned")

DEFAULT_BEACONS = 9
DEFAULT_ROBOTS = 3
DEFAULT_DURATION = 15.0
#: Tick length, s (every shipped scenario's).
DT = 0.1
#: Narrowest part of an auto-sized mission, m: the thesis's trajectory (0.8 m straight, then a
#: circle of 0.4 m radius) needs about 1.2 m x 0.8 m.
MIN_WIDTH = 1.5
#: Area per unit of a built-in mission's side squared, and its narrowest part per unit side.
_SHAPE = {"square": (1.0, 1.0), "L": (0.75, 0.5), "corridor": (0.2, 0.2)}

#: Lattice beacons keep this fraction of the beacon pitch from the walls and obstacles ...
LATTICE_MARGIN = 0.25
#: ... random beacons, robots and waypoints this fraction of their pitch (almost uniform, never
#: on a wall).
RANDOM_MARGIN = 0.05
#: Jittered grid: each beacon moves by up to this fraction of the pitch per axis (the bench's).
JITTER = 0.3
#: A robot starts at least this fraction of the beacon pitch from every beacon, and of the robot
#: pitch (sqrt(area / robots)) from every other robot.
CLEARANCE = 0.25
#: Beacon position standard deviation per unit of beacon pitch (0.01 m at the bench's 0.5 m).
SIGMA_PER_PITCH = 0.02
#: Waypoints per robot (a loop), their speed (m/s) and the points a leg is checked at.
WAYPOINTS = 4
WAYPOINT_SPEED = 0.3
_LEG_CHECKS = 24
#: Preset radios: Bernoulli loss of ``lossy`` (the bench's), Gilbert-Elliott of ``bursty``
#: (bad runs of 1 / p_bg = 2 ticks, a bad fraction of 0.05 / 0.55 = 9 %).
LOSSY_P = 0.1
BURSTY = {"p_gb": 0.05, "p_bg": 0.5, "loss_good": 0.0, "loss_bad": 1.0}
#: Coverage: grid cells over the mission's box (the thesis's 0.01 m on the unit square), and the
#: sensing radius and speed in cells (0.2 m and 0.2 m/s there).
COVERAGE_CELLS = 10_000
COVERAGE_RADIUS_CELLS = 20
COVERAGE_SPEED_CELLS = 20
#: ``[deployment]`` budget when the run has room (``agents.deployment.params.BUDGET``).
DEPLOYMENT_BUDGET = 150
#: Rejection sampling gives up after this many batches (a mission with no free room).
_MAX_BATCHES = 400


@dataclass(frozen=True)
class Options:
    """What ``swarm new`` takes. ``None`` fields are resolved by :func:`resolve`: ``paths`` is
    ``coverage`` with ``coverage`` else ``thesis``; ``size`` (m) is chosen from the agent count
    (built-in missions only: a file gives its own); ``name`` from the mission and counts."""

    beacons: int = DEFAULT_BEACONS
    robots: int = DEFAULT_ROBOTS
    layout: str = "triangle"
    paths: str | None = None
    mission: str = "square"
    size: float | None = None
    radio: str = "lossy"
    deployment: bool = False
    coverage: bool = False
    seed: int = 0
    duration: float = DEFAULT_DURATION
    name: str | None = None


@dataclass(frozen=True)
class Generated:
    """A generated scenario: the resolved options, the scenario as its file says it (behaviours
    unresolved, like :func:`launcher.scenarios.sized.swarm_scenario`'s) and the comment lines of each
    section of its TOML (``header``, ``mission``, ``beacons``, ``robots``, ``sensors``, ``radio``,
    ``deployment``, ``coverage``)."""

    options: Options
    scenario: scn.Scenario
    notes: dict[str, tuple[str, ...]] = field(default_factory=dict)


# --------------------------------------------------------------------------- command line


def add_arguments(parser: argparse._ActionsContainer, *, seed_and_duration: bool = True) -> None:
    """The generator's options on ``parser`` (``swarm new``; ``swarm run``, whose own ``--seed``
    and ``--duration`` then feed the generator: ``seed_and_duration=False``). Every default is
    None (False for flags), so :func:`given` tells what was given; :func:`resolve` fills them."""
    parser.add_argument("--beacons", type=int, default=None, metavar="N", help=f"beacons (default {DEFAULT_BEACONS})")
    parser.add_argument("--robots", type=int, default=None, metavar="M", help=f"robots (default {DEFAULT_ROBOTS})")
    parser.add_argument("--layout", default=None, metavar="|".join(LAYOUTS),
                        help="beacon placement: a triangle lattice, uniform random, or a square grid jittered by "
                             f"+-{JITTER:g} of its pitch (default triangle)")
    parser.add_argument("--paths", default=None, metavar="|".join(PATHS),
                        help="the robots: the thesis's typical trajectory, a loop of random waypoints, or the coverage "
                             "behaviour with a [coverage] table (default thesis)")
    parser.add_argument("--mission", default=None, metavar="square|L|corridor|FILE",
                        help="mission: an S x S square, an L (S x S, its north-east quarter cut away), an S x S/5 corridor, "
                             "or a polygon file: JSON [[x, y], ...] or {\"mission\": [...], \"obstacles\": [...]}, TOML "
                             "mission = [...] (+ obstacles) (default square)")
    parser.add_argument("--size", type=float, default=None, metavar="S",
                        help=f"mission side S, m (default: one beacon per 0.25 m^2, at least {MIN_WIDTH:g} m across)")
    parser.add_argument("--radio", default=None, metavar="|".join(RADIOS),
                        help=f"radio preset: no loss; Bernoulli p = {LOSSY_P:g}; Gilbert-Elliott bursts; or no loss and a "
                             "partition splitting the swarm in two halves over the middle third of the run (default lossy)")
    parser.add_argument("--deployment", action="store_true",
                        help="add a [deployment] table: the beacons (>= 3) are the anchors that grow the network")
    parser.add_argument("--coverage", action="store_true", help="add a [coverage] table (the same as --paths coverage)")
    parser.add_argument("--name", default=None, help="scenario name (default <mission>-b<N>-r<M>)")
    if seed_and_duration:
        from beaconswarm.launcher.commands.arguments import positive_float, seed

        parser.add_argument("--seed", type=seed, default=None, help="seed of the placement and of the run (default 0)")
        parser.add_argument("--duration", type=positive_float, default=None,
                            help=f"simulated seconds (default {DEFAULT_DURATION:g})")


#: The generator's own options (``--seed`` and ``--duration`` are also ``swarm run``'s).
_OWN = ("beacons", "robots", "layout", "paths", "mission", "size", "radio", "deployment", "coverage", "name")


def given(args: argparse.Namespace) -> list[str]:
    """The generator options given on the command line (``--seed``/``--duration`` left out), as
    ``--option`` strings in :func:`add_arguments`'s order."""
    return [f"--{name}" for name in _OWN if getattr(args, name, None) not in (None, False)]


def options_from_args(args: argparse.Namespace) -> Options:
    """The :class:`Options` of parsed arguments (anything not given keeps its default)."""
    values = {name: getattr(args, name) for name in (*_OWN, "seed", "duration") if getattr(args, name, None) is not None}
    return Options(**values)


def command_line(o: Options) -> str:
    """The ``swarm new`` command of resolved options, every option written out."""
    words = ["swarm", "new", "--beacons", str(o.beacons), "--robots", str(o.robots), "--layout", o.layout,
             "--paths", str(o.paths), "--mission", o.mission]
    if o.size is not None:
        words += ["--size", repr(o.size)]
    words += ["--radio", o.radio]
    words += ["--deployment"] if o.deployment else []
    words += ["--seed", str(o.seed), "--duration", repr(o.duration), "--name", str(o.name)]
    # A comment is one line: a file name with a line break in it is written escaped.
    return " ".join(shlex.quote(w) for w in words).encode("unicode_escape").decode("ascii")


# --------------------------------------------------------------------------- options


def _count(value: Any, option: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise UsageError(f"{option}: expected a count >= 0, got {value!r}")
    return value


def _auto_size(kind: str, beacons: int, robots: int) -> float:
    """Side of a built-in mission, m: one beacon (or robot, if more) per CELL_M^2, and at least
    MIN_WIDTH across its narrowest part; rounded up to 3 significant digits."""
    from beaconswarm.launcher.scenarios.sized import CELL_M

    area_per_side2, narrow_per_side = _SHAPE[kind]
    side = max(math.sqrt(CELL_M**2 * max(beacons, robots, 1) / area_per_side2), MIN_WIDTH / narrow_per_side)
    return _round_up(side)


def resolve(o: Options) -> Options:
    """``o`` checked and with every None resolved (idempotent). Raises :class:`UsageError` naming
    the option: a negative count, no agent, more than ``MAX_AGENTS``, ``--deployment`` with fewer
    than 3 beacons, coverage without robots, an unknown layout / paths / mission / radio, a size
    <= 0 (or with a mission file), a seed, duration or name out of the schema's bounds."""
    from beaconswarm.agents.scenario.schema import MAX_AGENTS, MAX_COORDINATE, MAX_DURATION, MAX_NAME_LENGTH, MAX_SEED, MAX_TICKS
    from beaconswarm.bus.keys import check_name

    beacons, robots = _count(o.beacons, "--beacons"), _count(o.robots, "--robots")
    if beacons + robots == 0:
        raise UsageError("--beacons/--robots: a scenario needs at least one agent")
    for option, value, known in (("--layout", o.layout, LAYOUTS), ("--radio", o.radio, RADIOS)):
        if value not in known:
            raise UsageError(f"{option}: expected one of {', '.join(known)}, got {value!r}")
    if o.paths is not None and o.paths not in PATHS:
        raise UsageError(f"--paths: expected one of {', '.join(PATHS)}, got {o.paths!r}")
    if o.coverage and o.paths not in (None, "coverage"):
        raise UsageError(f"--coverage: coverage robots follow no path; leave out --paths {o.paths} (or use --paths coverage)")
    coverage = o.coverage or o.paths == "coverage"
    if coverage and robots == 0:
        raise UsageError(f"{'--coverage' if o.coverage else '--paths coverage'}: [coverage] needs at least one robot (--robots)")
    if o.deployment and beacons < 3:
        raise UsageError(f"--deployment: the beacons are the anchors of the deployment, at least 3 (--beacons), got {beacons}")
    budget = min(DEPLOYMENT_BUDGET, MAX_AGENTS - beacons - robots) if o.deployment else 0
    if beacons + robots > MAX_AGENTS or (o.deployment and budget < 1):
        extra = " and at least one beacon to deploy" if o.deployment else ""
        raise UsageError(f"--beacons/--robots: {beacons} beacons and {robots} robots{extra} are more than the "
                         f"{MAX_AGENTS} agents a run holds (MAX_AGENTS)")
    if not isinstance(o.mission, str) or not (o.mission in MISSIONS or o.mission.lower().endswith(MISSION_FILES)):
        raise UsageError(f"--mission: expected {', '.join(MISSIONS)} or a .toml/.json polygon file, got {o.mission!r}")
    size = o.size
    if o.mission not in MISSIONS:
        if size is not None:
            raise UsageError(f"--size: the mission file {o.mission} gives the mission's size; leave out --size")
    elif size is None:
        size = _auto_size(o.mission, beacons, robots)
    elif isinstance(size, bool) or not isinstance(size, (int, float)) or not 0 < size <= MAX_COORDINATE:
        raise UsageError(f"--size: expected a side in m, more than 0 and at most {MAX_COORDINATE:g}, got {size!r}")
    if isinstance(o.seed, bool) or not isinstance(o.seed, int) or not 0 <= o.seed <= MAX_SEED:
        raise UsageError(f"--seed: expected an integer from 0 to {MAX_SEED}, got {o.seed!r}")
    duration = o.duration
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not DT <= duration <= min(MAX_DURATION, MAX_TICKS * DT):
        raise UsageError(f"--duration: expected simulated seconds from one tick ({DT} s) to {MAX_TICKS * DT:g} s, got {duration!r}")
    name = o.name if o.name is not None else f"{_mission_label(o.mission)}-b{beacons}-r{robots}"
    try:
        check_name(name, "scenario name")
    except ValueError as exc:
        raise UsageError(f"--name: {exc}") from None
    if len(name) > MAX_NAME_LENGTH:
        raise UsageError(f"--name: {len(name)} characters, more than {MAX_NAME_LENGTH}")
    return replace(o, paths="coverage" if coverage else (o.paths or "thesis"), coverage=coverage,
                   size=None if size is None else float(size), duration=float(duration), name=name)


def _describe_mission(o: Options) -> str:
    """The mission in words, for its comment."""
    s = o.size or 0.0
    if o.mission == "square":
        return f"a {s:g} m x {s:g} m square"
    if o.mission == "L":
        return f"an L-shaped {s:g} m x {s:g} m room, its north-east quarter cut away"
    if o.mission == "corridor":
        return f"a {s:g} m x {s / 5:g} m corridor"
    return f"the polygon of {o.mission}"


def _mission_label(mission: str) -> str:
    """A name chunk for the mission: its kind, or the file's stem made a valid key chunk."""
    if mission in MISSIONS:
        return mission
    return re.sub(r"[^A-Za-z0-9_.-]", "_", Path(mission).stem)[:32] or "mission"


# --------------------------------------------------------------------------- the mission


@dataclass(frozen=True, eq=False)
class _Region:
    """The free part of the mission: ``mission`` (K, 2), counter-clockwise, minus ``obstacles``
    (each (K_i, 2)); ``area`` m^2, bounding box ``lo`` / ``hi`` (2,)."""

    mission: np.ndarray
    obstacles: tuple[np.ndarray, ...]
    area: float
    lo: np.ndarray
    hi: np.ndarray

    def free(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points (P, 2) are inside the mission, outside every obstacle and at least
        ``margin`` m from every wall: (P,) bool. In chunks, so that P x K stays small."""
        import numpy as np

        from beaconswarm.agents import polygon

        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.zeros(len(pts), dtype=bool)
        step = max(1, 2**18 // (len(self.mission) + sum(len(o) for o in self.obstacles)))
        for first in range(0, len(pts), step):
            p = pts[first:first + step]
            ok = polygon.contains(self.mission, p)
            if margin > 0:
                ok &= polygon.distance_to_boundary(self.mission, p) >= margin
            for o in self.obstacles:
                ok &= ~polygon.contains(o, p)
                if margin > 0:
                    ok &= polygon.distance_to_boundary(o, p) >= margin
            out[first:first + step] = ok
        return out


def _builtin_mission(kind: str, s: float) -> list[list[float]]:
    """The vertices of a built-in mission of side ``s`` (m), counter-clockwise from (0, 0)."""
    if kind == "square":
        return [[0.0, 0.0], [s, 0.0], [s, s], [0.0, s]]
    if kind == "L":  # the north-east quarter cut away, as launcher/scenarios/deploy_lshape.toml
        return [[0.0, 0.0], [s, 0.0], [s, s / 2], [s / 2, s / 2], [s / 2, s], [0.0, s]]
    return [[0.0, 0.0], [s, 0.0], [s, s / 5], [0.0, s / 5]]


def read_mission_file(path: str) -> tuple[list[list[float]], list[list[list[float]]]]:
    """The mission polygon and obstacles of a ``.json`` (``[[x, y], ...]`` or ``{"mission": [...],
    "obstacles": [...]}``) or ``.toml`` (``mission = [...]``, optional ``obstacles``) file, m.
    Checked: simple polygons, obstacles inside the mission, the schema's bounds
    (``MAX_VERTICES``, ``MAX_OBSTACLES``, ``MAX_COORDINATE``). Raises :class:`UsageError`
    naming ``--mission`` and the file."""
    import json
    import tomllib

    import numpy as np

    from beaconswarm.agents import polygon
    from beaconswarm.agents.scenario.schema import MAX_COORDINATE, MAX_FILE_BYTES, MAX_OBSTACLES, MAX_VERTICES

    where = f"--mission: {path}"
    try:
        with open(path, "rb") as file:
            data = file.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise UsageError(f"{where}: no such file") from None
    except OSError as exc:
        raise UsageError(f"{where}: cannot read it: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise UsageError(f"{where}: more than {MAX_FILE_BYTES // 2**20} MiB")
    try:
        raw: Any = json.loads(data) if path.lower().endswith(".json") else tomllib.loads(data.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise UsageError(f"{where}: not valid {'JSON' if path.lower().endswith('.json') else 'TOML'}: {str(exc)[:200]}") from None
    if isinstance(raw, list):
        raw = {"mission": raw}
    if not isinstance(raw, dict) or "mission" not in raw:
        raise UsageError(f"{where}: expected a polygon [[x, y], ...] or a table with a mission polygon (and obstacles)")
    unknown = sorted(set(raw) - {"mission", "obstacles"})
    if unknown:
        raise UsageError(f"{where}: unknown key {unknown[0]!r} (expected mission and obstacles)")
    obstacles = raw.get("obstacles", [])
    if not isinstance(obstacles, list) or len(obstacles) > MAX_OBSTACLES:
        raise UsageError(f"{where}: obstacles: expected a list of at most {MAX_OBSTACLES} polygons")
    polygons = [("mission", raw["mission"])] + [(f"obstacles[{i}]", o) for i, o in enumerate(obstacles)]
    checked = []
    for key, vertices in polygons:
        try:
            array = np.asarray(vertices, dtype=float)
        except (ValueError, TypeError):
            raise UsageError(f"{where}: {key}: expected a list of [x, y] points") from None
        if array.ndim != 2 or array.shape[1:] != (2,):
            raise UsageError(f"{where}: {key}: expected a list of [x, y] points, got shape {array.shape}")
        if not np.isfinite(array).all() or np.abs(array).max() > MAX_COORDINATE:
            raise UsageError(f"{where}: {key}: coordinates must be finite and within +-{MAX_COORDINATE:g} m")
        try:
            polygon.validate_polygon(array, key)
        except ValueError as exc:
            raise UsageError(f"{where}: not a simple polygon: {exc}") from None
        checked.append(array.tolist())
    if sum(len(p) for p in checked) > MAX_VERTICES:
        raise UsageError(f"{where}: {sum(len(p) for p in checked)} vertices, more than {MAX_VERTICES} (MAX_VERTICES)")
    mission = np.asarray(checked[0])
    for i, o in enumerate(checked[1:]):
        if not polygon.contains(mission, np.asarray(o)).all():
            raise UsageError(f"{where}: obstacles[{i}] is not inside the mission polygon")
    return checked[0], checked[1:]


def _region(mission: list[list[float]], obstacles: list[list[list[float]]]) -> _Region:
    import numpy as np

    from beaconswarm.agents import polygon

    m = polygon.validate_polygon(np.asarray(mission, dtype=float), "mission")
    obs = tuple(polygon.validate_polygon(np.asarray(o, dtype=float), "obstacle") for o in obstacles)
    area = polygon.area(m) - sum(polygon.area(o) for o in obs)
    if not area > 0:
        raise UsageError("--mission: the obstacles leave no free area")
    return _Region(m, obs, area, m.min(axis=0), m.max(axis=0))


# --------------------------------------------------------------------------- placement


def _sample(rng: np.random.Generator, region: _Region, n: int, margin: float) -> np.ndarray:
    """``n`` points (n, 2) uniform in the free region, at least ``margin`` m from the walls
    (rejection from the bounding box). Raises :class:`UsageError` if the region has no room."""
    import numpy as np

    fill = region.area / float(np.prod(region.hi - region.lo))
    batch = max(64, int(1.5 * n / fill) + 16)
    found: list[np.ndarray] = []
    have = 0
    for _ in range(_MAX_BATCHES):
        if have >= n:
            break
        cand = region.lo + rng.random((batch, 2)) * (region.hi - region.lo)
        cand = cand[region.free(cand, margin)]
        found.append(cand)
        have += len(cand)
    if have < n:
        raise UsageError(f"--mission: no room for {n} points at least {margin:.3g} m from its walls")
    return np.concatenate(found)[:n]


def _fit_lattice(points_at: Any, n: int, pitch: float) -> tuple[np.ndarray, float]:
    """The coarsest lattice with at least ``n`` free points, by bisection on its pitch (m):
    ``points_at(pitch) -> (P, 2)``. Returns (its points, its pitch)."""
    lo, hi = pitch / 4, pitch * 4
    pts_lo = points_at(lo)
    while len(pts_lo) < n:
        lo /= 4
        if lo < pitch * 1e-4:
            raise UsageError(f"--mission: no lattice fits {n} beacons at the margin from its walls")
        pts_lo = points_at(lo)
    pts_hi = points_at(hi)
    if len(pts_hi) >= n:
        return pts_hi, hi
    while hi / lo > 1.0 + 1e-4:
        mid = math.sqrt(lo * hi)
        pts = points_at(mid)
        if len(pts) >= n:
            lo, pts_lo = mid, pts
        else:
            hi = mid
    return pts_lo, lo


def _keep_inner(region: _Region, points: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """The ``n`` of ``points`` (P, 2) farthest from the walls (ties: lattice order), then ordered
    by (y, x): a lattice cut to exactly n beacons loses points at its edges, not holes inside.
    Returns (points (n, 2), how many were left out)."""
    import numpy as np

    from beaconswarm.agents import polygon

    wall = polygon.distance_to_boundary(region.mission, points)
    for o in region.obstacles:
        wall = np.minimum(wall, polygon.distance_to_boundary(o, points))
    keep = np.sort(np.argsort(-np.round(wall, 9), kind="stable")[:n])
    kept = points[keep]
    return kept[np.lexsort((kept[:, 0], kept[:, 1]))], len(points) - n


def _beacon_positions(o: Options, region: _Region, rng: np.random.Generator) -> tuple[np.ndarray, list[str]]:
    """The beacons' positions (N, 2) in ``o.layout`` and the comment lines that say how."""
    import numpy as np

    from beaconswarm.agents.deployment.grid import lattice

    n = o.beacons
    if n == 0:
        return np.zeros((0, 2)), ["No beacons: the robots cannot localize (localize = false)."]
    pitch = math.sqrt(region.area / n)
    centre = (region.lo + region.hi) / 2
    if o.layout == "random":
        margin = RANDOM_MARGIN * pitch
        return _sample(rng, region, n, margin), [
            f"{n} beacons uniform at random in the mission (seeded), at least {margin:.3g} m from the walls."]
    margin = LATTICE_MARGIN * pitch
    if o.layout == "triangle":
        def triangle(d: float) -> np.ndarray:
            pts = lattice(region.mission, d, origin=centre)
            return pts[region.free(pts, margin)]

        pts, d = _fit_lattice(triangle, n, pitch)
        kept, cut = _keep_inner(region, pts, n)
        return kept, [f"{n} beacons on an equilateral triangle lattice of side {d:.4g} m (agents.deployment.grid.lattice), "
                      f"at least {margin:.3g} m from the walls" + _cut(cut)]

    def square(c: float) -> np.ndarray:
        k = np.ceil((region.hi - region.lo) / (2 * c)).astype(int) + 1
        gx, gy = np.meshgrid(centre[0] + c * np.arange(-k[0], k[0] + 1), centre[1] + c * np.arange(-k[1], k[1] + 1))
        pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)
        return pts[region.free(pts, margin)]

    pts, c = _fit_lattice(square, n, pitch)
    kept, cut = _keep_inner(region, pts, n)
    moved = kept + rng.uniform(-JITTER, JITTER, (n, 2)) * c
    # A jitter that would leave the free region keeps that beacon on its grid point.
    moved = np.where(region.free(moved, RANDOM_MARGIN * pitch)[:, None], moved, kept)
    return moved, [f"{n} beacons on a square grid of pitch {c:.4g} m, each moved by up to +-{JITTER:g} x pitch per axis "
                   f"(seeded; as the bench's swarm)" + _cut(cut)]


def _cut(cut: int) -> str:
    return f"; its {cut} point{'s' if cut > 1 else ''} nearest the walls left out." if cut else "."


def _thesis_footprint() -> np.ndarray:
    """Points (K, 2) of the thesis's trajectory in the robot's frame (start at the origin,
    heading +x), m: ``straight_steps`` x ``step`` x ``straight_speed`` straight, then its circle
    (radius turn_speed x step / turn_step, to the left), which it keeps turning on."""
    import numpy as np

    from beaconswarm.agents.scenario.schema import ThesisPath

    p = ThesisPath()
    straight = p.straight_steps * p.step * p.straight_speed
    radius = p.turn_speed * p.step / p.turn_step
    line = np.stack([np.linspace(0.0, straight, 9), np.zeros(9)], axis=-1)
    a = np.linspace(0.0, 2 * np.pi, 36, endpoint=False)
    circle = np.stack([straight + radius * np.sin(a), math.copysign(radius, p.turn_step) * (1 - np.cos(a))], axis=-1)
    return np.concatenate([line, circle])


def _robot_starts(o: Options, region: _Region, beacons: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, list[str]]:
    """Robot poses (M, 3): free starts at least CLEARANCE x pitch from every beacon and from
    each other, and for thesis robots a start and heading from which the whole trajectory stays
    in the mission. What a small or crowded mission cannot give is relaxed step by step (the
    clearances halved twice, then the trajectory let out, then nothing asked), and the comment
    lines say what was reached."""
    import numpy as np
    from scipy.spatial import cKDTree

    m = o.robots
    if m == 0:
        return np.zeros((0, 3)), []
    beacon_clear = CLEARANCE * math.sqrt(region.area / len(beacons)) if len(beacons) else 0.0
    robot_clear = CLEARANCE * math.sqrt(region.area / m)
    margin = RANDOM_MARGIN * math.sqrt(region.area / (m + len(beacons)))
    footprint = _thesis_footprint() if o.paths == "thesis" else None
    tree = cKDTree(beacons) if len(beacons) else None
    # (beacon clearance, robot clearance, trajectory inside): each level is tried for 30 batches.
    levels = [(beacon_clear, robot_clear, True), (beacon_clear / 2, robot_clear / 2, True),
              (beacon_clear / 4, robot_clear / 4, True), (beacon_clear / 4, robot_clear / 4, False), (0.0, 0.0, False)]
    poses: list[tuple[float, float, float]] = []
    let_out = 0  # thesis robots placed without their trajectory checked
    batch = max(256, 8 * m)
    for level, (b_clear, r_clear, contained) in enumerate(levels):
        for _ in range(30 if level < len(levels) - 1 else 1):
            if len(poses) >= m:
                break
            xy = _sample(rng, region, batch, margin)
            theta = rng.uniform(-math.pi, math.pi, batch)
            ok = np.ones(batch, dtype=bool)
            if tree is not None and b_clear > 0:
                ok &= tree.query(xy)[0] >= b_clear
            if footprint is not None and contained:
                c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
                fx, fy = footprint[:, 0], footprint[:, 1]
                world = np.stack([xy[:, :1] + c * fx - s * fy, xy[:, 1:] + s * fx + c * fy], axis=-1)
                ok &= region.free(world.reshape(-1, 2)).reshape(batch, -1).all(axis=1)
            for i in np.flatnonzero(ok):
                if len(poses) >= m:
                    break
                if r_clear > 0 and poses and np.min(np.hypot(*(np.asarray(poses)[:, :2] - xy[i]).T)) < r_clear:
                    continue
                poses.append((float(xy[i, 0]), float(xy[i, 1]), float(theta[i])))
                let_out += footprint is not None and not contained
    starts = np.asarray(poses)
    near_beacon = float(tree.query(starts[:, :2])[0].min()) if tree is not None else math.inf
    near_robot = float(cKDTree(starts[:, :2]).query(starts[:, :2], k=2)[0][:, 1].min()) if m > 1 else math.inf
    apart = [f"{near_beacon:.3g} m or more from every beacon (asked: {beacon_clear:.3g} m)"] if tree is not None else []
    apart += [f"{near_robot:.3g} m or more from each other (asked: {robot_clear:.3g} m)"] if m > 1 else []
    notes = [f"Robots start at random (seeded){', ' + ' and '.join(apart) if apart else ''}."]
    if let_out:
        notes.append(f"{let_out} robots' trajectories may leave the mission: it is too small for the thesis's "
                     "0.8 m straight and 0.4 m circle from every start.")
    return starts, notes


def _waypoints(region: _Region, start: np.ndarray, rng: np.random.Generator, margin: float) -> tuple[list[np.ndarray], bool]:
    """WAYPOINTS random free points (each (2,)) for a robot at ``start`` (2,): each the first of
    16 draws whose leg (from the start or the waypoint before, and for the last one back to the
    first too: the path loops) stays in the free region, checked at _LEG_CHECKS points. Returns
    (waypoints, whether every leg is inside)."""
    import numpy as np

    t = np.linspace(0.0, 1.0, _LEG_CHECKS)[None, :, None]

    def inside(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether the legs a -> b (16, 2) stay free: (16,) bool, one membership test for all."""
        legs = a[:, None, :] + t * (b - a)[:, None, :]
        return region.free(legs.reshape(-1, 2)).reshape(len(legs), -1).all(axis=1)

    points: list[np.ndarray] = []
    clean = True
    for k in range(WAYPOINTS):
        prev = points[-1] if points else start
        cand = _sample(rng, region, 16, margin)
        ok = inside(np.broadcast_to(prev, cand.shape), cand)
        if k == WAYPOINTS - 1:
            ok &= inside(cand, np.broadcast_to(points[0], cand.shape))
        clean &= bool(ok.any())
        points.append(cand[int(np.argmax(ok))])  # the first that fits (the first draw if none does)
    return points, clean


# --------------------------------------------------------------------------- numbers


def _round_up(x: float, digits: int = 3) -> float:
    """``x`` rounded up to ``digits`` significant digits (a short number that is still >= x)."""
    if x <= 0 or not math.isfinite(x):
        return x
    e = math.floor(math.log10(x)) - digits + 1
    y = round(math.ceil(x / 10**e - 1e-9) * 10**e, max(0, -e))
    return float(y if y >= x else round(y + 10**e, max(0, -e)))


def _sig(x: float, digits: int = 3) -> float:
    return float(f"{x:.{digits}g}")


def _decimals(region: _Region) -> int:
    """Decimals that keep positions to ~1e-6 of the mission's extent (short, exact TOML)."""
    extent = float((region.hi - region.lo).max())
    return max(0, 6 - math.floor(math.log10(extent)))


def _point(p: Any, digits: int) -> tuple[float, float]:
    return (round(float(p[0]), digits), round(float(p[1]), digits))


def _face_points(region: _Region, beacons: np.ndarray, r: float) -> np.ndarray:
    """Points (P, 2) of the free region at which the fewest beacons strictly within ``r`` is the
    fewest over the whole region: the count is constant on each face of the arrangement of the
    range circles cut by the walls, every face has a vertex (two circles crossing, a circle
    crossing a wall, a wall's corner) or is a whole disc (its centre), and at a vertex the open
    count is that of its emptiest adjacent face. (``agents.deployment.grid.arrangement_points``
    samples 8 points around each vertex instead; this is 8x fewer queries.)"""
    import numpy as np
    from scipy.spatial import cKDTree

    from beaconswarm.agents import polygon

    found = [beacons, region.mission, *region.obstacles]
    pairs = cKDTree(beacons).query_pairs(2 * r, output_type="ndarray")
    if len(pairs):
        a, b = beacons[pairs[:, 0]], beacons[pairs[:, 1]]
        d = np.linalg.norm(b - a, axis=1)
        mid, h = (a + b) / 2, np.sqrt(np.maximum(r**2 - (d / 2) ** 2, 0.0))
        perp = np.stack([a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]], axis=1) / np.maximum(d, 1e-300)[:, None]
        found += [mid + h[:, None] * perp, mid - h[:, None] * perp]
    for ring in (region.mission, *region.obstacles):
        for p, q in zip(ring, np.roll(ring, -1, axis=0)):  # where each circle crosses the edge p -> q
            pq, rel = q - p, p - beacons
            qa, qb, qc = pq @ pq, 2 * rel @ pq, np.sum(rel * rel, axis=1) - r**2
            disc = qb**2 - 4 * qa * qc
            for sign in (-1.0, 1.0):
                s = (-qb + sign * np.sqrt(np.maximum(disc, 0.0))) / (2 * qa)
                s = s[(disc >= 0) & (s >= 0) & (s <= 1)]
                found.append(p + s[:, None] * pq)
    pts = np.concatenate(found)
    # Closed free region: on an obstacle's wall counts (its faces are on the free side).
    tol = 1e-9 * float((region.hi - region.lo).max())
    ok = polygon.contains(region.mission, pts, tolerance=tol)
    for o in region.obstacles:
        ok &= ~(polygon.inside(o, pts) & (polygon.distance_to_boundary(o, pts) > tol))
    return pts[ok]


def _ranges(region: _Region, beacons: np.ndarray, n_agents: int) -> tuple[float, int, float]:
    """Sensor and radio range, m: RANGE_M / CELL_M (2, the bench's) beacon pitches, widened until
    every point of the free region has 3 beacons strictly within range (checked on every face of
    the circles' arrangement, :func:`_face_points`; sight lines through obstacles are not
    counted out). Returns (range, the fewest beacons any point has in range, the beacon pitch);
    without 3 beacons, 2 agent pitches (fewest 0)."""
    import numpy as np
    from scipy.spatial import cKDTree

    from beaconswarm.launcher.scenarios.sized import CELL_M, RANGE_M

    if len(beacons) < 3:
        pitch = math.sqrt(region.area / n_agents)
        return _round_up(RANGE_M / CELL_M * pitch), 0, pitch
    pitch = math.sqrt(region.area / len(beacons))
    tree = cKDTree(beacons)
    r = _round_up(RANGE_M / CELL_M * pitch)
    while True:
        pts = _face_points(region, beacons, r)
        seen = tree.query_ball_point(pts, r * (1 - 1e-9), return_length=True)
        if seen.min() >= 3:
            return r, int(seen.min()), pitch
        # Widen to the farthest third-nearest beacon of a short point, and look again (the
        # arrangement changes with r): r only grows, and past max d3 every point has 3.
        third = tree.query(pts[seen < 3], k=3)[0][:, 2].max()
        r = _round_up(max(1.02 * float(third), 1.01 * r))


# --------------------------------------------------------------------------- the scenario


def generate(options: Options) -> Generated:
    """The scenario of ``options`` (checked by :func:`resolve`), validated as the loader validates
    a file (:func:`agents.scenario.validate` after :func:`agents.scenario.with_behaviours`).
    Raises :class:`UsageError` naming the option for bad options."""
    import numpy as np

    from beaconswarm.agents import scenario as scn

    o = resolve(options)
    if o.mission in MISSIONS:
        assert o.size is not None
        mission, obstacles = _builtin_mission(o.mission, o.size), []
    else:
        mission, obstacles = read_mission_file(o.mission)
    region = _region(mission, obstacles)
    rng = np.random.default_rng(o.seed)
    digits = _decimals(region)
    notes: dict[str, list[str]] = {k: [] for k in ("mission", "beacons", "robots", "sensors", "radio", "deployment", "coverage")}

    positions, notes["beacons"] = _beacon_positions(o, region, rng)
    positions = np.asarray([_point(p, digits) for p in positions]).reshape(-1, 2)
    n_agents = o.beacons + o.robots
    rng_range, fewest, pitch = _ranges(region, positions, n_agents)
    variance = _sig((SIGMA_PER_PITCH * pitch) ** 2)
    beacons = tuple(scn.Beacon(id=f"b{i}", position=_point(p, digits), variance=variance) for i, p in enumerate(positions))
    if beacons:
        notes["beacons"].append(f"One beacon per {region.area / o.beacons:.3g} m^2 (pitch {pitch:.3g} m); "
                                f"position variance {variance:g} m^2 (sigma = {SIGMA_PER_PITCH:g} x pitch).")

    robots, notes["robots"] = _robots(o, region, positions, pitch, rng, digits)

    mission_vertices = tuple((float(x), float(y)) for x, y in mission)
    obstacle_polys = tuple(tuple((float(x), float(y)) for x, y in ob) for ob in obstacles)
    notes["mission"] = [f"The mission (m): {_describe_mission(o)}."]
    if obstacles:
        notes["mission"].append("Its obstacles block sight (sensors.occluders) and, with [coverage], motion.")
    notes["mission"].append(f"Free area {region.area:.4g} m^2.")

    sensors = scn.Sensors(bearing_var=scn.Sensors().bearing_var, range=rng_range, occluders=obstacle_polys)
    notes["sensors"] = [f"Bearing sensors: range {rng_range:g} m, at least {_range_per_pitch():g} beacon pitches and enough that "
                        f"every point of the mission has >= 3 beacons in range (the fewest any point has: {fewest})."
                        if len(beacons) >= 3 else f"Bearing sensors: range {rng_range:g} m (2 agent pitches)."]
    if obstacle_polys:
        notes["sensors"].append("The mission file's obstacles are occluders: a robot behind one does not see the beacons it hides.")

    radio, notes["radio"] = _radio(o, rng_range, beacons, robots)

    deployment, notes["deployment"] = _deployment(o, pitch) if o.deployment else (None, [])
    coverage = None
    if o.coverage:
        coverage, notes["coverage"] = _coverage(o, region, obstacle_polys, len(beacons) >= 3, digits)

    s = scn.Scenario(name=str(o.name), seed=o.seed, dt=DT, duration=o.duration, mission=mission_vertices,
                     beacons=beacons, robots=tuple(robots), sensors=sensors, radio=radio,
                     deployment=deployment, coverage=coverage)
    try:
        scn.validate(scn.with_behaviours(s, "swarm new"), "swarm new")
    except scn.ScenarioError as exc:
        option = "--mission" if ": mission" in str(exc) else "--beacons/--robots"
        raise UsageError(f"{option}: the generated scenario is refused: {exc}") from None
    header = [f"{o.beacons} beacons ({o.layout}), {o.robots} robots ({o.paths}) on the {o.mission} mission, "
              f"a {o.radio} radio, {o.duration:g} s of {DT:g} s ticks.",
              f"Generated by: {command_line(o)}",
              "The same command writes the same bytes. Run it: swarm run FILE. Schema and defaults: agents/scenario/schema.py."]
    return Generated(o, s, {"header": tuple(header), **{k: tuple(v) for k, v in notes.items()}})


def _robots(o: Options, region: _Region, beacons: np.ndarray, pitch: float, rng: np.random.Generator,
            digits: int) -> tuple[list[Any], list[str]]:
    """The robots (``agents.scenario.Robot``) and their comment lines: starts from
    :func:`_robot_starts`, then per robot its path (thesis; a waypoint loop, headed at its first
    waypoint; none for coverage, whose behaviour the loader gives them); ``localize = false``
    without 3 beacons."""
    import numpy as np

    from beaconswarm.agents import scenario as scn

    starts, notes = _robot_starts(o, region, beacons, rng)
    localize = len(beacons) >= 3
    robots = []
    legs_clean = True
    for i, (x, y, theta) in enumerate(starts):
        path: Any = scn.ThesisPath()
        if o.paths == "waypoints":
            points, clean = _waypoints(region, np.array([x, y]), rng, RANDOM_MARGIN * pitch)
            legs_clean &= clean
            theta = math.atan2(points[0][1] - y, points[0][0] - x)
            path = scn.WaypointPath(points=tuple(_point(p, digits) for p in points), speed=WAYPOINT_SPEED, loop=True)
        robots.append(scn.Robot(id=f"r{i}", pose=(*_point((x, y), digits), round(float(theta), 6)), path=path, localize=localize))
    notes.insert(0, {
        "thesis": "Robots drive the thesis's typical trajectory (Sec. 6.1.1: 0.8 m straight, then circles of 0.4 m "
                  "radius), headed so that it stays in the mission.",
        "waypoints": f"Robots patrol a loop of {WAYPOINTS} random waypoints in the mission (seeded) at {WAYPOINT_SPEED:g} m/s"
                     + (", every leg inside it." if legs_clean else "; some legs cut a corner of the mission."),
        "coverage": "Robots run the coverage behaviour ([coverage] below).",
    }[o.paths])
    if robots and not localize:
        notes.append(f"localize = false: ToTal needs 3 beacons, the scenario has {len(beacons)}.")
    return robots, notes


def _deployment(o: Options, pitch: float) -> tuple[Any, list[str]]:
    """The ``[deployment]`` table: Algorithm 5 with d_max = the anchors' pitch (m), the quality
    threshold scaled from the thesis's (0.1 m^2 at d_max = 0.25 m) by (d_max / 0.25)^2 (a ToTal
    variance grows with the square of the distances), and a budget within MAX_AGENTS."""
    from beaconswarm.agents import scenario as scn
    from beaconswarm.agents.deployment import params as deploy

    budget = min(DEPLOYMENT_BUDGET, scn.MAX_AGENTS - o.beacons - o.robots)
    d_max = _sig(pitch, 4)
    threshold = _sig(deploy.GOOD_VARIANCE * (d_max / deploy.D_MAX) ** 2)
    notes = [f"The {o.beacons} beacons are the anchors: they design, agree on and place new beacons (Algorithm 5) within "
             f"d_max = {d_max:g} m (the beacon pitch) of both designers, at most {budget} of them (counted in MAX_AGENTS); "
             f"threshold {threshold:g} m^2 is the thesis's {deploy.GOOD_VARIANCE:g} m^2 at d_max {deploy.D_MAX:g} m, "
             f"scaled by (d_max / {deploy.D_MAX:g})^2."]
    return scn.Deployment(algorithm=5, d_max=d_max, threshold=threshold, budget=budget, placement="direct"), notes


def _range_per_pitch() -> float:
    """Sensor/radio range per beacon pitch: the bench's RANGE_M / CELL_M (2)."""
    from beaconswarm.launcher.scenarios.sized import CELL_M, RANGE_M

    return RANGE_M / CELL_M


def _radio(o: Options, radio_range: float, beacons: tuple[Any, ...], robots: list[Any]) -> tuple[Any, list[str]]:
    """The ``[radio]`` of a preset and its comment lines; ``partitioned`` splits the agents at
    the median x of their starts (west half | east half) for the middle third of the run."""
    from beaconswarm.agents import scenario as scn

    notes = [f"Radio range {radio_range:g} m, the sensors': a robot hears the beacons it sees."]
    if o.radio == "lossy":
        notes.append(f"Each message is lost independently with p = {LOSSY_P:g} (as the bench's swarm).")
        return scn.Radio(range=radio_range, loss=scn.Bernoulli(p=LOSSY_P)), notes
    if o.radio == "bursty":
        notes.append(f"Bursty loss per link (Gilbert-Elliott): bad runs of 1 / p_bg = {1 / BURSTY['p_bg']:g} ticks, "
                     f"bad {BURSTY['p_gb'] / (BURSTY['p_gb'] + BURSTY['p_bg']):.0%} of the time.")
        return scn.Radio(range=radio_range, loss=scn.GilbertElliott(**BURSTY)), notes
    if o.radio == "ideal":
        notes.append("No loss: every message in range is delivered at the next tick.")
        return scn.Radio(range=radio_range), notes
    agents = [(b.position[0], b.position[1], b.id) for b in beacons] + [(r.pose[0], r.pose[1], r.id) for r in robots]
    if len(agents) < 2:
        raise UsageError("--radio partitioned: splits the swarm in two halves, which needs at least 2 agents")
    ordered = [a[2] for a in sorted(agents)]
    half = len(ordered) // 2

    def by_id(agent: str) -> tuple[str, int]:  # b2 before b10
        return agent[0], int(agent[1:])

    start, end = round(o.duration / 3, 6), round(2 * o.duration / 3, 6)
    notes.append(f"No loss, but from t = {start:g} s to {end:g} s a partition cuts every link between the west half "
                 f"({half} agents) and the east half ({len(ordered) - half}) of the swarm (split at the median x).")
    partition = scn.Partition(start=start, end=end, groups=(tuple(sorted(ordered[:half], key=by_id)), tuple(sorted(ordered[half:], key=by_id))))
    return scn.Radio(range=radio_range, partitions=(partition,)), notes


def _coverage(o: Options, region: _Region, obstacles: tuple[Any, ...], localize: bool, digits: int) -> tuple[Any, list[str]]:
    """The ``[coverage]`` table: the thesis's unit-square values (0.01 m grid, 0.2 m radius, 0.2
    m/s, its three density peaks) scaled to the mission's box, F3 exploration."""
    import numpy as np

    from beaconswarm.agents import polygon
    from beaconswarm.agents import scenario as scn
    from beaconswarm.agents.coverage import params as cover

    extent = region.hi - region.lo
    scale = math.sqrt(float(np.prod(extent)))  # 1 on the unit square
    grid = _sig(scale / math.sqrt(COVERAGE_CELLS))
    free_cells = COVERAGE_CELLS * region.area / float(np.prod(extent))
    cells = int(min(max(scn.Coverage().cells, o.robots), max(1, free_cells // 4)))
    raster = polygon.sample(region.mission, 64)
    raster = raster[region.free(raster)]
    bumps = []
    for centre, var in cover.THESIS_PEAKS:
        c = region.lo + np.asarray(centre) * extent
        if not region.free(c[None])[0]:  # a peak in a cut-away corner moves to the nearest free point
            c = raster[np.argmin(np.linalg.norm(raster - c, axis=1))]
        bumps.append(scn.Bump(centre=_point(c, digits), spread=_sig(math.sqrt(var) * scale, 4)))
    localization = "estimated" if localize else "perfect"
    c = scn.Coverage(strategy="F3", localization=localization, grid=grid, radius=_sig(COVERAGE_RADIUS_CELLS * grid),
                     speed=_sig(COVERAGE_SPEED_CELLS * grid), cells=cells, density=scn.BumpsDensity(bumps=tuple(bumps)),
                     obstacles=obstacles)
    notes = [f"Robots explore with F3 (Eq. 59) over {cells} Voronoi cells and merge their maps as deltas; the thesis's "
             f"unit-square values scaled by {scale:.4g}: grid {grid:g} m, sensing radius {c.radius:g} m, speed {c.speed:g} m/s, "
             "its three density peaks (Eq. 56) over the mission's box."]
    notes.append("They localize with ToTal + EKF on the beacons." if localize else
                 "localization = \"perfect\": fewer than 3 beacons, so the robots read their true position (holonomic).")
    return c, notes


def scenario(options: Options) -> scn.Scenario:
    """What ``swarm run --beacons/--robots`` runs: the TOML ``swarm new`` writes for ``options``,
    loaded (:func:`agents.scenario.loads`), so both give the same recording digest."""
    from beaconswarm.agents import scenario as scn

    made = generate(options)
    return scn.loads(render(made), source=f"<{command_line(made.options)}>")


# --------------------------------------------------------------------------- TOML with comments


def _fields(struct: Any, always: tuple[str, ...] = ()) -> dict[str, Any]:
    """A Struct's fields as builtins, those at their default left out (unless in ``always``),
    None left out (TOML has no null); a tagged Struct's tag first."""
    import msgspec

    tag_field = struct.__struct_config__.tag_field
    out = {tag_field: struct.__struct_config__.tag} if tag_field else {}
    for f in msgspec.structs.fields(struct):
        value = getattr(struct, f.name)
        if value is None or (f.name not in always and f.default is not msgspec.NODEFAULT and value == f.default):
            continue
        out[f.encode_name] = _builtins(value)
    return out


def _builtins(value: Any) -> Any:
    """A value as TOML builtins: Structs by :func:`_fields` (defaults left out), tuples as lists."""
    import msgspec

    if isinstance(value, msgspec.Struct):
        return _fields(value)
    if isinstance(value, (tuple, list)):
        return [_builtins(v) for v in value]
    return msgspec.to_builtins(value)


def _value(value: Any) -> str:
    """A TOML value on one line: dicts as inline tables, the rest as the canonical writer does."""
    from beaconswarm.agents.scenario.canonical import _toml_value

    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)) and any(isinstance(v, (dict, list, tuple)) for v in value):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return _toml_value(value)


def _assign(key: str, value: Any, per_line: int = 1, long: int = 8) -> list[str]:
    """``key = value``; an array of more than ``long`` items one (or ``per_line``) per line."""
    if not isinstance(value, (list, tuple)) or len(value) <= long:
        return [f"{key} = {_value(value)}"]
    rows = [", ".join(_value(v) for v in value[i:i + per_line]) for i in range(0, len(value), per_line)]
    return [f"{key} = ["] + [f"  {row}," for row in rows] + ["]"]


def _comment(lines: tuple[str, ...] | list[str], width: int = 98) -> list[str]:
    """``# `` lines, wrapped at ``width``; a command line (``Generated by:``) stays on one line."""
    import textwrap

    out = []
    for line in lines:
        wrapped = [line] if line.startswith("Generated by:") else textwrap.wrap(line, width, break_on_hyphens=False)
        out += [f"# {part}" for part in wrapped]
    return out


def _table(header: str, table: dict[str, Any], notes: tuple[str, ...] = ()) -> list[str]:
    """A ``[header]`` table: comment, scalars and arrays, then its sub-tables (dicts) and arrays
    of tables (lists of dicts), as :mod:`agents.scenario.canonical` orders them."""
    out = ["", *_comment(notes), header]
    name = header.strip("[]")
    subtables = []
    for key, value in table.items():
        if isinstance(value, dict):
            subtables.append((f"[{name}.{key}]", value))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            subtables += [(f"[[{name}.{key}]]", v) for v in value]
        else:
            out += _assign(key, value)
    for sub, value in subtables:
        out += _table(sub, value)[1:]  # no blank line inside a section
    return out


def render(made: Generated) -> str:
    """The commented TOML of a generated scenario. ``agents.scenario.loads`` of it equals the
    scenario with its behaviours resolved (tested); comments are ``#`` lines above each section."""
    import msgspec

    s, notes = made.scenario, made.notes
    out = [*_comment(notes["header"]), ""]
    out += [f"name = {_value(s.name)}", f"seed = {s.seed}", f"dt = {_value(s.dt)}", f"duration = {_value(s.duration)}"]
    out += _comment(notes["mission"]) + _assign("mission", [list(p) for p in s.mission], per_line=4)
    out += ["", *_comment(notes["beacons"])]
    if s.beacons:
        out += _assign("beacons", [_fields(b) for b in s.beacons], long=0)
    out += ["", *_comment(notes["robots"])]
    if s.robots:
        keep = ("path",) if s.coverage is None else ()
        out += _assign("robots", [_fields(r, keep) for r in s.robots], long=0)
    sensors = _fields(s.sensors, ("bearing_var", "range"))
    out += _table("[sensors]", {k: v for k, v in sensors.items() if k != "occluders"}, notes["sensors"])
    if s.sensors.occluders:
        out += _assign("occluders", msgspec.to_builtins(s.sensors.occluders))
    radio = _fields(s.radio, ("range", "loss"))
    radio["loss"] = _fields(s.radio.loss, tuple(f.name for f in msgspec.structs.fields(s.radio.loss)))
    partitions = radio.pop("partitions", [])
    out += _table("[radio]", radio, notes["radio"])
    for p in partitions:
        out += ["[[radio.partitions]]", f"start = {_value(p['start'])}", f"end = {_value(p['end'])}"]
        out += _assign("groups", p["groups"], long=0)
    if s.deployment is not None:
        out += _table("[deployment]", _fields(s.deployment, ("algorithm", "d_max", "threshold", "budget", "placement", "stop")),
                      notes["deployment"])
    if s.coverage is not None:
        c = _fields(s.coverage, ("strategy", "merge", "localization", "grid", "radius", "speed", "cells", "density"))
        obstacles = c.pop("obstacles", [])
        density = c.pop("density")
        out += _table("[coverage]", c, notes["coverage"])
        if obstacles:
            out += _assign("obstacles", obstacles)
        out += _table("[coverage.density]", density)[1:]
    return "\n".join(out) + "\n"
