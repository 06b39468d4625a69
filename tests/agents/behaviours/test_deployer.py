"""The ``deployer`` robot: its own logic, then whole in-process runs against a ``job_poster``.

The runs: three ``position_server`` landmarks, a ``job_poster`` beacon (tests/plugins) that
auctions one job at JOB, and two deployers, r1 farther from the job than r2. What is checked
comes from the recording only: the events, the radio, ``join/`` and ``truths``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.behaviours.deployer import Deployer, DeployerBehaviour
from beaconswarm.agents.behaviours.path_follower import LOCALIZATION_EVENTS
from beaconswarm.agents.deployment.auction import Bid
from beaconswarm.agents.deployment.messages import Announce
from beaconswarm.bus.messages import Radio
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import reader
from beaconswarm.recordings.digest import digest

PLUGINS = Path(__file__).parents[2] / "plugins"
JOB = (0.7, 0.6)
TOLERANCE = Deployer().tolerance

SCENARIO = """
name = "carried"
seed = {seed}
dt = 0.1
duration = 8.0
plugins = ["job_poster"]

[[beacons]]
id = "b1"
position = [0.2, 0.2]
variance = 0.0001
behaviour = {{kind = "position_server"}}

[[beacons]]
id = "b2"
position = [0.8, 0.2]
variance = 0.0001
behaviour = {{kind = "position_server"}}

[[beacons]]
id = "b3"
position = [0.5, 0.85]
variance = 0.0001
behaviour = {{kind = "position_server"}}

[[beacons]]
id = "poster"
position = [0.15, 0.7]
variance = 0.0001
behaviour = {{kind = "job_poster", key = "j1", position = [{jx}, {jy}]}}

[[robots]]
id = "r1"
pose = [0.3, 0.3, 0.0]

[[robots]]
id = "r2"
pose = [0.85, 0.85, 3.14]

[deployment]
placement = "carried"
deployers = [{{id = "r1", capacity = {c1}}}, {{id = "r2", capacity = {c2}}}]

