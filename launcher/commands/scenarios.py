"""``swarm scenarios [list]`` and ``swarm scenarios show NAME``: the shipped scenarios.

The shipped scenarios are ``launcher/scenarios/<name>.toml`` (:mod:`launcher.scenarios`; the
embedded default of ``swarm demo`` is ``demo.toml`` among them).
"""

from __future__ import annotations

import argparse

from beaconswarm.launcher.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("scenarios", help="list the shipped scenarios or print one's TOML",
                                   description="List the shipped scenarios (the default), or print one's TOML.")
    inner = parser.add_subparsers(dest="action", metavar="ACTION")
    inner.add_parser("list", help="one line per shipped scenario: name, beacons, robots, duration, description "
                                  "(the default)")
    show = inner.add_parser("show", help="print a shipped scenario's TOML (a starting point for your own)")
    show.add_argument("name", metavar="NAME", help="scenario name, as listed by `swarm scenarios`")
    parser.set_defaults(func=_scenarios, action=None)


def _scenarios(args: argparse.Namespace) -> int:
    if args.action == "show":
        print(source(args.name), end="")
        return 0
    print(format_list(listing()))
    return 0


def source(name: str) -> str:
    """The shipped file's TOML text, comments included (``UsageError`` naming the known ones)."""
    import importlib.resources

    from beaconswarm.launcher import scenarios

    known = scenarios.examples()
    stem = name[: -len(".toml")] if name.endswith(".toml") else name
    if stem not in known:
        raise UsageError(f"no shipped scenario {name!r} (shipped: {', '.join(known)})")
    return (importlib.resources.files(scenarios) / f"{stem}.toml").read_text(encoding="utf-8")


def description(text: str) -> str:
    """The first line of the file's leading comment block ('' if it has none)."""
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            return stripped.lstrip("#").strip()
        return ""
    return ""


def listing() -> list[dict]:
    """One row per shipped scenario: name, beacons (at the start), robots, duration (s), description."""
    from beaconswarm.launcher import scenarios

    rows = []
    for name in scenarios.examples():
        s = scenarios.example(name)
        rows.append({"name": name, "beacons": len(s.beacons), "robots": len(s.robots),
                     "duration": s.duration, "description": description(source(name))})
    return rows


def format_list(rows: list[dict]) -> str:
    header = ("name", "beacons", "robots", "duration", "description")
    table = [header] + [(r["name"], str(r["beacons"]), str(r["robots"]), f"{r['duration']:g} s", r["description"])
                        for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header) - 1)]
    lines = []
    for row in table:
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:-1], widths[1:])]
        lines.append("  ".join([*cells, row[-1]]).rstrip())
    return "\n".join(lines)
