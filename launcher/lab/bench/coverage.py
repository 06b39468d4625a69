"""``swarm bench coverage``: the coverage science, the runtime around it, and whether merging pays.

Three parts, measured in one invocation:

- the library: ``launcher.lab.bench._coverage_steps`` (one gradient step and one Lloyd step against N and
  grid size), and what one ``agents.coverage.robot.step`` costs per robot-step for N = 50 robots
  on the swarm's setup (below; perfect positions, radio 0.4 m: a few
  iterations of ``agents.coverage.simulate.simulate``, divided by iterations x N; it includes
  the library's sensing and delivery, and each robot merging the full map of every robot it
  heard). N x that cost is the CPU floor of one tick: no runtime can step the robots faster
  on one core;
- the swarm: 50 coverage robots (``r01`` .. ``r50`` on a regular grid of starts) built from
  ``coverage.toml`` at its robot density — 4 robots per m^2, so a 3.54 m square with the bumps
  and the Voronoi cells scaled to it, 2 cm grid — with ``[coverage] localization = "perfect"``
  (holonomic bodies), radio 0.4 m, Bernoulli 20 % loss, 10 s — run over processes (every agent its own
  process on Zenoh, :func:`launcher.runner.execute`) and in one process
  (:func:`launcher.inproc.execute_inproc`), same seed: real-time factor, wall seconds, messages
  and map bytes of each from its recording (``recordings.inspect.summarize``), whether both have
  the same digest, and the RTF beside the CPU floor;
- merging pays: the shipped ``coverage.toml`` in one process, seeds 1..5, with ``[coverage]
  merge = true`` and ``false``: ``all_visited_at`` of the inspect ``coverage`` section (the time
  until the union of the robots' visits covers every reachable Voronoi cell; a run that never
  does counts as the scenario's duration), the ratio merge / no merge per seed and its median
  (target <= 0.6), beside the same comparison on the library (``simulate`` on the scenario's
  setup and starts: perfect positions, no loss, radio range = the scenario's).

``--quick``: the library's quick sizes, 10 robots for 2 s (settle cut to a fifth of the run),
seeds 1..2 for 20 s. A multi-process run that fails is reported in the result, never raised.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import msgspec
import numpy as np

from beaconswarm.agents import scenario as scn
from beaconswarm.launcher.lab.bench import _coverage_steps as library_bench
from beaconswarm.agents.coverage.simulate import first_all_visited, simulate
from beaconswarm.launcher.progress import Steps
from beaconswarm.launcher.scenarios import example

#: The swarm part: robots, radio range (m), Bernoulli loss, simulated seconds (full / quick).
SWARM_ROBOTS, SWARM_ROBOTS_QUICK = 50, 10
SWARM_RANGE = 0.4
SWARM_LOSS = 0.2
SWARM_DURATION, SWARM_DURATION_QUICK = 10.0, 2.0
#: The swarm's grid (m): 2 cm cells keep a 3.5 m square at 31k cells (the shipped 1 cm: 125k).
SWARM_GRID = 0.02
#: The pure step cost: robots and timed iterations (after a short warm-up).
STEP_ROBOTS = 50
STEP_ITERATIONS, STEP_ITERATIONS_QUICK = 20, 5
STEP_WARMUP = 2
#: The merge comparison: seeds and simulated seconds (None: the scenario's own).
MERGE_SEEDS, MERGE_SEEDS_QUICK = (1, 2, 3, 4, 5), (1, 2)
MERGE_DURATION_QUICK = 20.0
#: The issue's target for the median all-visited time ratio merge / no merge.
MERGE_TARGET = 0.6


# --------------------------------------------------------------------------- progress (stderr)


# --------------------------------------------------------------------------- scenarios


def grid_starts(n: int, side: float = 1.0) -> list[tuple[float, float]]:
    """``n`` starts on a regular grid inside the square [0, side]^2: ceil(sqrt n) columns, cell centres."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    return [(side * (i % cols + 0.5) / cols, side * (i // cols + 0.5) / rows) for i in range(n)]