[radio.loss]
{loss}
"""


def run(tmp_path: Path, *, c1: int = 2, c2: int = 2, loss: str = 'model = "none"', seed: int = 3, name: str = "carried"):
    """Run the scenario in process: ``(records, path)``, records ``(kind/agent key, message)``."""
    text = SCENARIO.format(seed=seed, jx=JOB[0], jy=JOB[1], c1=c1, c2=c2, loss=loss)
    s = scn.loads(text, search=str(PLUGINS))
    result = execute_inproc(s, tmp_path / f"{name}.mcap")
    assert result.stopped == "completed"
    path = Path(result.path)
    return [(d.key.split("/", 2)[2], d.message) for d in reader.messages(path)], path


def job_events(records):
    """The events of the auction and the placement (a robot's localization records its own too)."""
    return [m for m in events(records) if m.kind not in LOCALIZATION_EVENTS]


def events(records, kind=None):
    return [m for k, m in records if k.startswith("event/") and (kind is None or m.kind == kind)]


def check_one_placement(records, winner: str) -> dict[str, float]:
    """Exactly one beacon joined, dropped by ``winner`` where it really was: the errors (m)."""
    (join,) = [m for k, m in records if k.startswith("join/")]
    (drop,) = events(records, "dropped_beacon")
    assert (join.parent, join.kind, join.id) == (winner, "beacon", f"{winner}.1")
    assert drop.agent == winner and drop.data["beacon"] == join.id and join.tick == drop.tick + 1
    truth = {(t.id, t.tick): t.pose for k, m in records if k == "truths" for t in m.each()}
    # The beacon stands at the robot's TRUE pose (it stopped at the drop), and says so in its truth.
    assert join.pose[:2] == truth[(winner, join.tick)][:2] == truth[(winner, drop.tick)][:2]
    assert truth[(join.id, join.tick)][:2] == join.pose[:2]
    (delivered,) = events(records, "delivered")
    assert delivered.agent == "poster" and delivered.data["robot"] == winner and delivered.data["beacon"] == join.id
    true_xy = np.array(join.pose[:2])
    estimate = np.array(drop.data["estimate"])
    placement = float(np.linalg.norm(true_xy - np.array(JOB)))
    localization = float(np.linalg.norm(true_xy - estimate))
    # It dropped once its estimate was within the tolerance, so the placement error is bounded
    # by the tolerance plus its localization error at the drop (triangle inequality).
    assert drop.data["distance"] <= TOLERANCE
    assert placement <= TOLERANCE + localization + 1e-12
    assert placement < 0.1
    return {"placement": placement, "localization": localization}


def test_the_nearer_robot_wins_drives_there_and_drops_the_beacon_where_it_is(tmp_path):
    records, _ = run(tmp_path)
    (awarded,) = events(records, "awarded")
    assert awarded.data["robot"] == "r2"  # 0.29 m from the job, r1 0.5 m
    bids = {m.agent: m.data["cost"] for m in events(records, "bid") if m.tick < awarded.tick}  # the last ones
    assert set(bids) == {"r1", "r2"} and bids["r2"] < bids["r1"]
    errors = check_one_placement(records, "r2")
    assert not [m for m in job_events(records) if m.agent == "r1" and m.kind != "bid"]  # never held a job
    print(f"placement error {errors['placement']:.4f} m, localization error at the drop {errors['localization']:.4f} m")


def test_a_robot_with_capacity_zero_never_bids(tmp_path):
    records, _ = run(tmp_path, c2=0)
    assert not [m for m in job_events(records) if m.agent == "r2"]
    sent = [m for k, m in records if k.startswith("radio/r2/")]
    assert sent and not [m for m in sent if isinstance(m.body, Bid)]  # it talks (position requests), never bids
    errors = check_one_placement(records, "r1")
    print(f"placement error {errors['placement']:.4f} m, localization error at the drop {errors['localization']:.4f} m")


@pytest.mark.parametrize("seed", [3, 4])
def test_with_30_percent_loss_the_job_is_still_delivered_exactly_once(tmp_path, seed):
    loss = 'model = "bernoulli"\np = 0.3'
    records, path = run(tmp_path, loss=loss, seed=seed)
    _, again = run(tmp_path, loss=loss, seed=seed, name="again")
    assert digest(again) == digest(path)  # the whole auction is a function of the seed
    channel = [m for k, m in records if k.startswith("channel/")]
    assert sum(len(m.dropped) for m in channel) > 0  # the loss did bite
    (awarded, *_) = events(records, "awarded")
    errors = check_one_placement(records, awarded.data["robot"])
    print(f"seed {seed}: placement error {errors['placement']:.4f} m, localization error {errors['localization']:.4f} m")


# --------------------------------------------------------------------------- its own logic


def robot_behaviour():
    s = scn.loads(SCENARIO.format(seed=0, jx=JOB[0], jy=JOB[1], c1=2, c2=2, loss='model = "none"'), search=str(PLUGINS))
    return DeployerBehaviour(s.robots[0], s)


def test_it_learns_beacons_from_the_designers_announcements():
    robot = robot_behaviour()
    announce = Announce(position=(0.4, 0.6), covariance=(1e-4, 0.0, 0.0, 3e-4), hops=1)
    unplaced = Announce(position=None, covariance=None, hops=1)
    robot.step(0, 0, None, [Radio(sim_ns=0, src="d1", seq=0, tick=0, dst="*", body=announce),
                            Radio(sim_ns=0, src="d2", seq=0, tick=0, dst="*", body=unplaced)])
    assert list(robot.known) == ["d1"] and robot.known["d1"][0] == (0.4, 0.6)
    assert robot.known["d1"][1] == pytest.approx(2e-4)  # the mean variance (xx + yy) / 2


def test_a_failing_fix_is_skipped_and_counted(monkeypatch):
    from beaconswarm.agents.behaviours import deployer, path_follower
    from beaconswarm.bus.messages import Bearing, Sense

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("singular")

    monkeypatch.setattr(path_follower.loc, "localize", broken)  # the localization deployers share
    monkeypatch.setattr(path_follower, "checked_fix", broken)  # (through its integrity check)
    robot = robot_behaviour()
    robot.known = {b: ((0.1 * i, 0.2), 1e-4) for i, b in enumerate(("b1", "b2", "b3"), start=1)}
    robot.ekf.P = np.eye(3)  # far above the trigger: a fix is due
    sense = Sense(sim_ns=0, tick=1, agent="r1", odometry=(0.0, 0.0), bearings=[Bearing(b, 0.5) for b in ("b1", "b2", "b3")])
    result = robot.step(1, 0, sense, [])
    assert robot.failed_fixes == 1 and result.state is not None and not result.state.updated
    assert [k for k, _ in result.events] == ["localization_failed"] and result.actuation == (0.0, 0.0)
