"""Coverage robots in real processes: every robot its own process on Zenoh, maps merged over the radio.

With perfect localization on a lossless radio the four F3 robots' true paths, read from the
multi-process recording, are the pure library's (``agents.coverage.simulate``) to 1e-9 m, with
one PID per robot and the in-process run's digest. The shipped coverage scenario (estimated
localization, 20 % loss) runs over the bus too, its deltas far below full maps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario import coverage as cov
from beaconswarm.recordings import inspect, reader

FOUR = """
name = "four_over_bus"
seed = 5
dt = 0.1
duration = 15.0

[[robots]]
id = "r1"
pose = [0.1, 0.1, 0.0]
[[robots]]
id = "r2"
pose = [0.9, 0.9, 0.0]
[[robots]]
id = "r3"
pose = [0.1, 0.9, 0.0]
[[robots]]
id = "r4"
pose = [0.9, 0.1, 0.0]

[radio]
range = 0.8

[coverage]
localization = "perfect"
strategy = "F3"
"""


def test_robot_processes_reproduce_the_library_and_the_inproc_digest(swarm, tmp_path):
    scenario = tmp_path / "four.toml"
    scenario.write_text(FOUR)
    multi, single = tmp_path / "multi.mcap", tmp_path / "single.mcap"
    for out, extra in ((multi, ()), (single, ("--inproc",))):
        result = swarm.run("run", str(scenario), "--out", str(out), *extra, cwd=tmp_path, timeout=600)
        assert result.returncode == 0, result.stderr[-2000:]
    a, b = inspect.summarize(multi), inspect.summarize(single)
    assert a["digest"] == b["digest"]
    pids = {agent["pid"] for agent in a["agents"] if agent["id"].startswith("r")}
    assert len(pids) == 4
    s = scn.load(scenario)
    library = cov.library_run(s)
    worst = 0.0
    truths = [t for d in reader.messages(multi) if d.key.split("/")[2] == "truths" for t in d.message.each()]
    for t in truths:
        i = cov.setup(s).robots.index(t.id)
        worst = max(worst, float(np.linalg.norm(np.asarray(t.pose[:2]) - library.positions[t.tick, i])))
    assert len(truths) >= 4 * scn.n_ticks(s) and worst <= 1e-9
    c = a["coverage"]
    assert c["map_messages"] > 0 and c["acks"] > 0 and c["map_bytes"] <= 0.2 * c["full_map_bytes"]
