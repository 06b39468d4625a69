"""The world trusts no message the protocol makes impossible: dropped, counted, recorded as rejected.

Without the router's ACL (in one process, or on a router that is not the run's) anyone could
publish on ``done/<agent>``; these are the messages that then stalled or steered a run.
"""

from __future__ import annotations

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.world.clock import Clock
from beaconswarm.bus import keys
from beaconswarm.bus.codec import encode
from beaconswarm.bus.messages import Control, Done, Hello
from beaconswarm.launcher.scenarios import demo


def rejected(t) -> list[Control]:
    return [m for kind, verb, m in t.published if kind == keys.CONTROL and verb == "rejected"]


def started(t) -> tuple[Clock, object, list[str]]:
    s = scn.with_behaviours(demo())
    c = Clock(s, t)
    c.start()
    agents = scn.agent_ids(s)
    for agent in agents:
        c.take(keys.key(t.run, keys.HELLO, agent), encode(Hello(sim_ns=0, id=agent, kind="robot", pid=1)))
    c.poll()  # tick 0 is out: every agent is expected
    assert c.tick == 0 and c.outstanding == set(agents)
    return c, t, agents


def done(c: Clock, t, on: str, message: Done) -> None:
    c.take(keys.key(t.run, keys.DONE, on), encode(message))


def test_a_done_on_another_agents_key_or_for_a_tick_not_played_is_rejected(transport):
    c, t, _ = started(transport)
    done(c, t, "r1", Done(sim_ns=0, tick=0, agent="r2", actuation=(9.0, 9.0)))
    done(c, t, "r1", Done(sim_ns=0, tick=7, agent="r1", actuation=(9.0, 9.0)))
    done(c, t, "ghost", Done(sim_ns=0, tick=0, agent="ghost"))
    assert c.rejected == 3 and len(rejected(t)) == 3 and t.malformed == 3
    assert "r1" in c.outstanding and "r1" not in c.done  # nothing of it was taken
    assert {m.process for m in rejected(t)} == {"r1", "ghost"}


def test_a_done_listing_transmissions_never_made_cannot_stall_the_receivers(transport):
    c, t, _ = started(transport)
    done(c, t, "b1", Done(sim_ns=0, tick=0, agent="b1", sent=[(10_000, "*")]))  # seq 0 is next
    done(c, t, "b1", Done(sim_ns=0, tick=0, agent="b1", sent=[(0, "*"), (2, "r1")]))  # a gap
    assert c.rejected == 2 and "b1" in c.outstanding
    done(c, t, "b1", Done(sim_ns=0, tick=0, agent="b1", sent=[(0, "*"), (1, "r1")]))  # the real one
    assert "b1" not in c.outstanding and c.rejected == 2
    assert c.seq_of["b1"] == 1


def test_a_second_different_done_is_rejected_and_a_verbatim_repeat_is_not(transport):
    c, t, _ = started(transport)
    real = Done(sim_ns=0, tick=0, agent="r1", actuation=(1.0, 1.0))
    done(c, t, "r1", real)
    done(c, t, "r1", real)  # a repeat: nothing new, nothing wrong
    assert c.rejected == 0
    done(c, t, "r1", Done(sim_ns=0, tick=0, agent="r1", actuation=(9.0, -9.0)))
    assert c.rejected == 1 and c.done["r1"] == real


def test_a_hello_that_is_not_the_agents_own_does_not_count(transport):
    s = scn.with_behaviours(demo())
    t = transport
    c = Clock(s, t)
    c.start()
    c.take(keys.key(t.run, keys.HELLO, "r1"), b"garbage")
    c.take(keys.key(t.run, keys.HELLO, "r1"), encode(Hello(sim_ns=0, id="r2", kind="robot", pid=1)))
    assert "r1" not in c.hello and c.rejected == 1 and t.malformed == 2  # undecodable, and another's
    c.take(keys.key(t.run, keys.HELLO, "r1"), encode(Hello(sim_ns=0, id="r1", kind="robot", pid=1)))
    assert "r1" in c.hello
