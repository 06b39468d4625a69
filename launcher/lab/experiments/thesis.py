"""``swarm experiment thesis``: run every experiment and write one reproduction report.

For each figure of the thesis's chapter 6 (Figs. 40-61, with sub-figures where the thesis makes
distinct claims) a :class:`Claim` holds the thesis's statement and two functions: ``measure``
computes our numbers now, from the experiments' ``metrics.json`` or by calling the project's
science functions directly, and ``judge`` turns them into a :class:`Finding` — what we get, a
verdict and why. Nothing in the report is hard-coded: every number comes from code run by
:func:`run`, and every verdict from a stated test on those numbers.

Verdicts (:data:`VERDICTS`):

- "reproduced": the stated test passes (for a picture: we draw it and its qualitative statement
  passes a computed check, named in the reason);
- "corrected": the thesis's statement is wrong for a known reason (an erratum: design notes,
  README "Science"), and we give the correct number;
- "differs": our result differs; the reason says how and, as far as known, why;
- "not applicable": the figure makes no claim a computation can test (a diagram).

The thesis numbers two captions "Figure 56" (the density R, and R-hat/F of robot 1): the second
is reported as "56 (2nd)". Its two "Figure 57" captions show one experiment, reported as 57a/57b
as the text refers to them. Fig. 37 (chapter 5) is added because its metric is worth a note.
:data:`SECTION_CLAIMS` add results the thesis discusses in other sections, with no ch. 6 figure:
the quadrotor EKF (Sec. 3.5.3), the J(s) trade-off (App. A), the patterns' density (Sec. 4.3.1),
exploration on a density-adaptive tessellation and Example 5.4.1's visit model (Sec. 5.4) and the
distributed controller of mixed coverage (Sec. 5.5.2), labelled by section ("§3.5.3", "App. A",
"§4.3.1", "§5.4", "§5.5.2") and marked ``"kind": "section"`` in the rows.

Outputs: ``out/localization``, ``out/deployment``, ``out/coverage`` (each experiment's own
``metrics.json`` and figures), ``out/REPRODUCTION.md`` (the table, figures linked relative to
``out``) and ``out/reproduction.json``. ``quick`` runs the experiments at small sizes (tests).
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path


from beaconswarm.launcher.lab import experiments as _entries
from beaconswarm.launcher.lab.thesis.claim import VERDICTS, Claim, Finding, plain
from beaconswarm.launcher.lab.thesis.claims import CLAIMS, SECTION_CLAIMS
from beaconswarm.launcher.lab.thesis.context import Context

METRICS_FILE = "reproduction.json"
REPORT_FILE = "REPRODUCTION.md"
FIGURES_GLOB = "*/*.png"
"""Where the experiments' figures are, relative to ``out`` (for the command's listing)."""

#: The experiments the report runs: every other entry of :mod:`launcher.lab.experiments`.
EXPERIMENTS = {name: f"{_entries.__name__}.{name}" for name in _entries.names() if name != __name__.rpartition(".")[2]}
#: Keyword options of each experiment's ``run``: the defaults (the thesis's sizes) and quick ones.
FULL_OPTIONS: dict[str, dict] = {"localization": {}, "deployment": {}, "coverage": {}}
QUICK_OPTIONS: dict[str, dict] = {
    "localization": {"runs": 10, "figures": False},
    "deployment": {"per_side": 30, "budget": 50, "figures": False},
    "coverage": {"iterations": 120, "lloyd_restarts": 1, "lloyd_grid": 40},
}

#: Sizes of the section claims' direct computations (``options["sections"]``): the quadrotor's
#: Monte Carlo runs, the J(s) trade-off curve's weights w2 and ascent steps, and the exploration
#: iterations on the uniform and the density-adaptive tessellations (§5.4).
FULL_OPTIONS["sections"] = {"quadrotor_runs": 300, "omega2": [0.0, 0.5, 1.0, 2.0, 4.0, 8.0], "ascent_steps": 120,
                            "explore_iterations": 1000}
QUICK_OPTIONS["sections"] = {"quadrotor_runs": 30, "omega2": [0.0, 1.0, 4.0], "ascent_steps": 40, "explore_iterations": 600}


# ----------------------------------------------------------------------------------------------
# Running, the report and the table.
# ----------------------------------------------------------------------------------------------


def figure_number(figure: str) -> int | None:
    """The thesis's figure number of a claim's label ("42b" -> 42, "56 (2nd)" -> 56); None for a
    section claim's label ("§3.5.3", "App. A")."""
    match = re.match(r"\d+", figure)
    return int(match.group()) if match else None


def run_experiments(out: Path, seed: int, options: dict[str, dict]) -> tuple[dict[str, dict], dict[str, float]]:
    """Run the three experiments into ``out/<name>``; their metrics and wall seconds."""
    import importlib

    metrics, seconds = {}, {}
    for name, module in EXPERIMENTS.items():
        started = time.monotonic()
        metrics[name] = importlib.import_module(module).run(out=out / name, seed=seed, **options[name])
        seconds[name] = round(time.monotonic() - started, 1)
    return metrics, seconds


