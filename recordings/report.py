"""``swarm report FILE -o report.html``: one self-contained HTML page about a recording.

Read in one pass (:func:`recordings.reader.messages`) beside ``swarm inspect``'s summary (the
same figures, :func:`recordings.inspect.summarize`). The page holds the attached scenario;
per robot, its position error over time with the ±2σ band of its own covariance and the ticks a
ToTal fix was fused; trajectories, truth against estimate, over the mission with the beacons; the
radio per link and reason; beacons over time (joins) and the ``deployment`` / ``coverage``
sections; and every control event (crashes, stalls, refusals, rejections). Figures are PNG
(matplotlib, Agg) embedded as data URIs: the page needs no other file and no network.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT
from beaconswarm.bus import messages
from beaconswarm.recordings import inspect, reader

NS_PER_S = 1e9
#: Control verbs the page lists as events.
EVENT_VERBS = ("crashed", "stalled", "refused", "rejected", "exited", "quiet")


class _Collected:
    """What the figures need, gathered in one pass over the recording."""

    def __init__(self) -> None:
        self.truth: dict[str, list[tuple[float, float, float]]] = defaultdict(list)  # id -> (t, x, y)
        self.estimate: dict[str, list[tuple[float, float, float, float, bool]]] = defaultdict(list)  # t, x, y, 2σ, updated
        self.beacons: dict[str, tuple[float, float]] = {}
        self.robots: set[str] = set()
        self.links: Counter[tuple[str, str, str]] = Counter()  # (src, receiver, outcome)
        self.joins: list[tuple[float, str, str]] = []
        self.events: list[tuple[float, str, str, str]] = []

    def add(self, sim_ns: int, message: Any) -> None:
        t = sim_ns / NS_PER_S
        if isinstance(message, messages.Hello) and message.kind == "robot":
            self.robots.add(message.id)
        elif isinstance(message, messages.Truths):
            for truth in message.each():
                self.add(sim_ns, truth)
        elif isinstance(message, messages.Truth):
            self.truth[message.id].append((t, message.pose[0], message.pose[1]))
        elif isinstance(message, messages.Done):
            if message.state is not None:
                self.add(sim_ns, message.state)
        elif isinstance(message, messages.State):
            if message.kind == "robot" and len(message.pose) >= 2:
                cov = message.covariance
                spread = math.sqrt(max(cov[0][0] + cov[1][1], 0.0)) if len(cov) >= 2 else float("nan")
                self.estimate[message.id].append((t, message.pose[0], message.pose[1], 2.0 * spread, message.updated))
        elif isinstance(message, messages.ChannelReport):
            for src, _seq, _copies, _due in message.delivered:
                self.links[(src, message.receiver, "delivered")] += 1
            for src, _seq, reason in message.dropped:
                self.links[(src, message.receiver, reason)] += 1
        elif isinstance(message, messages.Join):
            self.joins.append((t, message.id, message.kind))
        elif isinstance(message, messages.Control) and message.verb in EVENT_VERBS:
            self.events.append((t, message.verb, message.process, message.detail))

    def finish(self) -> None:
        robots = self.robots | set(self.estimate)
        for agent, track in self.truth.items():
            if agent not in robots and track:
                self.beacons[agent] = track[0][1:]
        self.robots = robots


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def error_figure(c: _Collected, robot: str) -> str | None:
    """Position error of ``robot`` over time, the ±2σ of its covariance, and its fix ticks."""
    truth = {round(t, 9): (x, y) for t, x, y in c.truth.get(robot, [])}
    rows = [(t, math.hypot(x - truth[round(t, 9)][0], y - truth[round(t, 9)][1]), band, updated)
            for t, x, y, band, updated in c.estimate.get(robot, []) if round(t, 9) in truth]
    if not rows:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 2.6))
    ts = [r[0] for r in rows]
    ax.fill_between(ts, [0.0] * len(rows), [r[2] for r in rows], color="tab:blue", alpha=0.2, label="2σ (estimate's covariance)")
    ax.plot(ts, [r[1] for r in rows], color="tab:blue", label="position error")
    fixes = [r for r in rows if r[3]]
    ax.plot([r[0] for r in fixes], [r[1] for r in fixes], "|", color="tab:green", markersize=8, label="ToTal fix fused")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("error (m)")
    ax.set_title(f"{robot}: localization error")
    ax.legend(loc="upper right", fontsize=7)
    return _png(fig)


def trajectory_figure(c: _Collected, mission: list[list[float]] | None) -> str | None:
    """Every robot's true and estimated path over the mission, with the beacons."""
    if not c.truth:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    if mission:
        xs, ys = zip(*(list(mission) + [mission[0]]))
        ax.plot(xs, ys, color="0.6", linewidth=1, label="mission")
    for robot in sorted(c.robots):
        truth = c.truth.get(robot, [])
        if truth:
            line, = ax.plot([p[1] for p in truth], [p[2] for p in truth], linewidth=1.2, label=f"{robot} truth")
            estimate = c.estimate.get(robot, [])
            ax.plot([p[1] for p in estimate], [p[2] for p in estimate], "--", linewidth=1, color=line.get_color(), label=f"{robot} estimate")
    if c.beacons:
        ax.scatter([p[0] for p in c.beacons.values()], [p[1] for p in c.beacons.values()], marker="^", color="k", label="beacons", zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="best")
    return _png(fig)


def growth_figure(c: _Collected, initial: int) -> str | None:
    """Beacons in the run over time (the initial ones, then every beacon that joined)."""
    joined = sorted(t for t, _id, kind in c.joins if kind == "beacon")
    if not joined:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 2.4))
    ax.step([0.0, *joined], [initial + i for i in range(len(joined) + 1)], where="post")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("beacons")
    ax.set_title("deployment: beacons over time")
    return _png(fig)