def swarm_side(robots: int) -> float:
    """Side (m) of the square that gives ``robots`` the shipped scenario's density (4 robots per m^2)."""
    base = example("coverage")
    return math.sqrt(robots / len(base.robots))


def swarm_scenario(robots: int, duration: float, settle: float | None = None) -> scn.Scenario:
    """``coverage.toml`` scaled to ``robots`` coverage robots at its robot density (module docstring).

    The mission is the square of :func:`swarm_side`, the density's bumps and the Voronoi cells
    scale with it (cells per m^2 kept), the grid is :data:`SWARM_GRID`; the robots start on a
    regular grid and carry no ``body`` and no ``behaviour``, and the scenario goes through its
    TOML and :func:`agents.scenario.loads`, so the loader resolves them (coverage, holonomic:
    perfect localization); no beacons. ``settle``: seconds the robots hold still at the end
    (default: the shipped scenario's, cut to a fifth of ``duration``)."""
    base = example("coverage")
    assert base.coverage is not None and isinstance(base.coverage.density, scn.BumpsDensity)
    side = swarm_side(robots)
    width = max(2, len(str(robots)))
    starts = grid_starts(robots, side)
    bumps = tuple(msgspec.structs.replace(b, centre=(b.centre[0] * side, b.centre[1] * side), spread=b.spread * side)
                  for b in base.coverage.density.bumps)
    s = msgspec.structs.replace(
        base,
        name=f"coverage{robots}",
        duration=float(duration),
        mission=((0.0, 0.0), (side, 0.0), (side, side), (0.0, side)),
        beacons=(),
        robots=tuple(scn.Robot(id=f"r{i + 1:0{width}d}", pose=(x, y, 0.0)) for i, (x, y) in enumerate(starts)),
        coverage=msgspec.structs.replace(
            base.coverage, localization="perfect", grid=SWARM_GRID, cells=max(base.coverage.cells, round(base.coverage.cells * side * side)),
            density=msgspec.structs.replace(base.coverage.density, bumps=bumps),
            settle=min(base.coverage.settle, duration / 5) if settle is None else settle),
        radio=msgspec.structs.replace(base.radio, range=SWARM_RANGE, loss=scn.Bernoulli(p=SWARM_LOSS)),
    )
    return scn.loads(scn.to_toml_bytes(s), source="launcher/lab/bench/coverage.py (coverage.toml, a swarm)")


def merge_scenario(seed: int, merge: bool, duration: float | None = None) -> scn.Scenario:
    """The shipped ``coverage.toml`` with ``seed``, ``[coverage] merge`` and (optionally) ``duration``."""
    base = example("coverage")
    assert base.coverage is not None
    s = msgspec.structs.replace(base, coverage=msgspec.structs.replace(base.coverage, merge=merge))
    return scn.with_overrides(s, seed=seed, duration=duration)


# --------------------------------------------------------------------------- the library


def _library_world(s: scn.Scenario):
    """``(context, density at t = 0, starts)`` of the library for scenario ``s``."""
    from beaconswarm.agents.scenario.coverage import setup

    st = setup(s)
    assert s.coverage is not None
    return st, st.context(s.coverage.strategy), (lambda points: st.density(points, 0.0))


