"""``swarm export --foxglove``: a real recording exported, read back by the mcap package with
CRC validation, every visual message checked against its vendored Foxglove schema, the copy
complete, times on the documented epoch; a synthetic recording for the log and the links."""

import argparse
import hashlib
import json
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

import beaconswarm.agents.scenario as scn
from beaconswarm.bus import codec, keys, messages
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.commands import export as export_command
from beaconswarm.launcher.errors import UsageError
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import foxglove, reader
from beaconswarm.recordings.digest import digest
from beaconswarm.recordings.writer import RecordingWriter

jsonschema = pytest.importorskip("jsonschema")

S = 100_000_000  # one tick of 0.1 s in ns


def read_all(path: Path) -> tuple[list, object]:
    """Every ``(schema, channel, message)`` of ``path`` read by the mcap package, CRCs checked,
    and its summary."""
    with open(path, "rb") as f:
        mcap = make_reader(f, validate_crcs=True)
        items = list(mcap.iter_messages(log_time_order=False))
        summary = mcap.get_summary()
    return items, summary


def validators() -> dict[str, object]:
    out = {}
    for name in foxglove.SCHEMAS:
        schema = json.loads(foxglove.schema_text(name))
        jsonschema.Draft7Validator.check_schema(schema)
        out[name] = jsonschema.Draft7Validator(schema)
    return out


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("foxglove")
    src, dst = tmp / "demo.mcap", tmp / "demo.foxglove.mcap"
    execute_inproc(scn.with_overrides(scenarios.demo(), duration=2.0), src)
    before = hashlib.sha256(src.read_bytes()).hexdigest(), digest(src)
    result = foxglove.export(src, dst)
    return src, dst, result, before


def test_the_export_passes_the_mcap_readers_validation(demo):
    src, dst, result, _ = demo
    items, summary = read_all(dst)
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(items) == result["copied"] + sum(result["topics"].values())
    by_channel = Counter(channel.id for _, channel, _ in items)
    assert dict(summary.statistics.channel_message_counts) == dict(by_channel)
    assert {schema.encoding for schema, _, _ in items if schema} == {"jsonschema"}
    assert {channel.message_encoding for _, channel, _ in items} == {"json"}
    assert reader.attachments(dst) == reader.attachments(src)
    assert reader.metadata(dst) == reader.metadata(src)


def test_every_visual_message_validates_against_its_foxglove_schema(demo):
    _, dst, result, _ = demo
    checks = validators()
    seen = Counter()
    for schema, channel, message in read_all(dst)[0]:
        if not schema.name.startswith("foxglove."):
            continue
        assert schema.data == foxglove.schema_text(schema.name)
        payload = json.loads(message.data)
        errors = list(checks[schema.name].iter_errors(payload))
        assert not errors, (channel.topic, message.log_time, [e.message for e in errors[:3]])
        seen[channel.topic] += 1
    assert dict(seen) == result["topics"]
    assert {"/scene", "/tf", "/log", "/poses/r1", "/poses/r2", "/truth/r1", "/truth/r2"} <= set(seen)


def test_one_scene_per_tick_and_every_original_message_copied(demo):
    src, dst, result, _ = demo
    original = list(reader.records(src))
    ticks = [r for r in original if keys.split(r.key)[1] == keys.CLOCK]
    items = read_all(dst)[0]
    scenes = [m for _, c, m in items if c.topic == foxglove.SCENE]
    assert len(scenes) == len(ticks) == result["scenes"] == 21
    assert [m.log_time for m in scenes] == [foxglove.EPOCH_NS + t.sim_ns for t in ticks]
    copied = Counter((c.topic, bytes(m.data)) for _, c, m in items if not c.topic.startswith("/"))
    assert copied == Counter((r.key, r.data) for r in original)
    assert result["copied"] == len(original)


def test_log_time_is_the_epoch_plus_simulated_time(demo):
    src, dst, _, _ = demo
    items = read_all(dst)[0]
    assert all(m.publish_time == m.log_time for _, _, m in items)
    expected = Counter((r.key, foxglove.EPOCH_NS + r.sim_ns) for r in reader.records(src))
    assert Counter((c.topic, m.log_time) for _, c, m in items if not c.topic.startswith("/")) == expected
    for schema, channel, message in items:
        if not channel.topic.startswith("/"):
            continue
        payload = json.loads(message.data)
        stamps = [e["timestamp"] for e in payload["entities"]] if channel.topic == foxglove.SCENE else [payload["timestamp"]]
        for stamp in stamps:
            assert stamp["sec"] * 10**9 + stamp["nsec"] == message.log_time
        assert (message.log_time - foxglove.EPOCH_NS) % S == 0
    assert foxglove.EPOCH_NS == 1_700_000_000 * 10**9


