"""The beacon's per-tick logic: it answers the requests that name it with its noisy belief."""

import numpy as np

from beaconswarm.agents.behaviours.position_server import BeaconBehaviour
from beaconswarm.bus.messages import PositionReply, PositionRequest, Radio
from beaconswarm.agents import scenario as scn


def request(src, wanted, seq=0):
    return Radio(sim_ns=0, src=src, seq=seq, tick=0, dst="*", body=PositionRequest(wanted=wanted))


def test_answers_each_asker_once_only_when_named():
    beacon = BeaconBehaviour(scn.Beacon(id="b1", position=(0.3, 0.4), variance=0.0), run_seed=0)
    result = beacon.step(3, 0, None, [request("r1", ["b1", "b2"]), request("r2", ["b2"]), request("r1", ["b1"], 1)])
    assert result.transmit == [("r1", PositionReply(position=(0.3, 0.4), variance=0.0))]
    assert result.actuation is None and result.state is None  # its belief is published at tick 0 only
    state = beacon.step(0, 0, None, []).state
    assert state.kind == "beacon" and state.pose == [0.3, 0.4] and state.covariance == [[0.0, 0.0], [0.0, 0.0]]


def test_belief_is_the_position_plus_seeded_noise_of_the_stated_variance():
    b = scn.Beacon(id="b1", position=(0.3, 0.4), variance=0.01)
    assert BeaconBehaviour(b, 5).belief == BeaconBehaviour(b, 5).belief
    beliefs = np.array([BeaconBehaviour(b, seed).belief for seed in range(3000)])
    np.testing.assert_allclose(beliefs.mean(axis=0), [0.3, 0.4], atol=4 * 0.1 / np.sqrt(3000))
    np.testing.assert_allclose(beliefs.var(axis=0), [0.01, 0.01], rtol=0.1)
    other = scn.Beacon(id="b2", position=(0.3, 0.4), variance=0.01)
    assert BeaconBehaviour(other, 5).belief != BeaconBehaviour(b, 5).belief