def step_cost(n: int, iterations: int, radio_range: float = SWARM_RANGE) -> dict[str, Any]:
    """ms per ``robot.step`` for ``n`` robots on the swarm's setup (:func:`swarm_scenario`; perfect positions),
    with the robots merging the maps they hear (``simulate``'s default) and without."""
    s = swarm_scenario(n, 1.0)
    _st, context, density = _library_world(s)
    starts = [r.pose[:2] for r in s.robots]
    out: dict[str, Any] = {"N": n, "iterations": iterations, "radio_range": radio_range}
    for merge, key in ((True, "ms_per_robot_step"), (False, "ms_per_robot_step_no_merge")):
        simulate(starts, context, density, STEP_WARMUP, radio_range=radio_range, merge=merge, dt=s.dt)
        t0 = time.perf_counter()
        simulate(starts, context, density, iterations, radio_range=radio_range, merge=merge, dt=s.dt)
        out[key] = 1e3 * (time.perf_counter() - t0) / (iterations * n)
    out["floor_ms_per_tick"] = out["ms_per_robot_step"] * n
    out["floor_rtf_one_core"] = 1e3 * s.dt / out["floor_ms_per_tick"]
    return out


def library_all_visited(s: scn.Scenario) -> dict[str, Any]:
    """The library's run of scenario ``s`` (:func:`agents.scenario.coverage.library_run`: its setup,
    starts, merge flag and radio range) for its ticks: when every cell was visited."""
    from beaconswarm.agents.scenario.coverage import library_run, setup

    st = setup(s)
    ticks = scn.n_ticks(s)
    t0 = time.perf_counter()
    r = library_run(s)
    wall = time.perf_counter() - t0
    # every reachable cell must be visited (all of them in a convex mission); the others never count
    reachable = st.reachable
    lookup = np.full(len(reachable) + 1, -1, dtype=np.int64)  # cell -> its index among the reachable, -1 -> -1
    lookup[:-1][reachable] = np.arange(int(reachable.sum()))
    dense = lookup[r.visits]
    at = first_all_visited(dense, int(reachable.sum()))
    return {"all_visited_at": None if at is None else at * s.dt, "wall_s": wall, "iterations": ticks}


# --------------------------------------------------------------------------- runs


def _record(result: Any, ticks: int) -> dict[str, Any]:
    """A run's numbers from its result and its recording (``recordings.inspect.summarize``)."""
    from beaconswarm.recordings import inspect

    summary = inspect.summarize(Path(result.path))
    c = summary.get("coverage") or {}
    wall = summary["wall_seconds"]
    out = {
        "transport": result.transport, "stopped": result.stopped, "failures": len(result.failures),
        "alive_s": result.alive_s, "wall_s": result.wall_s, "run_rtf": result.rtf,
        "sim_s": summary["sim_seconds"], "recording_wall_s": wall, "rtf": summary["rtf"],
        # the runner's wall: from the first tick to the last (start-up excluded, unlike the recording's)
        "ms_per_tick": 1e3 * result.wall_s / ticks if ticks else None,
        "messages": summary["messages"], "radio_sent": summary["radio"]["sent"],
        "radio_delivered": summary["radio"]["delivered"], "digest": summary["digest"],
    }
    if "error" in c or not c:
        out["coverage_error"] = c.get("error", "no coverage section")
    else:
        out.update(
            map_messages=c["map_messages"], map_bytes=c["map_bytes"], full_map_bytes=c["full_map_bytes"],
            delta_ratio=c["delta_ratio"], visited=c["visited"]["fraction"], all_visited_at=c["all_visited_at"],
            cells=c["cells"], reachable=c["reachable"],
            maps_agree=c["maps_agree"]["all"], stalled=sum(c["stalled"].values()), step_failed=sum(c["step_failed"].values()),
        )
    return out


def _run(name: str, execute: Callable[..., Any], s: scn.Scenario, out: Path, progress: Steps) -> dict[str, Any]:
    """One run of ``s`` with ``execute``; its error (a failed run or recording) instead of raising."""
    ticks = scn.n_ticks(s)
    try:
        with progress.task(f"{name}: {s.name} seed {s.seed}", ticks) as callback:
            result = execute(s, out, progress=callback)
        return _record(result, ticks)
    except Exception as exc:  # reported, not fatal: the other parts stand on their own
        return {"error": f"{type(exc).__name__}: {exc}"}