def _table(header: list[str], rows: list[list[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _mission(scenario_toml: str | None) -> list[list[float]] | None:
    if not scenario_toml:
        return None
    import tomllib

    try:
        mission = tomllib.loads(scenario_toml).get("mission")
    except tomllib.TOMLDecodeError:
        return None
    return mission if isinstance(mission, list) else None


def _section(title: str, body: str) -> str:
    return f"<section><h2>{html.escape(title)}</h2>{body}</section>"


def _image(src: str | None, alt: str) -> str:
    return f'<img src="{src}" alt="{html.escape(alt)}">' if src else f"<p>(no data for: {html.escape(alt)})</p>"


def build(path: Path) -> tuple[str, dict[str, Any]]:
    """The HTML page for the recording at ``path`` and what it shows (for tests and ``--json``)."""
    summary = inspect.summarize(path)
    c = _Collected()
    for _key, sim_ns, _publish, message in reader.messages(path):
        if message is not None:
            c.add(sim_ns, message)
    c.finish()
    scenario_toml = reader.attachments(path).get(SCENARIO_ATTACHMENT)
    scenario_text = scenario_toml.decode("utf-8", "replace") if scenario_toml is not None else None
    run = summary.get("run", {})
    kinds = Counter(a["kind"] for a in summary["agents"])
    overview = _table(["figure", "value"], [
        ["scenario / seed", f"{run.get('scenario', '?')} / {run.get('seed', '?')}"],
        ["agents (beacons + robots)", f"{kinds['beacon'] + kinds['robot']} ({kinds['beacon']} + {kinds['robot']})"],
        ["ticks run", summary["last_tick"]],
        ["simulated s", f"{summary['sim_seconds']:.2f}"],
        ["radio sent / delivered", f"{summary['radio']['sent']} / {summary['radio']['delivered']}"],
        ["radio dropped", ", ".join(f"{k} {n}" for k, n in summary["radio"]["dropped"].items()) or "none"],
        ["localization RMSE / max (m)", f"{inspect.figure(summary['localization']['rmse'])} / {inspect.figure(summary['localization']['max_error'])}"],
        ["digest", summary["digest"]],
    ])
    errors = [(robot, error_figure(c, robot)) for robot in sorted(c.robots)]
    radio_rows = []
    by_link: dict[tuple[str, str], Counter[str]] = defaultdict(Counter)
    for (src, receiver, outcome), n in c.links.items():
        by_link[(src, receiver)][outcome] += n
    reasons = sorted({o for counts in by_link.values() for o in counts} - {"delivered"})
    for (src, receiver), counts in sorted(by_link.items()):
        radio_rows.append([src, receiver, counts["delivered"], *(counts[r] for r in reasons)])
    initial = kinds["beacon"] - sum(1 for _t, _id, kind in c.joins if kind == "beacon")
    sections = [
        _section("Run", overview),
        _section("Localization error", "".join(_image(src, f"{robot} localization error") for robot, src in errors) or "<p>no robot</p>"),
        _section("Trajectories", _image(trajectory_figure(c, _mission(scenario_text)), "trajectories")),
        _section("Radio by link", _table(["sender", "receiver", "delivered", *reasons], radio_rows) if radio_rows else "<p>no radio traffic</p>"),
    ]
    if summary.get("deployment") is not None or c.joins:
        growth = growth_figure(c, initial)
        rows = [[k, v] for k, v in (summary.get("deployment") or {}).items() if not isinstance(v, (dict, list))]
        sections.append(_section("Deployment", (_image(growth, "beacons over time") if growth else "") + (_table(["figure", "value"], rows) if rows else "")))
    if summary.get("coverage") is not None:
        rows = [[k, v] for k, v in summary["coverage"].items() if not isinstance(v, (dict, list))]
        sections.append(_section("Coverage", _table(["figure", "value"], rows)))
    sections.append(_section("Events (crashes, stalls, refusals, rejections)",
                             _table(["t (s)", "event", "process", "detail"], [[f"{t:.2f}", v, p, d] for t, v, p, d in c.events])
                             if c.events else "<p>none: no process crashed, stalled or was refused</p>"))
    if scenario_text is not None:
        sections.append(_section("Scenario (attached)", f"<pre>{html.escape(scenario_text)}</pre>"))
    title = f"beaconswarm report: {run.get('scenario', path.name)} (seed {run.get('seed', '?')})"
    page = (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{html.escape(title)}</h1><p class='file'>{html.escape(str(path))}</p>{''.join(sections)}</body></html>"
    )
    shown = {"robots": sorted(c.robots), "figures": page.count("<img "), "links": len(radio_rows), "events": len(c.events)}
    return page, shown


_CSS = (
    "body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em;color:#222}"
    "h1{font-size:1.4em}h2{font-size:1.1em;border-bottom:1px solid #ccc;padding-bottom:.2em}"
    "table{border-collapse:collapse;font-size:.9em}td,th{border:1px solid #ddd;padding:.2em .6em;text-align:left}"
    "img{max-width:100%;display:block;margin:.5em 0}pre{background:#f6f6f6;padding:.6em;font-size:.8em;overflow:auto}"
    ".file{color:#666;font-size:.85em}"
)


def report(path: Path, out: Path) -> dict[str, Any]:
    """Write the page for ``path`` to ``out``; returns what it shows."""
    page, shown = build(Path(path))
    Path(out).write_text(page, encoding="utf-8")
    return {**shown, "file": str(out), "bytes": len(page.encode())}
