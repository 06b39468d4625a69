"""An agent drops what the protocol makes impossible: another sender's radio on a key, a second,
different reading for one tick. Counted with the malformed messages; the first reading stands."""

from __future__ import annotations

from bus import codec, keys, lockstep
from bus.messages import PositionRequest, Radio, Sense

RUN = "trust"


class Transport:
    run = RUN
    process = "me"

    def __init__(self) -> None:
        self.malformed = 0

    def key(self, kind, name=None):
        return keys.key(RUN, kind, name)

    def decode(self, payload, message_type, key="?"):
        return codec.decode(payload, message_type)

    def fetch_radio(self, wanted):
        return []


def core() -> lockstep.AgentCore:
    return lockstep.AgentCore(Transport(), "me", behaviour=None, run_seed=1, sensed=True, kind="robot")


def radio(src: str, dst: str = "*", seq: int = 0) -> bytes:
    return codec.encode(Radio(sim_ns=0, src=src, seq=seq, tick=0, dst=dst, body=PositionRequest(wanted=["me"])))


def test_a_transmission_on_another_senders_key_is_rejected():
    c = core()
    c.take(keys.radio(RUN, "b1"), radio("b2"))  # b1's key, b2's message: an echo or a forgery
    c.take(keys.radio(RUN, "b1", "me"), radio("b1", dst="r9"))  # addressed elsewhere
    c.take(keys.radio(RUN, "b1"), radio("bad id!"))
    assert c.transport.malformed == 3 and c.inbox.missing([("b2", 0), ("b1", 0)]) == 2
    c.take(keys.radio(RUN, "b1", "me"), radio("b1", dst="me"))
    assert c.inbox.missing([("b1", 0)]) == 0 and c.transport.malformed == 3


def test_the_first_reading_of_a_tick_stands_and_a_different_second_is_rejected():
    c = core()
    key = keys.key(RUN, keys.SENSE, "me")
    first = Sense(sim_ns=0, tick=2, agent="me", pose=(0.0, 0.0, 0.0))
    c.take(key, codec.encode(first))
    c.take(key, codec.encode(first))  # the world's verbatim resend
    assert c.transport.malformed == 0
    c.take(key, codec.encode(Sense(sim_ns=0, tick=2, agent="me", pose=(5.0, 5.0, 0.0))))
    assert c.transport.malformed == 1 and c.senses[2] == first
    c.take(key, codec.encode(Sense(sim_ns=0, tick=3, agent="r2")))  # another agent's reading
    assert c.transport.malformed == 2 and 3 not in c.senses
