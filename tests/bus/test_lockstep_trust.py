"""An agent drops what the protocol makes impossible: another sender's radio on a key, a second,
different reading for one tick. Counted with the malformed messages; the first reading stands."""

from __future__ import annotations

from beaconswarm.bus import codec, keys, lockstep
from beaconswarm.bus.messages import PositionRequest, Radio, Sense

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


class Counting(Transport):
    """The transport above, keeping what the agent publishes and counting it as a bus does."""

    def __init__(self) -> None:
        super().__init__()
        self.sent: list[tuple[str, bytes]] = []

    def publish(self, kind, name, message):
        self.sent.append((self.key(kind, name), codec.encode(message)))

    def publish_key(self, full, message):
        self.sent.append((full, codec.encode(message)))

    def published(self):
        counts: dict[str, int] = {}
        for key, _ in self.sent:
            counts[key] = counts.get(key, 0) + 1
        return counts


class Still:
    def step(self, tick, sim_ns, sense, received):
        return lockstep.StepResult(actuation=(0.1, 0.2))


def test_a_reading_that_comes_again_after_the_answer_is_answered_again_verbatim():
    # The world resends a reading when the Done for it did not arrive (lost on a dropped link):
    # the agent publishes the very same Done again, and its Stats count that Done once.
    c = lockstep.AgentCore(Counting(), "me", behaviour=Still(), run_seed=1, sensed=True, kind="robot")
    key, done = keys.key(RUN, keys.SENSE, "me"), keys.key(RUN, keys.DONE, "me")
    reading = codec.encode(Sense(sim_ns=0, tick=0, agent="me"))
    c.take(key, reading)
    assert c.poll() and [k for k, _ in c.transport.sent] == [done]
    c.take(key, reading)  # the resend
    c.take(key, reading)  # and another
    assert c.poll() is False  # nothing played again
    sent = c.transport.sent
    assert [k for k, _ in sent] == [done] * 3 and sent[1][1] == sent[2][1] == sent[0][1]
    assert c.stats().published[done] == 1 and c.answered_again == 2
    # The next tick's reading is played as usual; a resend of the older one is not answered.
    c.take(key, codec.encode(Sense(sim_ns=100_000_000, tick=1, agent="me")))
    assert c.poll() and len(c.transport.sent) == 4
    c.take(key, reading)
    assert len(c.transport.sent) == 4 and c.stats().published[done] == 2