def swarm(quick: bool, progress: Steps) -> dict[str, Any]:
    """The swarm part (module docstring): over processes and in one process, same seed."""
    from beaconswarm.launcher import runner
    from beaconswarm.launcher.inproc import execute_inproc

    robots = SWARM_ROBOTS_QUICK if quick else SWARM_ROBOTS
    s = swarm_scenario(robots, SWARM_DURATION_QUICK if quick else SWARM_DURATION)
    assert s.coverage is not None
    ticks = scn.n_ticks(s)
    settle_ticks = math.ceil(s.coverage.settle / s.dt - 1e-9) if s.coverage.settle > 0 else 0
    out: dict[str, Any] = {
        "scenario": s.name, "robots": len(s.robots), "beacons": len(s.beacons), "seed": s.seed, "dt": s.dt,
        "duration": s.duration, "ticks": ticks, "stepping_ticks": ticks - settle_ticks, "settle": s.coverage.settle,
        "radio_range": s.radio.range, "loss": SWARM_LOSS, "localization": s.coverage.localization,
        "bodies": sorted({r.body for r in s.robots if r.body is not None}), "strategy": s.coverage.strategy,
        "merge": s.coverage.merge,
    }
    with tempfile.TemporaryDirectory() as tmp:
        out["inproc"] = _run("in one process", execute_inproc, s, Path(tmp) / "inproc.mcap", progress)
        out["processes"] = _run("over processes", runner.execute, s, Path(tmp) / "processes.mcap", progress)
    a, b = out["inproc"].get("digest"), out["processes"].get("digest")
    out["same_digest"] = None if a is None or b is None else a == b
    return out


def merging(quick: bool, progress: Steps) -> dict[str, Any]:
    """Merging pays (module docstring): all-visited times with and without merging, runtime and library."""
    from beaconswarm.launcher.inproc import execute_inproc

    seeds = MERGE_SEEDS_QUICK if quick else MERGE_SEEDS
    duration = MERGE_DURATION_QUICK if quick else None
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            row: dict[str, Any] = {"seed": seed}
            for merge, key in ((True, "merge"), (False, "no_merge")):
                s = merge_scenario(seed, merge, duration)
                run = _run(f"in one process, merge = {str(merge).lower()}", execute_inproc, s, Path(tmp) / f"s{seed}-{key}.mcap", progress)
                at = run.get("all_visited_at")
                row[key] = {
                    "all_visited_at": at, "never": "error" not in run and at is None,
                    "counted_s": s.duration if at is None else at,
                    "visited": run.get("visited"), "map_bytes": run.get("map_bytes"), "rtf": run.get("rtf"),
                    **({"error": run["error"]} if "error" in run else {}),
                    **({"coverage_error": run["coverage_error"]} if "coverage_error" in run else {}),
                }
                progress.note(f"library: seed {seed}, merge = {str(merge).lower()}")
                lib = library_all_visited(s)  # s carries the merge flag
                row[f"library_{key}"] = {**lib, "never": lib["all_visited_at"] is None,
                                         "counted_s": s.duration if lib["all_visited_at"] is None else lib["all_visited_at"]}
            ok = "error" not in row["merge"] and "error" not in row["no_merge"]
            row["ratio"] = row["merge"]["counted_s"] / row["no_merge"]["counted_s"] if ok else None
            row["library_ratio"] = row["library_merge"]["counted_s"] / row["library_no_merge"]["counted_s"]
            rows.append(row)
    s = merge_scenario(seeds[0], True, duration)
    ratios = [r["ratio"] for r in rows if r["ratio"] is not None]
    return {
        "scenario": "coverage", "seeds": list(seeds), "duration": s.duration, "robots": len(s.robots),
        "radio_range": s.radio.range, "loss": getattr(s.radio.loss, "p", None),
        "localization": s.coverage.localization if s.coverage else None, "rows": rows,
        "median_ratio": statistics.median(ratios) if ratios else None,
        "library_median_ratio": statistics.median(r["library_ratio"] for r in rows),
        "target": MERGE_TARGET,
    }


