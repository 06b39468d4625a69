"""The ``swarm`` CLI: subcommands listed, bad arguments give exit code 2 and no traceback."""

import subprocess
import sys

import pytest

from launcher.cli import COMMAND_MODULES, main


def swarm(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "launcher.cli", *argv], capture_output=True, text=True, timeout=60
    )


def test_help_lists_every_subcommand():
    result = swarm("--help")
    assert result.returncode == 0
    for name in ("demo", "run", "inspect", "recover", "experiment", "bench"):
        assert name in result.stdout
    assert len(COMMAND_MODULES) == 5


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["frobnicate"], "invalid choice"),
        (["bench", "nope"], "invalid choice"),
        (["experiment", "localization", "--runs", "0"], "--runs"),
        (["experiment", "coverage", "--seed", "abc"], "--seed"),
        (["demo", "--duration", "-1"], "--duration"),
        (["recover", "x.mcap"], "-o/--output"),
    ],
)
def test_bad_arguments_exit_2_without_traceback(argv, needle):
    result = swarm(*argv)
    assert result.returncode == 2
    assert needle in result.stderr
    assert "Traceback" not in result.stderr


def test_user_error_in_handler_is_exit_2(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert main(["run", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "nope.toml" in err