def evaluate(claim: Claim, ctx: Context) -> dict:
    """One claim's row: the statement, our numbers, what we get, the verdict and why."""
    started = time.monotonic()
    numbers = plain(claim.measure(ctx))
    finding = claim.judge(numbers)
    seconds = round(time.monotonic() - started, 2)
    drawn = [f for f in claim.figures if (ctx.out / f).exists()]
    if claim.illustration and finding.verdict == "reproduced":
        if drawn:
            finding = finding._replace(reason=f"{finding.reason.rstrip('.')}. Our picture: {', '.join(drawn)}.")
        else:
            finding = Finding("differs", finding.ours, "our picture is not drawn in this run (figures off: "
                              f"{', '.join(claim.figures)}); the computed test passes - {finding.reason}")
    if finding.verdict not in VERDICTS:
        raise ValueError(f"Fig. {claim.figure}: verdict {finding.verdict!r} not in {VERDICTS}")
    if finding.verdict != "reproduced" and not finding.reason.strip():
        raise ValueError(f"Fig. {claim.figure}: {finding.verdict!r} needs a reason")
    number = figure_number(claim.figure)
    return {"figure": claim.figure, "number": number, "kind": "figure" if number is not None else "section",
            "section": claim.section,
            "thesis": claim.thesis, "ours": finding.ours, "verdict": finding.verdict, "reason": finding.reason,
            "numbers": numbers, "figures": drawn,
            "missing_figures": [f for f in claim.figures if not (ctx.out / f).exists()], "seconds": seconds}


def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm experiment thesis``'s options (``run``'s keywords)."""
    parser.add_argument("--quick", action="store_true", help="small sizes: a smoke test, not the thesis's numbers")


def run(out: Path, seed: int = 0, quick: bool = False) -> dict:
    """Run every experiment, evaluate every claim; write ``REPRODUCTION.md`` and ``reproduction.json``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    options = QUICK_OPTIONS if quick else FULL_OPTIONS
    started = time.monotonic()
    metrics, seconds = run_experiments(out, seed, options)
    ctx = Context(out, seed, metrics, options)
    claims_started = time.monotonic()
    claims = [evaluate(c, ctx) for c in CLAIMS + SECTION_CLAIMS]
    seconds["claims"] = round(time.monotonic() - claims_started, 1)
    seconds["total"] = round(time.monotonic() - started, 1)
    result = {
        "seed": seed, "quick": quick, "options": options, "seconds": seconds,
        "experiments": {name: f"{name}/metrics.json" for name in EXPERIMENTS},
        "counts": {v: sum(c["verdict"] == v for c in claims) for v in VERDICTS},
        "claims": claims,
    }
    (out / METRICS_FILE).write_text(json.dumps(result, indent=2, allow_nan=False))
    (out / REPORT_FILE).write_text(markdown(result))
    return result


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown(result: dict) -> str:
    """The reproduction report: settings, counts, then one table row per claim."""
    counts = ", ".join(f"{n} {v}" for v, n in result["counts"].items())
    size = "quick (small sizes, a smoke test)" if result["quick"] else "full (the experiments' defaults)"
    lines = [
        "# Reproduction of the thesis's chapter 6",
        "",
        f"Seed {result['seed']}, {size}; experiments took "
        + ", ".join(f"{k} {v} s" for k, v in result["seconds"].items() if k not in ("claims", "total"))
        + f", the claims {result['seconds']['claims']} s. Every number below was computed by this run "
        "(`launcher/lab/experiments/thesis.py`, its claims in `launcher/lab/thesis/`); each experiment's own metrics are in its folder's `metrics.json`.",
        "",
        f"**Verdicts:** {counts}.",
        "",
        "Verdicts: *reproduced* (the stated test passes), *corrected* (the thesis is wrong for a known reason; our "
        "number is the correct one), *differs* (our result differs; the reason says how and why), *not applicable* "
        "(nothing to compute). The thesis has two captions numbered 56: the second is \"56 (2nd)\". Fig. 37 "
        "(chapter 5) is added after the figures, then results of other sections that no ch. 6 figure shows, "
        "labelled by section (" + ", ".join(f"\"{c.figure}\"" for c in SECTION_CLAIMS) + ").",
        "",
        "| Fig. | § | thesis says | we get | verdict | why | our figures |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in result["claims"]:
        links = ", ".join(f"[{Path(f).stem}]({f})" for f in c["figures"])
        if c["missing_figures"]:
            links += (", " if links else "") + "not drawn: " + ", ".join(c["missing_figures"])
        lines.append(f"| {c['figure']} | {c['section']} | {_cell(c['thesis'])} | {_cell(c['ours'])} | "
                     f"**{c['verdict']}** | {_cell(c['reason'])} | {links or '-'} |")
    return "\n".join(lines) + "\n"


def format_table(metrics: dict) -> str:
    """A compact summary: the counts per verdict, then one line per figure."""
    lines = ["thesis reproduction: " + ", ".join(f"{n} {v}" for v, n in metrics["counts"].items())]
    for c in metrics["claims"]:
        ours = c["ours"] if len(c["ours"]) <= 110 else c["ours"][:107] + "..."
        label = f"Fig. {c['figure']}" if c.get("kind", "figure") == "figure" else c["figure"]
        lines.append(f"{label:<14}{c['verdict']:<16}{ours}")
    return "\n".join(lines)
