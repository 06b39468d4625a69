"""``swarm sweep``: Monte Carlo sweeps of one scenario over seeds and parameter values.

A sweep is the cartesian product of the ``--set KEY=V1,V2`` values (one *setting* per
combination) times the seeds. Its life, one function each:

- :func:`parse_set` / :func:`parse_seeds` / :func:`parse_key` read the command line;
- :func:`plan` builds every setting by editing the scenario's canonical TOML tree
  (``msgspec.to_builtins``, what :func:`agents.scenario.to_toml_bytes` writes) and loading it
  back through :func:`agents.scenario.loads` and :func:`agents.scenario.with_overrides` (so
  every check a scenario file gets, with the same messages); every run is validated before
  any starts, a bad one is a :class:`~launcher.errors.UsageError` naming the key and the value;
- :func:`execute_sweep` runs what ``DIR/runs.jsonl`` does not hold yet, ``jobs`` at a time
  (:func:`run_task` in this process, or in a pool of forkserver workers), appending one JSON
  line per finished run as soon as it ends;
- :func:`table`, :func:`summarize_sweep`, :func:`write_results`, :func:`format_summary` and
  :func:`plot` make ``results.{csv,json[,parquet]}``, ``summary.json``, the printed table and
  ``<metric>.png``.

Determinism: a run is the scenario with its setting and seed, loaded from its own canonical
TOML in whatever process runs it; nothing of the job, the worker or the order runs finish in
enters it, and the table is in plan order (settings as listed, then seeds).

Resumability: a planned run is skipped when ``runs.jsonl`` holds a row of the same setting id,
seed and ``scenario_sha256`` (the sha256 of the run's canonical TOML: the edited scenario with
its seed) that finished without problems, and, unless ``record`` is off, whose recording is
still there. Everything else is run (again); the newest row of a run wins.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import signal
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beaconswarm.launcher.errors import UsageError

if TYPE_CHECKING:
    from beaconswarm.agents.scenario import Scenario

#: Files of a sweep's folder.
RUNS_FILE = "runs.jsonl"
RUNS_DIR = "runs"
SETTINGS_FILE = "settings.json"
SUMMARY_FILE = "summary.json"
TABLE_STEM = "results"
#: The confidence of the interval of each mean (Student t over the seeds).
CONFIDENCE = 0.95
#: Prefix of the table's columns that hold a setting's values (metrics never start with it).
SET_PREFIX = "set:"
#: Hex digits of a setting id (sha256 of the setting): 2^40 settings before a likely collision.
ID_DIGITS = 10
#: Runs one sweep may plan (the product of the values and the seeds): a typo like 0..10**9
#: is refused before it is expanded.
MAX_RUNS = 100_000
#: The ``summarize`` sections (and top-level numbers) that metrics come from; ``--plot`` names
#: must start with one of them.
METRIC_ROOTS = ("messages", "malformed", "ticks", "last_tick", "sim_seconds", "wall_seconds", "rtf", "radio",
                "energy", "control_plane", "localization", "deployment", "coverage")
#: Inside those, the parts that are not metrics: per-agent energy (one column per agent and field).
_NOT_METRICS = frozenset({"energy.agents"})
#: Scenario keys a setting may not sweep: the seeds are ``--seeds``.
_RESERVED_KEYS = {"seed": "the seeds are swept with --seeds"}

_NAME = re.compile(r"[A-Za-z0-9_-]+")
_STEP = re.compile(r"\[(\*|\d+)\]")
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*")


# --------------------------------------------------------------------------- the command line


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``A..B`` (inclusive), ``N`` or ``1,5,9`` (items may mix: ``1..3,7``), in
    order, each once; raises :class:`UsageError` naming ``--seeds``."""
    from beaconswarm.agents.scenario import MAX_SEED

    seeds: dict[int, None] = {}  # ordered, each seed once
    for item in text.split(","):
        first, dots, last = item.strip().partition("..")
        try:
            a = int(first)
            b = int(last) if dots else a
        except ValueError:
            raise UsageError(f"--seeds: expected A..B, N or a list 1,5,9, got {text!r}") from None
        if not 0 <= a <= b <= MAX_SEED:
            raise UsageError(f"--seeds: {item.strip()!r}: seeds are integers from 0 to {MAX_SEED}, the range's first not above its last")
        if b - a + 1 + len(seeds) > MAX_RUNS:
            raise UsageError(f"--seeds: {item.strip()!r}: more than {MAX_RUNS} seeds")
        seeds.update(dict.fromkeys(range(a, b + 1)))
    return tuple(seeds)


def split_values(text: str) -> list[str]:
    """``text`` split at the commas outside strings, arrays and inline tables: ``0.1,[1, 2],"a,b"``
    is three values (:func:`agents.scenario.faults.split_values`, stripped)."""
    from beaconswarm.agents.scenario.faults import split_values as split

    return [item.strip() for item in split(text)]


