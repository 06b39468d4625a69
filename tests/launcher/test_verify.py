"""``swarm verify``: a recording's own scenario, run again, gives it again; an edit or another seed
is reported at its first differing message."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.commands import verify as verify_command
from beaconswarm.launcher.errors import UsageError
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.launcher.verify import verify
from beaconswarm.recordings import reader
from beaconswarm.recordings.writer import RecordingWriter


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("verify") / "demo.mcap"
    execute_inproc(scn.with_overrides(scenarios.demo(), duration=2.0), path)
    return path


def swarm_verify(*argv: str) -> int:
    """``swarm verify ARGV`` through the command's own parser and handler."""
    parser = argparse.ArgumentParser()
    verify_command.register(parser.add_subparsers())
    args = parser.parse_args(["verify", *argv])
    return args.func(args)


def rewrite(src: Path, dst: Path, edit=None, keep_attachments: bool = True) -> None:
    """Copy a recording message by message (``edit(index, key, data)`` may change a payload)."""
    with RecordingWriter(dst) as writer:
        for name, data in reader.metadata(src).items():
            writer.add_metadata(name, data)
        if keep_attachments:
            for name, data in reader.attachments(src).items():
                writer.add_attachment(name, data)
        for i, r in enumerate(reader.records(src)):
            writer.add(r.key, r.sim_ns, r.publish_ns, edit(i, r.key, r.data) if edit else r.data)


def test_a_fresh_recording_verifies_identical(recording, capsys):
    assert swarm_verify(str(recording)) == 0
    assert "identical" in capsys.readouterr().out
    result = verify(recording)
    assert result["identical"] and result["digest"] == result["rerun_digest"] and result["first_difference"] is None


def test_one_edited_byte_in_one_message_is_found_at_that_message(recording, tmp_path, capsys):
    truths = [(i, r) for i, r in enumerate(reader.records(recording)) if r.key.endswith("/truths") and b'"r1"' in r.data]
    index, target = truths[len(truths) // 2]
    pose = json.loads(target.data)["poses"]["r1"]
    old, new = json.dumps(pose[0]).encode(), json.dumps(pose[0] + 0.5).encode()
    edited = tmp_path / "edited.mcap"
    rewrite(recording, edited, lambda i, key, data: data.replace(old, new, 1) if i == index else data)
    assert swarm_verify(str(edited)) == verify_command.EXIT_DIFFERENT
    out = capsys.readouterr().out
    result = verify(edited)
    d = result["first_difference"]
    assert not result["identical"]
    assert d["key"] == "truths" and d["sim_ns"] == target.sim_ns and d["field"] == "poses.r1[0]"
    assert d["tick"] == round(target.sim_ns / 1e8)
    assert f"truths at tick {d['tick']}: poses.r1[0]" in out


def test_another_seed_is_reported_with_its_first_differing_message(recording):
    result = verify(recording, seed=12345)
    assert not result["identical"] and result["seed"] == 12345
    d = result["first_difference"]
    assert d is not None and d["key"] and d["tick"] >= 0


def test_a_recording_without_its_scenario_or_not_mcap_is_refused(recording, tmp_path):
    bare = tmp_path / "bare.mcap"
    rewrite(recording, bare, keep_attachments=False)
    with pytest.raises(UsageError, match=SCENARIO_ATTACHMENT):
        verify(bare)
    text = tmp_path / "not.mcap"
    text.write_text("not a recording")
    with pytest.raises(ValueError, match="not.mcap"):
        verify(text)
