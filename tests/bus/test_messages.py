"""Message types: one Struct per key kind, each with sim_ns, JSON round trip, typed decoding."""

import json

import msgspec
import pytest

from beaconswarm.bus import codec, keys, messages
from beaconswarm.bus.channel import Link


def samples():
    return {
        keys.HELLO: messages.Hello(sim_ns=0, id="r1", kind="robot", pid=123),
        keys.CLOCK: messages.Tick(sim_ns=100, tick=1, expected=["b1", "r1"], rows=["b1"], final=False),
        keys.SENSE: messages.Sense(
            sim_ns=100, tick=1, agent="r1", odometry=(0.8, 0.0), bearings=[messages.Bearing("b1", 0.5)]
        ),
        keys.LINKS: messages.Links(
            sim_ns=100, tick=1, agent="r1", messages=[("b1", 0)], links={"b1": Link(in_range=True, loss=0.1)}
        ),
        keys.TRUTH: messages.Truth(sim_ns=100, tick=1, id="r1", pose=(0.1, 0.2, 0.3)),
        keys.TRUTHS: messages.Truths(sim_ns=100, tick=1, poses={"b1": (1.0, 2.0, 0.0), "r1": (0.1, 0.2, 0.3)}),
        keys.DONE: messages.Done(
            sim_ns=100, tick=1, agent="r1", actuation=(1.0, 2.0), sent=[(3, "b1")], wake=6,
            spawn=[messages.Spawn(id="r1.1", kind="beacon", spec={"variance": 0.01}, here=True)],
            state=messages.State(sim_ns=100, tick=1, id="r1", kind="robot", pose=[0.1, 0.2, 0.3],
                                 covariance=[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]], updated=True),
        ),
        keys.STATE: messages.State(
            sim_ns=100, tick=1, id="r1", kind="robot", pose=[0.1, 0.2, 0.3], covariance=[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
        ),
        keys.RADIO: messages.Radio(
            sim_ns=100, src="r1", seq=3, tick=1, dst="*", body=messages.PositionRequest(wanted=["b1", "b2"])
        ),
        keys.CHANNEL: messages.ChannelReport(
            sim_ns=100, tick=1, receiver="b1", delivered=[("r1", 3, 1, 1)], dropped=[("r2", 0, "loss")]
        ),
        keys.STATS: messages.Stats(sim_ns=100, process="r1", published={"swarm/x/done/r1": 2}, malformed=1),
        keys.CONTROL: messages.Control(sim_ns=100, verb="stop"),
        keys.JOIN: messages.Join(
            sim_ns=200, tick=2, id="r1.1", kind="beacon", behaviour="position_server", parent="r1",
            spec={"id": "r1.1", "position": [0.5, 0.5]}, pose=(0.5, 0.5, 0.0),
        ),
        keys.LEAVE: messages.Leave(sim_ns=300, tick=3, id="r1"),
        keys.EVENT: messages.Event(sim_ns=300, tick=3, agent="b1", kind="placed", data={"position": [0.25, 0.5], "beacon": "b1.1"}),
        keys.REPLAY: messages.ReplayClock(sim_ns=300),
    }


def _comparable(message):
    """A decoded Radio holds its body raw until the receiver decodes it (bus.messages.decode_body)."""
    if isinstance(message, messages.Radio) and isinstance(message.body, msgspec.Raw):
        return msgspec.structs.replace(message, body=messages.decode_body(message.body))
    return message


def test_every_kind_has_a_struct_with_sim_ns():
    assert set(messages.kinds()) == set(samples())
    for kind in messages.kinds():
        struct = messages.message_type(kind)
        assert "sim_ns" in struct.__struct_fields__, kind


@pytest.mark.parametrize("kind", sorted(samples()))
def test_round_trip_and_schema(kind):
    message = samples()[kind]
    struct = messages.message_type(kind)
    assert isinstance(message, struct)
    assert _comparable(codec.decode(codec.encode(message), struct)) == message
    schema = json.loads(codec.json_schema(struct))
    assert schema["type"] == "object"
    assert "sim_ns" in schema["properties"]


def test_radio_bodies_are_tagged_unions():
    reply = messages.Radio(sim_ns=0, src="b1", seq=0, tick=0, dst="r1", body=messages.PositionReply((0.5, 0.6), 1e-4))
    payload = json.loads(codec.encode(reply))
    assert payload["body"]["type"] == "position_reply"
    assert messages.decode_body(codec.decode(codec.encode(reply), messages.Radio).body) == messages.PositionReply((0.5, 0.6), 1e-4)


def test_radio_bodies_are_open_but_tags_unique():
    class Ping(msgspec.Struct, frozen=True, tag="test_ping"):
        n: int

    class Impostor(msgspec.Struct, frozen=True, tag="position_reply"):
        x: int

    raw = msgspec.Raw(b'{"type": "test_ping", "n": 4}')
    with pytest.raises(msgspec.ValidationError):
        messages.decode_body(raw)  # not registered yet: undecodable, like any unknown body
    messages.register_body(Ping)
    assert messages.decode_body(raw) == Ping(4)
    with pytest.raises(ValueError, match="position_reply"):
        messages.register_body(Impostor)
    assert messages.decode_body(b'{"type": "position_reply", "position": [1, 2], "variance": 0.5}') == messages.PositionReply((1.0, 2.0), 0.5)


@pytest.mark.parametrize(
    "payload",
    [b"not json", b'{"sim_ns": "late", "tick": 1, "expected": []}', b'{"tick": 1}', b"[]"],
)
def test_malformed_payloads_raise_decode_errors(payload):
    with pytest.raises((codec.DecodeError, msgspec.ValidationError)):
        codec.decode(payload, messages.Tick)


def test_volatile_fields_are_named_as_the_codec_says():
    volatile = {f for k in messages.kinds() for f in messages.message_type(k).__struct_fields__} & codec.VOLATILE_FIELDS
    assert volatile == {"pid"}


def test_unknown_kind_is_refused_by_name():
    with pytest.raises(ValueError, match="alive"):
        messages.message_type(keys.ALIVE)



def test_truths_are_each_agents_truth_in_order():
    batch = messages.Truths(sim_ns=100, tick=1, poses={"b1": (1.0, 2.0, 0.0), "r1": (0.1, 0.2, 0.3)})
    assert batch.each() == [messages.Truth(sim_ns=100, tick=1, id="b1", pose=(1.0, 2.0, 0.0)),
                            messages.Truth(sim_ns=100, tick=1, id="r1", pose=(0.1, 0.2, 0.3))]
    assert messages.Truths(sim_ns=0, tick=0, poses={}).each() == []


def test_the_state_is_carried_by_itself_or_in_a_done():
    state = messages.State(sim_ns=100, tick=1, id="b1", kind="beacon", pose=[1.0, 2.0], covariance=[[1.0, 0.0], [0.0, 1.0]])
    assert messages.carried_state(state) is state
    assert messages.carried_state(messages.Done(sim_ns=100, tick=1, agent="b1", state=state)) is state
    assert messages.carried_state(messages.Done(sim_ns=100, tick=1, agent="b1")) is None
    assert messages.carried_state(messages.Truths(sim_ns=100, tick=1, poses={})) is None