def parse_value(text: str, where: str = "--set") -> Any:
    """One TOML value (``0.3``, ``true``, ``"lsq"``, ``inf``, ``[1, 2]``, ``{p = 0.1}``); a bare
    word that is no TOML value (``lsq``) is that string, so ``method=lsq,best`` needs no quotes."""
    try:
        doc = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        doc = None
    if doc is not None and list(doc) == ["v"]:
        return doc["v"]
    if _BARE_WORD.fullmatch(text):
        return text
    raise UsageError(f"{where}: {text!r} is not a TOML value (quote a string: '\"...\"')")


def parse_set(text: str) -> tuple[str, tuple[Any, ...]]:
    """``KEY=V1,V2,...`` as ``(KEY, (values...))``, the key's form checked (:func:`parse_key`)."""
    key, eq, values = text.partition("=")
    key = key.strip()
    if not eq or not key:
        raise UsageError(f"--set: expected KEY=V1[,V2...], got {text!r}")
    parse_key(key)
    items = split_values(values)
    if any(not item for item in items):
        raise UsageError(f"--set {key}: an empty value in {values!r}")
    return key, tuple(parse_value(item, f"--set {key}") for item in items)


Step = tuple[str, Any]  # ("key", name) | ("index", i) | ("all", None)


def parse_key(key: str) -> tuple[Step, ...]:
    """A dotted key into the scenario's TOML as steps: ``robots[0].speed_noise`` is
    ``(("key", "robots"), ("index", 0), ("key", "speed_noise"))``; ``[*]`` is every item."""
    steps: list[Step] = []
    for part in key.split("."):
        name = _NAME.match(part)
        if name is None:
            raise UsageError(f"--set {key}: expected a dotted key like radio.loss.p or robots[0].speed_noise, got {part!r} in it")
        steps.append(("key", name.group()))
        rest = part[name.end():]
        while rest:
            index = _STEP.match(rest)
            if index is None:
                raise UsageError(f"--set {key}: expected [N] or [*] after {name.group()!r}, got {rest!r}")
            steps.append(("all", None) if index.group(1) == "*" else ("index", int(index.group(1))))
            rest = rest[index.end():]
    if steps[0][1] in _RESERVED_KEYS:
        raise UsageError(f"--set {key}: not a swept key: {_RESERVED_KEYS[steps[0][1]]}")
    return tuple(steps)


# --------------------------------------------------------------------------- settings


def toml_text(value: Any) -> str:
    """``value`` as the TOML the scenario would hold (inline tables too): labels and ids."""
    from beaconswarm.agents.scenario.canonical import _toml_value

    if isinstance(value, dict):
        parts = (f"{k if _NAME.fullmatch(k) else json.dumps(k)} = {toml_text(v)}" for k, v in value.items())
        return "{" + ", ".join(parts) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return _toml_value(value)


