"""The veil command: help, version, one-line errors and exit codes."""

import subprocess
import sys

from veil import __version__
from veil.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "veil", *args], capture_output=True, text=True,
                          check=False)


def test_help_lists_commands_and_example():
    res = run("--help")
    assert res.returncode == 0
    assert "Examples:" in res.stdout
    assert "demo" in res.stdout


def test_version():
    res = run("--version")
    assert res.returncode == 0
    assert __version__ in res.stdout


def test_unknown_command_is_one_line_nonzero():
    res = run("no-such-command")
    assert res.returncode != 0
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_main_returns_exit_code(capsys):
    assert main(["--version"]) == 0
    assert main(["--no-such-option"]) != 0
    err = capsys.readouterr().err
    assert err.startswith("veil:")
