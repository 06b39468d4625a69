"""``swarm bench replay``: ``swarm replay --max`` of the demo recording beside a bare Zenoh
publisher putting the same payloads, in one run (:func:`recordings.replay.bench`)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

#: The target of issue 12: the demo recording replayed at >= 50x real time.
TARGET_RTF = 50.0


def run(quick: bool = False) -> dict[str, Any]:
    """Record the demo in one process (2 simulated s with ``quick``), then replay it both ways."""
    from beaconswarm.agents import scenario as scn
    from beaconswarm.launcher import scenarios
    from beaconswarm.launcher.inproc import execute_inproc
    from beaconswarm.recordings.replay import bench

    s = scenarios.demo()
    if quick:
        s = scn.with_overrides(s, duration=2.0)
    with tempfile.TemporaryDirectory(prefix="swarm-bench-replay-") as tmp:
        path = Path(tmp) / "demo.mcap"
        execute_inproc(s, path)
        return {"scenario": s.name, "duration": s.duration, **bench(path)}


def format_table(result: dict[str, Any]) -> str:
    rows = [
        ("recording", f"{result['scenario']}, {result['sim_s']:.1f} simulated s, {result['messages']} messages"),
        ("replay --max: real-time factor", f"{result['replay_rtf']:.0f}   target >= {TARGET_RTF:.0f}"),
        ("  from its first put", f"{result['replay_play_rtf']:.0f}"),
        ("bare Zenoh publisher: real-time factor", f"{result['bare_rtf']:.0f}"),
        ("replay wall time / bare wall time", f"{1 / result['ratio']:.2f}" if result["ratio"] else "-"),
        ("messages received", str(result["received"])),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