def run(quick: bool = False) -> dict[str, Any]:
    """All three parts (module docstring); JSON-ready."""
    with Steps("bench coverage") as progress:
        progress.note("library: launcher.lab.bench._coverage_steps")
        bench = library_bench.run(quick=quick)
        iterations = STEP_ITERATIONS_QUICK if quick else STEP_ITERATIONS
        robots = SWARM_ROBOTS_QUICK if quick else SWARM_ROBOTS
        steps = []
        for n in sorted({STEP_ROBOTS, robots}):
            progress.note(f"library: robot.step cost, N = {n}")
            steps.append(step_cost(n, iterations))
        result: dict[str, Any] = {"quick": quick, "library_bench": bench, "step": steps}
        result["swarm"] = swarm(quick, progress)
        result["merging"] = merging(quick, progress)
    sw = result["swarm"]
    floor = next(st for st in steps if st["N"] == sw["robots"])
    sw["floor_ms_per_tick"] = floor["floor_ms_per_tick"]
    # the science alone, for the ticks the robots step (none while they settle), on one core
    sw["floor_s"] = floor["ms_per_robot_step"] * 1e-3 * sw["robots"] * sw["stepping_ticks"]
    sw["floor_rtf_one_core"] = sw["duration"] / sw["floor_s"] if sw["floor_s"] > 0 else None
    for name in ("processes", "inproc"):
        r = sw[name]
        if "error" not in r and sw["floor_s"] > 0:
            r["wall_over_floor"] = r["wall_s"] / sw["floor_s"]
    return result


# --------------------------------------------------------------------------- the table


def _f(value: Any, spec: str = ".2f") -> str:
    return format(value, spec) if isinstance(value, (int, float)) and not isinstance(value, bool) else "-"


def _swarm_lines(sw: dict[str, Any], steps: list[dict[str, Any]]) -> list[str]:
    lines = [f"pure agents.coverage.robot.step on the swarm's setup (perfect positions, radio {SWARM_RANGE:g} m; "
             "simulate, incl. its sensing + delivery):"]
    for st in steps:
        lines.append(f"  N = {st['N']:>3}: {st['ms_per_robot_step']:.2f} ms per robot-step merging the maps heard "
                     f"({st['ms_per_robot_step_no_merge']:.2f} without), {st['iterations']} iterations; "
                     f"CPU floor per tick N x step = {st['floor_ms_per_tick']:.0f} ms -> RTF <= {st['floor_rtf_one_core']:.2f} on one core")
    lines += [
        "",
        f"{sw['robots']} coverage robots + {sw['beacons']} beacons ({sw['scenario']}, seed {sw['seed']}): {sw['strategy']}, merge "
        f"{str(sw['merge']).lower()}, localization {sw['localization']} ({'/'.join(sw['bodies'])}), radio {sw['radio_range']:g} m, "
        f"Bernoulli {sw['loss']:.0%}, {sw['duration']:g} s = {sw['ticks']} ticks (last {sw['settle']:g} s settle: "
        f"{sw['stepping_ticks']} stepping ticks)",
        f"{'':<10} {'rtf':>6} {'wall s':>7} {'run rtf':>8} {'run s':>6} {'alive s':>8} {'ms/tick':>8} {'/floor':>7} {'messages':>9} {'radio sent':>11} "
        f"{'map B':>11} {'full map B':>12} {'delta':>6} {'visited':>8} {'all at s':>9}",
    ]
    for name in ("processes", "inproc"):
        r = sw.get(name, {})
        if "error" in r:
            lines.append(f"{name:<10} FAILED: {r['error']}")
            continue
        lines.append(
            f"{name:<10} {_f(r.get('rtf')):>6} {_f(r.get('recording_wall_s'), '.1f'):>7} {_f(r.get('run_rtf')):>8} "
            f"{_f(r.get('wall_s'), '.1f'):>6} {_f(r.get('alive_s'), '.1f'):>8} "
            f"{_f(r.get('ms_per_tick'), '.0f'):>8} {_f(r.get('wall_over_floor')):>7} {_f(r.get('messages'), 'd'):>9} "
            f"{_f(r.get('radio_sent'), 'd'):>11} {_f(r.get('map_bytes'), 'd'):>11} {_f(r.get('full_map_bytes'), 'd'):>12} "
            f"{_f(r.get('delta_ratio'), '.3f'):>6} {_f(r.get('visited'), '.0%'):>8} {_f(r.get('all_visited_at'), '.1f'):>9}"
            + (f"  ({r['stopped']}, {r['failures']} failed)" if r.get("stopped") != "completed" or r.get("failures") else "")
            + (f"  coverage: {r['coverage_error']}" if "coverage_error" in r else ""))
    same = sw.get("same_digest")
    digest = sw.get("inproc", {}).get("digest")
    lines.append(
        f"CPU floor: {sw['robots']} x step = {_f(sw.get('floor_ms_per_tick'), '.0f')} ms per tick, {_f(sw.get('floor_s'), '.1f')} s for the "
        f"run (RTF <= {_f(sw.get('floor_rtf_one_core'))} on one core); target RTF >= 1 over processes at {SWARM_ROBOTS}")
    lines.append("rtf / wall s: the recording summary's (sim s / wall span of the recording, which includes part of the "
                 "start-up); run rtf / run s: the runner's, first tick to last; ms/tick and /floor (= run s / the floor) "
                 "from run s")
    lines.append(f"same digest over processes and in one process: {'-' if same is None else 'yes' if same else 'NO'}"
                 + (f" ({digest[:16]}...)" if same and digest else ""))
    return lines


