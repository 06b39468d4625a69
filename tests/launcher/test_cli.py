"""The ``swarm`` CLI: subcommands listed, bad arguments give exit code 2 and no traceback."""

import ast
import importlib
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

import beaconswarm.launcher.cli

from beaconswarm import launcher
from beaconswarm.launcher.cli import FIRST_COMMANDS, command_modules, main

COMMANDS_DIR = Path(launcher.cli.__file__).parent / "commands"


def swarm(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "beaconswarm.launcher.cli", *argv], capture_output=True, text=True, timeout=60
    )


def test_help_lists_every_subcommand():
    result = swarm("--help")
    assert result.returncode == 0
    for name in ("demo", "run", "inspect", "recover", "experiment", "bench", "scenarios"):
        assert name in result.stdout


def _defines_register(path: Path) -> bool:
    tree = ast.parse(path.read_text())
    return any(isinstance(node, ast.FunctionDef) and node.name == "register" for node in tree.body)


def test_commands_are_every_module_of_the_package_that_defines_register():
    found = command_modules()
    in_folder = {f"beaconswarm.launcher.commands.{p.stem}" for p in COMMANDS_DIR.glob("*.py")
                 if not p.name.startswith("_") and _defines_register(p)}
    assert set(found) == in_folder
    assert "beaconswarm.launcher.commands.arguments" not in found  # no register: a helper, not a command
    names = [m.rsplit(".", 1)[1] for m in found]
    assert names[: len(FIRST_COMMANDS)] == list(FIRST_COMMANDS)
    assert names[len(FIRST_COMMANDS):] == sorted(names[len(FIRST_COMMANDS):])
    assert "scenarios" in names


def _with_extra_modules(monkeypatch, extra: dict[str, types.ModuleType | Exception]) -> None:
    """Pretend the package also holds ``extra`` (a module, or the error importing it raises)."""
    import pkgutil

    real_iter, real_import = pkgutil.iter_modules, importlib.import_module

    def iter_modules(path=None, prefix=""):
        yield from real_iter(path, prefix)
        if path is not None and str(COMMANDS_DIR) in [str(p) for p in path]:
            for name in extra:
                yield pkgutil.ModuleInfo(None, prefix + name, False)

    def import_module(name, package=None):
        short = name.rsplit(".", 1)[-1]
        if name.startswith("beaconswarm.launcher.commands.") and short in extra:
            if isinstance(extra[short], Exception):
                raise extra[short]
            return extra[short]
        return real_import(name, package)

    monkeypatch.setattr(pkgutil, "iter_modules", iter_modules)
    monkeypatch.setattr(launcher.cli.importlib, "import_module", import_module)


def test_a_module_dropped_into_the_package_is_a_command(monkeypatch, capsys):
    def register(subparsers):
        sub = subparsers.add_parser("aaa_hello", help="say hello")
        sub.set_defaults(func=lambda args: print("hello from a dropped-in command") or 0)

    dropped = types.ModuleType("beaconswarm.launcher.commands.aaa_hello")
    dropped.register = register
    helper = types.ModuleType("beaconswarm.launcher.commands.aaa_helper")  # no register: skipped
    _with_extra_modules(monkeypatch, {"aaa_hello": dropped, "aaa_helper": helper})
    found = command_modules()
    assert "beaconswarm.launcher.commands.aaa_hello" in found and "beaconswarm.launcher.commands.aaa_helper" not in found
    # after the fixed ones, alphabetically
    assert found.index("beaconswarm.launcher.commands.aaa_hello") == len(FIRST_COMMANDS)
    assert main(["aaa_hello"]) == 0
    assert "hello from a dropped-in command" in capsys.readouterr().out


def test_a_command_module_that_fails_to_import_is_not_skipped(monkeypatch):
    _with_extra_modules(monkeypatch, {"broken": ImportError("No module named 'nonexistent'")})
    with pytest.raises(ImportError, match="nonexistent"):
        command_modules()


