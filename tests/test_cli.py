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


def test_cli_terms_translates_python_arguments():
    from veil.cli import _invoked_command, cli_terms

    cmd = _invoked_command(["simulate", "weather", "a.png", "b.png"])
    assert cli_terms("T=0.3 is too thin; use model='ggd' or 'nn'", cmd) == \
        "--T 0.3 is too thin; use --model ggd or nn"
    assert cli_terms("pixel_angle must be finite", cmd) == "--pixel-angle must be finite"
    assert cli_terms("a: already exists; pass overwrite=True (--overwrite) to replace",
                     cmd) == "a: already exists; pass --overwrite to replace"
    assert cli_terms("give channel_axis= for colour", cmd) == "give channel_axis= for colour"
    assert _invoked_command(["estimate", "a", "b"]).name == "estimate"
    top = _invoked_command(["match", "q.png", "--db", "x"])
    assert cli_terms("--top=5 is out of range", top) == "--top=5 is out of range"