def _merge_lines(m: dict[str, Any]) -> list[str]:
    def at(cell: dict[str, Any]) -> str:
        if "error" in cell:
            return "error"
        return f"{cell['counted_s']:.1f}" + ("*" if cell["never"] else "")

    lines = [
        f"merging pays: launcher/scenarios/coverage.toml ({m['robots']} robots, {m['localization']} localization, radio "
        f"{m['radio_range']:g} m, {_f(m['loss'], '.0%')} loss, {m['duration']:g} s) in one process; time until every cell was visited (s)",
        f"{'seed':>4} {'merge':>7} {'no merge':>9} {'ratio':>6}   | library: {'merge':>7} {'no merge':>9} {'ratio':>6}",
    ]
    for r in m["rows"]:
        lines.append(f"{r['seed']:>4} {at(r['merge']):>7} {at(r['no_merge']):>9} {_f(r['ratio']):>6}   | "
                     f"{'':<9}{at(r['library_merge']):>7} {at(r['library_no_merge']):>9} {_f(r['library_ratio']):>6}")
        for key in ("merge", "no_merge"):
            if "error" in r[key]:
                lines.append(f"     seed {r['seed']} {key}: {r[key]['error']}")
    lines.append(f"median ratio merge / no merge: {_f(m['median_ratio'])} (target <= {m['target']:g}: "
                 f"{'-' if m['median_ratio'] is None else 'met' if m['median_ratio'] <= m['target'] else 'NOT met'}); "
                 f"library {_f(m['library_median_ratio'])}")
    lines.append(f"* never visited every cell in the run: counted as the duration ({m['duration']:g} s). "
                 "Library: perfect positions, no loss, messages arrive the next iteration.")
    return lines


def format_table(result: dict[str, Any]) -> str:
    """The three parts as text, the targets beside the measurements."""
    return "\n".join([library_bench.format_table(result["library_bench"]), "",
                      *_swarm_lines(result["swarm"], result["step"]), "", *_merge_lines(result["merging"])])