def test_the_recording_is_untouched_and_the_export_is_deterministic(demo, tmp_path):
    src, dst, _, (sha, content) = demo
    assert hashlib.sha256(src.read_bytes()).hexdigest() == sha
    assert digest(src) == content
    again = tmp_path / "again.mcap"
    foxglove.export(src, again)
    assert again.read_bytes() == dst.read_bytes()


def test_the_scene_shows_agents_estimates_and_links(demo):
    _, dst, _, _ = demo
    scenes = [json.loads(m.data) for _, c, m in read_all(dst)[0] if c.topic == foxglove.SCENE]
    ids = {e["id"] for scene in scenes for e in scene["entities"]}
    assert {f"truth/{a}" for a in ("b1", "b2", "b3", "b4", "r1", "r2")} <= ids
    assert {"estimate/r1", "estimate/r2", "links"} <= ids
    last = {e["id"]: e for e in scenes[-1]["entities"]}
    assert last["truth/b1"]["cubes"] and last["truth/r1"]["arrows"] and last["estimate/r1"]["arrows"]
    assert last["estimate/r1"]["lines"][0]["type"] == 1  # the 2-sigma ellipse, a closed loop
    assert any(line["points"] for scene in scenes for e in scene["entities"] if e["id"] == "links" for line in e["lines"])


def test_ellipse_of_a_known_covariance():
    points = foxglove.ellipse(1.0, 2.0, [[4.0, 0.0], [0.0, 1.0]])
    xs, ys = [p["x"] for p in points], [p["y"] for p in points]
    assert max(xs) == pytest.approx(5.0) and min(xs) == pytest.approx(-3.0)  # 2 sigma = 4 along x
    assert max(ys) == pytest.approx(4.0, abs=1e-3) and min(ys) == pytest.approx(0.0, abs=1e-3)
    assert foxglove.ellipse(0, 0, [[float("nan"), 0], [0, 1]]) is None
    assert foxglove.ellipse(0, 0, [[1.0, 2.0], [2.0, 1.0]]) is None  # not positive semi-definite


def synthetic(path: Path) -> None:
    """Two ticks: a join, a dropped and a delivered link, a crash, a leave."""
    run = "syn-s1"
    k = lambda kind, name=None: keys.key(run, kind, name)  # noqa: E731
    rows = [
        (k(keys.HELLO, "b1"), 0, messages.Hello(sim_ns=0, id="b1", kind="beacon", pid=1)),
        (k(keys.HELLO, "r1"), 0, messages.Hello(sim_ns=0, id="r1", kind="robot", pid=2)),
        (k(keys.CLOCK), 0, messages.Tick(sim_ns=0, tick=0, expected=["b1", "r1"])),
        (k(keys.TRUTH, "b1"), 0, messages.Truth(sim_ns=0, tick=0, id="b1", pose=(1.0, 1.0, 0.0))),
        (k(keys.TRUTH, "r1"), 0, messages.Truth(sim_ns=0, tick=0, id="r1", pose=(0.0, 0.0, 0.5))),
        (k(keys.JOIN, "b1.1"), S, messages.Join(sim_ns=S, tick=1, id="b1.1", kind="beacon", behaviour="static",
                                                 parent="r1", spec={}, pose=(0.5, 0.0, 0.0))),
        (k(keys.CLOCK), S, messages.Tick(sim_ns=S, tick=1, expected=["b1", "r1"])),
        (k(keys.TRUTH, "r1"), S, messages.Truth(sim_ns=S, tick=1, id="r1", pose=(0.1, 0.0, 0.5))),
        (k(keys.CHANNEL, "r1"), S, messages.ChannelReport(sim_ns=S, tick=1, receiver="r1",
                                                           delivered=[("b1", 0, 1, 1)], dropped=[("b1.1", 0, "loss")])),
        (k(keys.STATE, "r1"), S, messages.State(sim_ns=S, tick=1, id="r1", kind="robot", pose=[0.1, 0.0, 0.5],
                                                 covariance=[[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.1]])),
        (k(keys.CONTROL, "crashed"), S, messages.Control(sim_ns=S, verb="crashed", process="b1", detail="token vanished")),
        (k(keys.LEAVE, "b1.1"), S, messages.Leave(sim_ns=S, tick=1, id="b1.1")),
    ]
    with RecordingWriter(path) as writer:
        for key, sim_ns, message in rows:
            writer.add(key, sim_ns, 1000 + sim_ns, codec.encode(message))