def test_help_imports_nothing_heavy():
    code = ("import sys\nimport beaconswarm.launcher.cli\n"
            "beaconswarm.launcher.cli.build_parser()\n"
            "heavy = [m for m in ('numpy', 'scipy', 'zenoh', 'mcap', 'matplotlib', 'msgspec', 'beaconswarm.agents', 'beaconswarm.recordings') "
            "if m in sys.modules]\n"
            "print(','.join(heavy))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ""


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    pyproject = tomllib.loads((COMMANDS_DIR.parent.parent / "pyproject.toml").read_text())
    assert capsys.readouterr().out == f"beaconswarm {pyproject['project']['version']}\n"
    result = swarm("--version")
    assert result.returncode == 0 and result.stdout.startswith("beaconswarm ")


def test_version_falls_back_to_pyproject(monkeypatch):
    from importlib import metadata

    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    pyproject = tomllib.loads((COMMANDS_DIR.parent.parent / "pyproject.toml").read_text())
    assert launcher.cli.version() == pyproject["project"]["version"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["frobnicate"], "invalid choice"),
        (["bench", "nope"], "invalid choice"),
        (["experiment", "localization", "--runs", "0"], "--runs"),
        (["experiment", "coverage", "--seed", "abc"], "--seed"),
        (["demo", "--duration", "-1"], "--duration"),
        (["recover", "x.mcap"], "-o/--output"),
        (["demo", "--live", "70000"], "--live"),
        (["demo", "--live", "--inproc"], "--live: the live view listens on Zenoh"),
        (["demo", "--out", "x.mcap", "--foxglove", "x.mcap"], "--foxglove: x.mcap is the recording itself"),
        # a lab entry's own options, parsed by its own parser (launcher.lab: one module per entry)
        (["bench", "floor", "--agents", "0"], "swarm bench floor: error: argument --agents"),
        (["bench", "swarm", "--topology", "ring"], "--topology"),
        (["bench", "replay", "--agents", "5"], "unrecognized arguments: --agents 5"),
        (["experiment", "thesis", "--runs", "3"], "unrecognized arguments: --runs 3"),
        (["experiment", "deployment", "--out"], "--out: expected one argument"),
    ],
)
def test_bad_arguments_exit_2_without_traceback(argv, needle, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's refusals
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err
    assert "Traceback" not in err


def test_a_lab_entry_lists_its_own_options_and_the_lab_lists_its_entries(capsys):
    from beaconswarm.launcher.lab import bench, experiments

    with pytest.raises(SystemExit) as exc:
        main(["bench", "floor", "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0 and "swarm bench floor" in out and "--active" in out and "--json" in out
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    out = capsys.readouterr().out
    assert all(name in out for name in bench.names())
    assert set(bench.names()) >= {"localization", "deployment", "coverage", "swarm", "floor", "replay", "sweep", "kernels"}
    assert not any(name.startswith("_") for name in bench.names())  # parts of an entry are not entries
    assert experiments.names() == ["coverage", "deployment", "localization", "thesis"]


def test_a_live_port_in_use_is_refused_before_anything_starts(capsys):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["demo", "--live", str(port)]) == 2
    err = capsys.readouterr().err
    assert f"--live: cannot serve on 127.0.0.1:{port}" in err and "swarm: demo:" not in err


def test_user_error_in_handler_is_exit_2(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert main(["run", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "nope.toml" in err


# --------------------------------------------------------------------------- inspect, recover, experiment


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    import beaconswarm.agents.scenario
    from beaconswarm import agents
    import beaconswarm.launcher.inproc
    from beaconswarm import launcher
    import beaconswarm.launcher.scenarios

    path = tmp_path_factory.mktemp("rec") / "r.mcap"
    launcher.inproc.execute_inproc(agents.scenario.with_overrides(launcher.scenarios.demo(), duration=1.0), path)
    return path


def test_inspect_scenario_prints_the_attached_toml(recording, capsys):
    import beaconswarm.agents.scenario
    from beaconswarm import agents
    import beaconswarm.launcher.scenarios
    from beaconswarm import launcher

    assert main(["inspect", "--scenario", str(recording)]) == 0
    out = capsys.readouterr().out
    expected = agents.scenario.with_overrides(launcher.scenarios.demo(), duration=1.0)
    assert agents.scenario.loads(out.encode(), source="stdout") == expected
    assert out.encode() == agents.scenario.to_toml_bytes(expected)


def test_inspect_scenario_without_the_attachment_is_exit_2(tmp_path, capsys):
    from mcap.writer import Writer

    bare = tmp_path / "bare.mcap"
    with open(bare, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="test")
        writer.finish()
    assert main(["inspect", "--scenario", str(bare)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "bare.mcap" in captured.err and "scenario.toml" in captured.err and "Traceback" not in captured.err


@pytest.mark.parametrize("other", ["--json", "--digest", "--check"])
def test_inspect_scenario_is_exclusive(recording, capsys, other):
    try:
        code = main(["inspect", "--scenario", other, str(recording)])
    except SystemExit as exc:  # argparse's mutually exclusive group
        code = exc.code
    assert code == 2
    assert "--scenario" in capsys.readouterr().err


def test_recover_of_nothing_is_exit_1(recording, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[:100])
    assert main(["recover", str(cut), "-o", str(tmp_path / "fixed.mcap")]) == 1
    captured = capsys.readouterr()
    assert "recovered 0 messages" in captured.out and "no message" in captured.err
    assert main(["recover", str(recording), "-o", str(tmp_path / "whole.mcap")]) == 0


@pytest.mark.parametrize("experiment", ["localization", "deployment", "coverage"])
def test_experiment_help_shows_the_real_default_out(experiment, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["experiment", experiment, "--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    assert f"(default: out/{experiment}/)" in out
    assert "out/swarm" not in out


def test_an_experiment_says_what_it_runs_and_lists_every_figure_it_wrote(tmp_path, capsys):
    out = tmp_path / "loc"
    assert main(["experiment", "localization", "--runs", "2", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert f"swarm experiment localization (seed 0) into {out}/: running" in captured.err
    written = sorted(out.glob("*.png"))
    assert written and f"figures ({len(written)}): " + ", ".join(str(f) for f in written) in captured.out
    assert f"metrics: {out / 'metrics.json'}" in captured.out and (out / "metrics.json").is_file()