def canonical_tree(s: Scenario) -> dict[str, Any]:
    """The scenario as the builtins tree its canonical TOML is written from (every default,
    behaviours resolved): what a setting edits."""
    import msgspec

    from beaconswarm.agents.scenario import with_behaviours

    def lists(value: Any) -> Any:  # to_builtins keeps tuples; a setting edits lists in place
        if isinstance(value, dict):
            return {k: lists(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [lists(v) for v in value]
        return value

    return lists(msgspec.to_builtins(with_behaviours(s)))


def edit(tree: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` (:func:`parse_key`) to ``value`` in ``tree``, in place. A missing key on the
    way is added, for the loader to name as unknown; a table the scenario leaves out (None), a
    list step on something that is no list, or an index out of range is a :class:`UsageError`
    naming the key."""
    steps = parse_key(key)
    what = f"--set {key}={toml_text(value)}"  # errors name the key and the value
    if len(steps) == 2 and steps[0][1] in COUNTED and steps[1] == ("key", "count"):
        _keep_first(tree, steps[0][1], value, what)
        return

    def walk(node: Any, at: int, where: str) -> None:
        kind, arg = steps[at]
        last = at == len(steps) - 1
        if kind == "key":
            if not isinstance(node, dict):
                raise UsageError(f"{what}: {where or 'the scenario'} is not a table")
            here = f"{where}.{arg}" if where else arg
            if last:
                node[arg] = copy.deepcopy(value)
                return
            if arg in node and node[arg] is None:
                # An optional table this scenario leaves out ([deployment], [coverage], ...): made
                # here it would not mean what the same table written in the file means (the
                # behaviours it implies are resolved already), so it is refused.
                raise UsageError(f"{what}: this scenario has no {here} (sweep a scenario that has it)")
            if arg not in node:
                if steps[at + 1][0] != "key":
                    raise UsageError(f"{what}: {here}: unknown key")
                node[arg] = {}  # the loader names the unknown key
            walk(node[arg], at + 1, here)
            return
        if not isinstance(node, list):
            raise UsageError(f"{what}: {where} is not a list")
        indices = range(len(node)) if kind == "all" else [arg]
        for i in indices:
            if i >= len(node):
                raise UsageError(f"{what}: {where}[{i}]: index out of range ({where} has {len(node)} items)")
            if last:
                node[i] = copy.deepcopy(value)
            else:
                walk(node[i], at + 1, f"{where}[{i}]")

    walk(tree, 0, "")


#: Agent lists a sweep can cut to their first N (``--set robots.count=1,2,4``: team size).
COUNTED = ("robots", "beacons")


def _keep_first(tree: dict[str, Any], name: str, count: Any, what: str) -> None:
    """``<name>.count = N``: keep the scenario's first N agents of ``name`` (a team-size sweep;
    more than the scenario has, or not a whole number >= 0, is a :class:`UsageError`)."""
    agents = tree.get(name) or []
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise UsageError(f"{what}: {name}.count must be a whole number >= 0")
    if count > len(agents):
        raise UsageError(f"{what}: the scenario has {len(agents)} {name}, cannot keep {count}")
    tree[name] = agents[:count]


def _toml_document(tree: dict[str, Any]) -> str:
    """``tree`` as a TOML document, by the canonical encoder (what ``to_toml_bytes`` writes)."""
    from beaconswarm.agents.scenario.canonical import _emit

    out: list[str] = []
    _emit(tree, "", "", out)
    return "\n".join(out) + "\n"


def setting_label(pairs: Sequence[tuple[str, Any]]) -> str:
    """``key=value key=value`` (TOML values), or ``(the scenario as is)``."""
    return " ".join(f"{k}={toml_text(v)}" for k, v in pairs) or "(the scenario as is)"


def setting_id(pairs: Sequence[tuple[str, Any]]) -> str:
    """A short stable id of a setting: sha256 of its ``key=value`` lines, sorted by key (the
    order of ``--set`` options does not change it)."""
    text = "\n".join(sorted(f"{k}={toml_text(v)}" for k, v in pairs))
    return hashlib.sha256(text.encode()).hexdigest()[:ID_DIGITS]


def apply_setting(base: Scenario, pairs: Sequence[tuple[str, Any]], *, source: str = "<scenario>",
                  search: str | None = None) -> Scenario:
    """``base`` with each ``(key, value)`` of ``pairs`` set, loaded as a scenario file would be;
    raises :class:`UsageError` (the loader's message: file, key and reason) if it is no scenario."""
    from beaconswarm.agents.scenario import ScenarioError, loads

    tree = canonical_tree(base)
    for key, value in pairs:
        edit(tree, key, value)
    where = f"{source} with --set {setting_label(pairs)}"
    try:
        return loads(_toml_document(tree), source=where, search=search)
    except TypeError as exc:  # a value the TOML encoder cannot write (a list mixing tables and values)
        raise UsageError(f"{where}: {exc}") from None
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


@dataclasses.dataclass(frozen=True)
class Setting:
    """One combination of swept values: ``values`` as ``(key, value)`` in ``--set`` order."""

    id: str
    values: tuple[tuple[str, Any], ...]
    scenario: Scenario

    @property
    def label(self) -> str:
        return setting_label(self.values)


@dataclasses.dataclass(frozen=True)
class PlannedRun:
    """One run: a setting at a seed; ``toml`` is its canonical scenario (what it records and
    what a worker loads), ``sha256`` that TOML's hash (the resumability key's third part)."""

    setting: Setting
    seed: int
    toml: bytes
    sha256: str

    @property
    def name(self) -> str:
        """``<setting-id>-seed<N>``: the recording's file name without ``.mcap``."""
        return f"{self.setting.id}-seed{self.seed}"


@dataclasses.dataclass(frozen=True)
class Plan:
    """A validated sweep: the swept ``keys``, every setting, the seeds, and the runs (settings
    in order, each over the seeds)."""

    base: Scenario
    keys: tuple[str, ...]
    settings: tuple[Setting, ...]
    seeds: tuple[int, ...]
    runs: tuple[PlannedRun, ...]
    source: str = "<scenario>"
    search: str | None = None


def plan(base: Scenario, sets: Sequence[tuple[str, Sequence[Any]]], seeds: Sequence[int], *,
         source: str = "<scenario>", search: str | None = None) -> Plan:
    """Every setting (the cartesian product of ``sets``' values, in their order) at every seed,
    each validated; the first that is not a scenario raises :class:`UsageError` before any runs.

    ``source`` names the scenario in messages; ``search`` is the folder of its plugins (its file's).
    """
    from beaconswarm.agents.scenario import ScenarioError, to_toml_bytes, with_overrides

    keys = tuple(key for key, _ in sets)
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise UsageError(f"--set {twice[0]}: given twice (list all its values in one --set KEY=V1,V2)")
    if not seeds:
        raise UsageError("--seeds: no seeds")
    total = math.prod(len(values) for _, values in sets) * len(seeds)
    if total > MAX_RUNS:
        raise UsageError(f"--set/--seeds: {total} runs, more than the {MAX_RUNS} a sweep may plan")
    settings, runs = [], []
    for combination in itertools.product(*(values for _, values in sets)):
        pairs = tuple(zip(keys, combination))
        s = apply_setting(base, pairs, source=source, search=search)
        setting = Setting(setting_id(pairs), pairs, s)
        settings.append(setting)
        for seed in seeds:
            try:
                seeded = with_overrides(s, seed=seed)
            except ScenarioError as exc:
                raise UsageError(f"--seeds {seed}: {exc}") from None
            toml = to_toml_bytes(seeded)
            runs.append(PlannedRun(setting, seed, toml, hashlib.sha256(toml).hexdigest()))
    ids = [s.id for s in settings]
    if len(set(ids)) < len(ids):  # two different settings with one id: their files would clash
        raise UsageError("--set: two settings have the same id (the same values twice?)")
    return Plan(base, keys, tuple(settings), tuple(seeds), tuple(runs), source, search)


def resolve_scenario(name: str) -> tuple[Scenario, str, str | None]:
    """``(scenario, source, search)`` for a scenario file (a path that exists, has a ``/`` or
    ends in ``.toml``) or a shipped scenario's name; raises :class:`UsageError`."""
    from beaconswarm.agents.scenario import ScenarioError, load
    from beaconswarm.launcher import scenarios

    path = Path(name)
    if path.exists() or "/" in name or name.endswith(".toml"):
        try:
            return load(path), str(path), str(path.resolve().parent)
        except ScenarioError as exc:
            raise UsageError(str(exc)) from None
    return scenarios.example(name), f"launcher/scenarios/{name}.toml", None


def check_metric(metric: str) -> str:
    """``metric`` if it can name a metric (its first part one of :data:`METRIC_ROOTS`)."""
    if metric.split(".", 1)[0] not in METRIC_ROOTS:
        raise UsageError(f"--plot {metric}: not a metric (metrics start with one of {', '.join(METRIC_ROOTS)}: e.g. localization.rmse)")
    return metric


# --------------------------------------------------------------------------- metrics


def _flatten(value: Any, name: str, out: dict[str, float]) -> None:
    """Every number under ``value`` into ``out`` by dotted name (bools as 0/1; lists, strings,
    None and non-finite numbers are no metrics)."""
    if name in _NOT_METRICS:
        return
    if isinstance(value, bool):
        out[name] = int(value)
    elif isinstance(value, (int, float)):
        if math.isfinite(value):
            out[name] = value
    elif isinstance(value, dict):
        for key, inner in value.items():
            _flatten(inner, f"{name}.{key}", out)


def metrics_of(summary: dict[str, Any]) -> dict[str, float]:
    """A run's metrics from :func:`recordings.inspect.summarize`: its numbers by dotted name
    (``localization.rmse`` m, ``radio.sent``, ``radio.dropped.<reason>`` — 0 for every reason
    that dropped nothing — ``deployment.*``, ``coverage.*``, ``rtf``, ``ticks``, ...) plus
    ``radio.delivery_ratio`` = delivered / sent (absent when nothing was sent)."""
    from beaconswarm.bus import channel

    out: dict[str, float] = {}
    for root in METRIC_ROOTS:
        if root in summary:
            _flatten(summary[root], root, out)
    for reason in (*channel.REASONS, "after_end"):
        out.setdefault(f"radio.dropped.{reason}", 0)
    radio = summary.get("radio") or {}
    if radio.get("sent"):
        out["radio.delivery_ratio"] = radio["delivered"] / radio["sent"]
    return dict(sorted(out.items()))


# --------------------------------------------------------------------------- one run


@dataclasses.dataclass(frozen=True)
class Task:
    """What a worker needs for one run (picklable): the run's canonical TOML, its plugins'
    folder, the recording to write and whether to keep it, and the runtime."""

    name: str
    toml: bytes
    search: str | None
    out: str
    keep: bool
    inproc: bool


#: In a pool worker: a run is under way (SIGTERM interrupts it) / a stop was asked for.
_in_run = False
_stopping = False


def _worker_init() -> None:
    """A pool worker: SIGINT ignored (a terminal's Ctrl-C reaches the whole process group; the
    sweep's main process orchestrates the stop), SIGTERM ends the run under way as SIGINT ends
    ``swarm run`` (a clean recording, the run reported as stopped) and any later one at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    # What every run needs, imported once per worker rather than inside the first run.
    import beaconswarm.launcher.inproc  # noqa: F401
    import beaconswarm.launcher.runner  # noqa: F401
    import beaconswarm.recordings.inspect  # noqa: F401


def _on_term(_signum: int, _frame: Any) -> None:
    global _stopping
    _stopping = True
    if _in_run:
        raise KeyboardInterrupt


def run_task(task: Task) -> dict[str, Any]:
    """Run one task and read its metrics: ``{"digest", "metrics", "problems", "wall_s",
    "runtime"}``, ``{"interrupted": True}`` if it was stopped by a signal, or ``{"error": why}``.
    A recording that is not kept is deleted once read."""
    global _in_run
    from beaconswarm.agents.scenario import loads
    from beaconswarm.recordings import inspect

    if _stopping:
        return {"interrupted": True}
    path = Path(task.out)
    try:
        s = loads(task.toml, source=f"sweep run {task.name}", search=task.search)
        t0 = time.monotonic()
        _in_run = True
        try:
            if task.inproc:
                from beaconswarm.launcher.inproc import execute_inproc

                result = execute_inproc(s, path)
            else:
                from beaconswarm.launcher import runner

                result = runner.execute(s, path)
        finally:
            _in_run = False
        wall_s = time.monotonic() - t0
        if result.stopped == "signal":
            return {"interrupted": True}
        summary = inspect.summarize(path)
        return {"digest": summary["digest"], "metrics": metrics_of(summary), "problems": result.problems(),
                "wall_s": wall_s, "runtime": result.transport}
    except KeyboardInterrupt:
        return {"interrupted": True}
    except Exception as exc:  # reported with the run's name; the sweep goes on
        return {"error": f"{type(exc).__name__}: {exc}"}
    finally:
        if not task.keep:
            with contextlib.suppress(OSError):
                path.unlink()


# --------------------------------------------------------------------------- progress


class SweepProgress:
    """Runs done out of ``total`` on ``stream``: a rich bar with elapsed time and ETA on a
    terminal, a line per finished run otherwise (logs, CI). Wall time here is for the eye only."""

    def __init__(self, total: int, stream: Any = None, label: str = "sweep") -> None:
        self.total = total
        self.done = 0
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self._t0 = time.monotonic()
        self._bar: Any = None
        self._task: Any = None
        if getattr(self.stream, "isatty", lambda: False)():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                 TextColumn("eta"), TimeRemainingColumn(), console=Console(file=self.stream), transient=False)
            self._task = self._bar.add_task(f"{label}: runs", total=total)
            self._bar.start()

    def advance(self, name: str, note: str = "") -> None:
        """Run ``name`` finished (``note``: its wall time, or what went wrong)."""
        self.done += 1
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done)
            return
        elapsed = time.monotonic() - self._t0
        eta = elapsed / self.done * (self.total - self.done)
        print(f"{self.label}: run {self.done}/{self.total} {name} {note}  eta {eta:.0f} s", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


# --------------------------------------------------------------------------- the sweep


@dataclasses.dataclass
class Outcome:
    """What :func:`execute_sweep` did: ``rows`` (the plan's runs found in ``runs.jsonl`` after
    it, plan order), how many ran now and were skipped, the runs that failed ``(name, why)``
    (not recorded: run again next time), and whether a signal stopped it."""

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    failed: list[tuple[str, str]]
    interrupted: bool

    @property
    def problems(self) -> list[tuple[str, str]]:
        """``(run, problem)`` for every recorded run that ran with a problem (a crash, a stall)."""
        return [(f"{r['setting_id']}-seed{r['seed']}", p) for r in self.rows for p in r.get("problems", ())]


def _jsonable(value: Any) -> Any:
    """``value`` for strict JSON: a non-finite float as its TOML text (``"inf"``)."""
    if isinstance(value, float) and not math.isfinite(value):
        return toml_text(value)
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def read_runs(path: Path) -> dict[tuple[str, int, str], dict[str, Any]]:
    """The rows of ``runs.jsonl`` by ``(setting_id, seed, scenario_sha256)``, the newest of each;
    a line cut short (the sweep was killed while writing it) is skipped."""
    rows: dict[tuple[str, int, str], dict[str, Any]] = {}
    if not path.is_file():
        return rows
    with path.open(encoding="utf-8") as file:
        for line in file:
            try:
                row = json.loads(line)
                rows[(row["setting_id"], int(row["seed"]), row["scenario_sha256"])] = row
            except (ValueError, KeyError, TypeError):
                continue
    return rows


def append_run(path: Path, row: dict[str, Any]) -> None:
    """Append ``row`` to ``runs.jsonl`` as one line, on disk before this returns (a sweep killed
    right after keeps it); a previous line cut short is ended first."""
    line = json.dumps(_jsonable(row), allow_nan=False, separators=(",", ":")) + "\n"
    with path.open("a+b") as file:
        if file.tell() > 0:
            file.seek(-1, os.SEEK_END)
            if file.read(1) != b"\n":
                line = "\n" + line
        file.write(line.encode())
        file.flush()
        os.fsync(file.fileno())


def _write_settings(out: Path, p: Plan) -> None:
    """``settings.json``: every setting id of this and earlier sweeps into ``out`` -> its values."""
    path = out / SETTINGS_FILE
    known: dict[str, Any] = {}
    with contextlib.suppress(OSError, ValueError):
        known = json.loads(path.read_text())
    known.update({s.id: _jsonable(dict(s.values)) for s in p.settings})
    path.write_text(json.dumps(known, indent=2, sort_keys=True) + "\n")


def _reusable(row: dict[str, Any] | None, out: Path, record: bool) -> bool:
    """Whether a recorded row stands for its run (see the module docstring)."""
    if row is None or row.get("problems"):
        return False
    return not record or (row.get("recording") is not None and (out / row["recording"]).is_file())


def cores() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def execute_sweep(p: Plan, out: Path, *, jobs: int = 1, inproc: bool = False, record: bool = True,
                  stream: Any = None, label: str = "sweep") -> Outcome:
    """Run the runs of ``p`` that ``out/runs.jsonl`` does not hold yet, ``jobs`` at a time, each
    in one process (``inproc``; with one job, in this one) or as one process per agent (each
    launched from a pool worker); ``record``: keep each recording as
    ``out/runs/<setting-id>-seed<N>.mcap`` (else a temporary file in ``out``, deleted once read). Progress
    on ``stream`` (default stderr). SIGINT/SIGTERM stop it: runs under way are stopped and not
    recorded, the finished ones are kept (``Outcome.interrupted``)."""
    if not 1 <= jobs <= cores():
        raise UsageError(f"--jobs: {jobs}: this machine runs at most {cores()} jobs at once (its cores)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs_file = out / RUNS_FILE
    _write_settings(out, p)
    known = read_runs(runs_file)
    todo = [r for r in p.runs if not _reusable(known.get((r.setting.id, r.seed, r.sha256)), out, record)]
    skipped = len(p.runs) - len(todo)
    stream = stream if stream is not None else sys.stderr
    if skipped:
        print(f"{label}: skipped {skipped} runs already in {runs_file}", file=stream, flush=True)
    failed: list[tuple[str, str]] = []
    ran = 0
    interrupted = False
    shown = SweepProgress(len(todo), stream, label)
    with contextlib.ExitStack() as stack:
        if record:
            (out / RUNS_DIR).mkdir(exist_ok=True)
            where = out / RUNS_DIR
        else:
            # In the sweep's folder, not /tmp (often a RAM disk): one big recording at a time per job.
            where = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix=".no-record-", dir=out)))
        tasks = {r.name: (r, Task(r.name, r.toml, p.search, str(where / f"{r.name}.mcap"), record, inproc)) for r in todo}

        def finished(name: str, result: dict[str, Any]) -> None:
            nonlocal ran
            run = tasks[name][0]
            if "error" in result or "interrupted" in result:
                why = result.get("error", "stopped by a signal")
                failed.append((name, why))
                shown.advance(name, f"failed: {why}")
                return
            row = {"setting_id": run.setting.id, "seed": run.seed, "scenario_sha256": run.sha256,
                   "setting": dict(run.setting.values), "digest": result["digest"],
                   "recording": f"{RUNS_DIR}/{name}.mcap" if record else None, "runtime": result["runtime"],
                   "wall_s": result["wall_s"], "problems": result["problems"], "metrics": result["metrics"]}
            append_run(runs_file, row)
            ran += 1
            shown.advance(name, f"({result['wall_s']:.1f} s)" + (f" problems: {'; '.join(result['problems'])}" if result["problems"] else ""))

        try:
            stack.enter_context(_term_as_interrupt())
            if jobs == 1 and inproc:
                _run_here([t for _, t in tasks.values()], finished)
            else:
                _run_pool([t for _, t in tasks.values()], jobs, finished, failed)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            shown.close()
    known = read_runs(runs_file)
    rows = [known[key] for r in p.runs if (key := (r.setting.id, r.seed, r.sha256)) in known]
    return Outcome(rows, ran, skipped, failed, interrupted)


@contextlib.contextmanager
def _term_as_interrupt() -> Iterator[None]:
    """SIGTERM stops the sweep as SIGINT does (main thread only; restored afterwards)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_here(tasks: Iterable[Task], finished: Callable[[str, dict[str, Any]], None]) -> None:
    """Run in-process tasks one after another in this process; a run stopped by a signal stops
    the sweep. (A multi-process run always goes to a worker: its launcher takes SIGINT for
    itself, and one stopped during start-up says so only as an error.)"""
    for task in tasks:
        result = run_task(task)
        if result.get("interrupted"):
            raise KeyboardInterrupt
        finished(task.name, result)


def _run_pool(tasks: Sequence[Task], jobs: int, finished: Callable[[str, dict[str, Any]], None],
              failed: list[tuple[str, str]]) -> None:
    """Run the tasks on ``jobs`` worker processes from the project's forkserver
    (:func:`launcher.supervisor.context`: its preloaded modules, started before any Zenoh session,
    so a worker can itself start the processes of a run). At most ``jobs`` tasks are handed out
    at once, so a stop has nothing queued to cancel. On KeyboardInterrupt every worker gets
    SIGTERM (:func:`_on_term`), the runs that still finish are kept, and it propagates."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from beaconswarm.launcher.supervisor import context

    queue = iter(tasks)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context(), initializer=_worker_init) as pool:
        inflight = {pool.submit(run_task, task): task for task in itertools.islice(queue, jobs)}
        try:
            while inflight:
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for future in done:
                    task = inflight.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool as exc:  # a worker died (killed, out of memory): the pool is gone
                        failed.append((task.name, f"a worker process died ({exc})"))
                        failed.extend((t.name, "not run: a worker process died") for t in [*inflight.values(), *queue])
                        return
                    finished(task.name, result)
                    following = next(queue, None)
                    if following is not None:
                        inflight[pool.submit(run_task, following)] = following
        except KeyboardInterrupt:
            # ProcessPoolExecutor has no public list of its workers; _processes is {pid: process}.
            for process in list(getattr(pool, "_processes", {}).values()):
                with contextlib.suppress(OSError):
                    os.kill(process.pid, signal.SIGTERM)
            for future in wait(inflight).done:
                with contextlib.suppress(Exception):
                    result = future.result()
                    if "digest" in result:
                        finished(inflight[future].name, result)  # it ended before the stop: keep it
            raise


# --------------------------------------------------------------------------- the table


def table(p: Plan, rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One flat row per run (plan order): ``setting_id``, ``seed``, ``set:<key>`` per swept key,
    ``digest``, ``problems`` (how many), then every metric (sorted; None where a run has none)."""
    metrics = sorted({m for row in rows for m in row["metrics"]})
    out = []
    for row in rows:
        flat: dict[str, Any] = {"setting_id": row["setting_id"], "seed": row["seed"]}
        for key in p.keys:
            value = row["setting"].get(key)
            flat[SET_PREFIX + key] = value if isinstance(value, (bool, int, float, str)) else toml_text(value)
        flat["digest"] = row["digest"]
        flat["problems"] = len(row.get("problems", ()))
        flat.update({m: row["metrics"].get(m) for m in metrics})
        out.append(flat)
    return out


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> dict[str, Any]:
    """``n``, ``mean``, sample ``std`` (ddof 1) and the ``confidence`` interval of the mean
    (Student t with n - 1 dof: mean +- t * std / sqrt(n)) as ``ci_low``/``ci_high``; std and
    the interval are None for fewer than 2 values, everything but n for none."""
    import numpy as np
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci_low": None, "ci_high": None}
    mean = float(x.mean())
    if n < 2:
        return {"n": n, "mean": mean, "std": None, "ci_low": None, "ci_high": None}
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci_low": mean - half, "ci_high": mean + half}


def summarize_sweep(p: Plan, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per setting (plan order), per metric: :func:`mean_ci` over its runs (those with a value)."""
    flat = table(p, rows)
    metrics = [c for c in (flat[0] if flat else {}) if c not in ("setting_id", "seed", "digest", "problems") and not c.startswith(SET_PREFIX)]
    settings = []
    for setting in p.settings:
        mine = [r for r in flat if r["setting_id"] == setting.id]
        settings.append({
            "id": setting.id,
            "setting": _jsonable(dict(setting.values)),
            "label": setting.label,
            "runs": len(mine),
            "metrics": {m: mean_ci([r[m] for r in mine if r[m] is not None]) for m in metrics},
        })
    return {"scenario": p.base.name, "keys": list(p.keys), "seeds": list(p.seeds), "confidence": CONFIDENCE,
            "settings": settings}


def write_results(p: Plan, rows: Sequence[dict[str, Any]], out: Path) -> tuple[dict[str, Any], list[Path]]:
    """``results.csv``, ``results.json``, ``results.parquet`` (if pyarrow imports) and
    ``summary.json`` in ``out``; returns the summary and the files written."""
    out = Path(out)
    flat = table(p, rows)
    columns = list(flat[0]) if flat else ["setting_id", "seed", *(SET_PREFIX + k for k in p.keys), "digest", "problems"]
    written = []
    with (out / f"{TABLE_STEM}.csv").open("w", newline="", encoding="utf-8") as file:
        writer = csv.DictWriter(file, fieldnames=columns)
        writer.writeheader()
        writer.writerows({k: "" if v is None else v for k, v in row.items()} for row in flat)
    written.append(out / f"{TABLE_STEM}.csv")
    (out / f"{TABLE_STEM}.json").write_text(json.dumps(_jsonable(flat), indent=1) + "\n")
    written.append(out / f"{TABLE_STEM}.json")
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        pass
    else:
        try:
            pyarrow.parquet.write_table(pyarrow.Table.from_pylist(flat), out / f"{TABLE_STEM}.parquet")
            written.append(out / f"{TABLE_STEM}.parquet")
        except (pyarrow.ArrowException, ValueError, TypeError) as exc:  # a column of mixed types
            print(f"swarm sweep: warning: no {TABLE_STEM}.parquet: {exc}", file=sys.stderr)
    summary = summarize_sweep(p, rows)
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=1) + "\n")
    written.append(out / SUMMARY_FILE)
    return summary, written


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.6g}"


def format_summary(summary: dict[str, Any], show: Sequence[str] | None = None) -> str:
    """The printed table: per setting, one line per metric (``show``: only those) with n, mean,
    std and the confidence interval of the mean."""
    lines = []
    percent = f"{summary['confidence']:.0%} CI"
    for setting in summary["settings"]:
        lines.append(f"setting {setting['id']}: {setting['label']} ({setting['runs']} runs)")
        metrics = [m for m in setting["metrics"] if not show or m in show]
        width = max((len(m) for m in metrics), default=6)
        lines.append(f"  {'metric':<{width}}  {'n':>4}  {'mean':>12}  {'std':>12}  {percent}")
        for m in metrics:
            st = setting["metrics"][m]
            ci = f"[{_number(st['ci_low'])}, {_number(st['ci_high'])}]" if st["ci_low"] is not None else "-"
            lines.append(f"  {m:<{width}}  {st['n']:>4}  {_number(st['mean']):>12}  {_number(st['std']):>12}  {ci}")
    return "\n".join(lines)


def plot(summary: dict[str, Any], metric: str, path: Path) -> Path | None:
    """``metric``'s mean with its confidence interval against the first swept key's values
    (PNG, matplotlib's Agg), one line per combination of the other keys' values; None (no file)
    when no run has the metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = summary["keys"]
    settings = [s for s in summary["settings"] if s["metrics"].get(metric, {}).get("n")]
    if not settings:
        return None
    x_key = keys[0] if keys else None
    values = [s["setting"][x_key] for s in settings] if x_key else []
    numeric = bool(values) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    # Categorical values (strings, bools, tables) go at 0, 1, ... in the order they were listed.
    categories = list(dict.fromkeys(toml_text(v) for v in values)) or ["(no swept key)"]

    def x_of(s: dict[str, Any]) -> float:
        if x_key is None:
            return 0
        return s["setting"][x_key] if numeric else categories.index(toml_text(s["setting"][x_key]))

    groups: dict[str, list[dict[str, Any]]] = {}
    for s in settings:
        rest = " ".join(f"{k}={toml_text(s['setting'][k])}" for k in keys[1:])
        groups.setdefault(rest, []).append(s)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    try:
        for label, members in groups.items():
            st = [m["metrics"][metric] for m in members]
            mean = [v["mean"] for v in st]
            # An interval needs 2 runs: a lone run is drawn without a bar.
            low = [v["mean"] - v["ci_low"] if v["ci_low"] is not None else 0.0 for v in st]
            high = [v["ci_high"] - v["mean"] if v["ci_high"] is not None else 0.0 for v in st]
            ax.errorbar([x_of(m) for m in members], mean, yerr=[low, high], marker="o", capsize=4, label=label or None)
        if not numeric:
            ax.set_xticks(range(len(categories)), categories)
        ax.set_xlabel(x_key or "")
        ax.set_ylabel(metric)
        n = max(s["metrics"][metric]["n"] for s in settings)
        ax.set_title(f"{summary['scenario']}: {metric}, mean and {summary['confidence']:.0%} CI (n <= {n} seeds)", fontsize=10)
        if any(groups):
            ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return Path(path)


def plot_path(out: Path, metric: str) -> Path:
    """``out/<metric>.png`` (a metric name is dotted words; anything else becomes ``_``)."""
    return Path(out) / (re.sub(r"[^A-Za-z0-9_.-]", "_", metric) + ".png")
