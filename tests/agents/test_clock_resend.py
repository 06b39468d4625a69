"""The world's lockstep clock publishes an unanswered tick's rows and readings again, verbatim."""

from __future__ import annotations

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.world import clock as clock_module
from beaconswarm.agents.world.clock import Clock
from beaconswarm.bus import keys
from beaconswarm.bus.codec import encode
from beaconswarm.bus.messages import Hello
from beaconswarm.launcher.scenarios import demo


def test_an_agent_silent_for_resend_s_gets_its_row_and_reading_again(transport):
    s = scn.with_behaviours(demo())
    wall = [0.0]
    t = transport
    c = Clock(s, t, now=lambda: wall[0])
    c.start()
    for agent in scn.agent_ids(s):
        c.take(keys.key(t.run, keys.HELLO, agent), encode(Hello(sim_ns=0, id=agent, kind="robot", pid=1)))
    c.poll()  # tick 0 is out: every agent expected
    first = [(k, n, m) for k, n, m in t.published if k in (keys.SENSE, keys.LINKS)]
    assert first and c.outstanding
    wall[0] = clock_module.RESEND_S / 2
    c.poll()
    assert [(k, n, m) for k, n, m in t.published if k in (keys.SENSE, keys.LINKS)] == first  # not yet
    wall[0] = clock_module.RESEND_S + 0.1
    c.poll()
    again = [(k, n, m) for k, n, m in t.published if k in (keys.SENSE, keys.LINKS)][len(first):]
    assert sorted(again, key=repr) == sorted(first, key=repr)  # the same messages, once more
    assert all(m1 is m2 for (_, _, m1), (_, _, m2) in zip(sorted(again, key=repr), sorted(first, key=repr)))
