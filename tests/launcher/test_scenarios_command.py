"""``swarm scenarios``: every shipped scenario listed; ``show`` prints loadable TOML."""

from pathlib import Path

import pytest

import beaconswarm.launcher.scenarios

from beaconswarm import launcher
from beaconswarm.agents.scenario import loads
from beaconswarm.launcher.cli import main

SHIPPED = sorted(p.stem for p in Path(launcher.scenarios.__file__).parent.glob("*.toml"))


def test_there_are_shipped_scenarios():
    assert "demo" in SHIPPED and len(SHIPPED) >= 5


def test_list_names_every_shipped_file_once_with_its_numbers(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert main(["scenarios", "list"]) == 0
    assert capsys.readouterr().out == out
    rows = {line.split()[0]: line for line in out.splitlines()[1:]}
    assert sorted(rows) == SHIPPED
    assert len(out.splitlines()) == len(SHIPPED) + 1  # a header, then one line each
    for name, line in rows.items():
        s = launcher.scenarios.example(name)
        fields = line.split()
        assert fields[1:4] == [str(len(s.beacons)), str(len(s.robots)), f"{s.duration:g}"], line
    demo = launcher.scenarios.demo()
    assert "The default scenario of `swarm demo`" in rows["demo"]
    assert len(demo.beacons) == int(rows["demo"].split()[1])


@pytest.mark.parametrize("name", SHIPPED)
def test_show_prints_toml_the_loader_accepts(name, capsys):
    assert main(["scenarios", "show", name]) == 0
    out = capsys.readouterr().out
    assert loads(out.encode(), source=f"{name} shown") == launcher.scenarios.example(name)


def test_show_of_an_unknown_name_is_exit_2_naming_the_known_ones(capsys):
    assert main(["scenarios", "show", "no_such_scenario"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "no_such_scenario" in captured.err and "Traceback" not in captured.err
    for name in SHIPPED:
        assert name in captured.err