def test_log_and_links_of_a_synthetic_recording(tmp_path):
    src, dst = tmp_path / "syn.mcap", tmp_path / "out.mcap"
    synthetic(src)
    result = foxglove.export(src, dst)
    assert result["scenes"] == 2 and result["copied"] == 12
    checks = validators()
    logs, scenes = [], []
    for schema, channel, message in read_all(dst)[0]:
        if schema.name.startswith("foxglove."):
            payload = json.loads(message.data)
            assert not list(checks[schema.name].iter_errors(payload))
            (logs if channel.topic == foxglove.LOG else scenes if channel.topic == foxglove.SCENE else []).append(payload)
    assert [(entry["level"], entry["name"]) for entry in logs] == [(2, "r1"), (4, "b1"), (2, "b1.1")]
    assert "crashed b1: token vanished" in logs[1]["message"]
    links = {e["id"]: e for e in scenes[1]["entities"]}["links"]["lines"]
    assert [line["points"] for line in links] == [
        [{"x": 1.0, "y": 1.0, "z": 0.002}, {"x": 0.1, "y": 0.0, "z": 0.002}],   # delivered from b1
        [{"x": 0.5, "y": 0.0, "z": 0.002}, {"x": 0.1, "y": 0.0, "z": 0.002}],   # dropped from b1.1
    ]
    assert links[0]["color"] != links[1]["color"]
    assert [d["id"] for d in scenes[1]["deletions"]] == ["truth/b1.1", "estimate/b1.1"]


# -- the command ----------------------------------------------------------------------------------
def command(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="swarm")
    export_command.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["export", *argv])


def test_the_command_writes_the_export(demo, tmp_path, capsys):
    src = demo[0]
    out = tmp_path / "cli.mcap"
    args = command("--foxglove", str(src), str(out), "--json")
    assert args.func(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["scenes"] == 21 and out.is_file()
    assert read_all(out)[1].statistics.message_count == demo[2]["copied"] + sum(demo[2]["topics"].values())


def test_a_run_with_foxglove_writes_the_copy_beside_an_unchanged_recording(demo, tmp_path, capsys):
    from beaconswarm.launcher import cli

    out, copy = tmp_path / "run.mcap", tmp_path / "run.foxglove.mcap"
    assert cli.main(["demo", "--inproc", "--duration", "2", "--out", str(out), "--foxglove", str(copy)]) == 0
    assert f"foxglove: {copy} (21 scenes" in capsys.readouterr().out
    assert digest(out) == demo[3][1]  # the recording is the one made without --foxglove
    again = foxglove.export(out, tmp_path / "again.mcap")
    assert copy.read_bytes() == (tmp_path / "again.mcap").read_bytes() and again["scenes"] == 21


def test_the_command_refuses_bad_input(demo, tmp_path):
    src = demo[0]
    args = command(str(src), str(tmp_path / "x.mcap"))
    with pytest.raises(UsageError, match="--foxglove"):
        args.func(args)
    args = command("--foxglove", str(src), str(src))
    with pytest.raises(UsageError, match="input"):
        args.func(args)
    text = tmp_path / "notes.txt"
    text.write_text("not a recording at all\n")
    args = command("--foxglove", str(text), str(tmp_path / "y.mcap"))
    with pytest.raises(ValueError, match="not an MCAP file"):
        args.func(args)
    args = command("--foxglove", str(tmp_path / "missing.mcap"), str(tmp_path / "z.mcap"))
    with pytest.raises(UsageError, match="missing.mcap"):
        args.func(args)
    assert not any(p.name.endswith(".partial") or p.suffix == ".mcap" for p in tmp_path.iterdir())


def test_the_layout_is_json_with_a_3d_panel_on_the_scene_and_a_log_panel():
    layout = json.loads((Path(foxglove.__file__).parent / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    assert panels["3D!swarm"]["topics"]["/scene"]["visible"] is True
    assert panels["RosOut!log"]["topicToRender"] == foxglove.LOG
    assert {layout["layout"]["first"], layout["layout"]["second"]} == set(panels)
