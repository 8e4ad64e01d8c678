"""``veil batch`` on the command line, and the examples of ``veil batch --help``."""

from __future__ import annotations

import shlex
from pathlib import Path

import batch_helpers  # noqa: F401  (registers the stand-in jobs)
import pytest

from veil import batch
from veil.cli import batch as cli_batch
from veil.cli import main


def test_cli_summary_and_exit_status(images, tmp_path):
    out = tmp_path / "out"
    files = [str(f) for f in sorted(images.rglob("*.png"))[:3]]
    assert main(["batch", "test_blur", *files, "--out", str(out), "--param", "sigma=0.5:1.5",
                 "--scheduler", "serial", "--no-progress"]) == 0
    recs = batch.read_manifest(out)
    assert all(0.5 <= r["params"]["sigma"] <= 1.5 for r in recs.values()) and len(recs) == 3
    Path(tmp_path / "bad.png").write_bytes(b"nope")
    code = main(["batch", "test_blur", *files, str(tmp_path / "bad.png"), "--out",
                 str(tmp_path / "out2"), "--scheduler", "serial", "--no-progress"])
    assert code != 0
    assert main(["batch", "nope", files[0], "--out", str(out)]) != 0


def _examples() -> list[list[str]]:
    lines = [ln.strip() for ln in cli_batch.EXAMPLES.splitlines()]
    return [shlex.split(ln, comments=True)[1:] for ln in lines if ln.startswith("veil batch")]


@pytest.mark.slow
def test_help_examples_run_in_sequence(tmp_path, monkeypatch, capsys):
    """Every example of ``veil batch --help``, in order, on the inputs example_inputs writes.

    The scheduler is switched to in-process (results do not depend on it, see
    test_batch_run) so that the test starts no cluster.
    """
    examples = _examples()
    assert len(examples) >= 6
    cli_batch.example_inputs(tmp_path)
    monkeypatch.chdir(tmp_path)
    for argv in examples:
        code = main([*argv, "--scheduler", "serial", "--no-progress"])
        err = capsys.readouterr().err
        assert code == 0, f"veil {shlex.join(argv)} failed:\n{err}"
        out = Path(argv[argv.index("--out") + 1])
        recs = batch.read_manifest(out)
        assert recs and all(r["status"] == "done" for r in recs.values())
    assert (tmp_path / "features" / batch.TABLE_NAME).is_file()
    # Running an example again does nothing and succeeds.
    assert main([*examples[0], "--scheduler", "serial", "--no-progress"]) == 0
    assert "0 done, 4 skipped, 0 failed" in capsys.readouterr().out


def test_other_parameters_on_the_same_out_are_refused_in_one_line(tmp_path, capsys):
    cli_batch.example_inputs(tmp_path)
    photos, out = str(tmp_path / "photos"), str(tmp_path / "out")
    args = ["--scheduler", "serial", "--no-progress", "--param", "pixel_angle=0.02"]
    assert main(["batch", "simulate", photos, "--out", out, "--T", "1", "--q", "0.9",
                 *args]) == 0
    capsys.readouterr()
    code = main(["batch", "simulate", photos, "--out", out, "--T", "2", "--q", "0.9", *args])
    err = capsys.readouterr().err
    assert code != 0 and err.count("\n") == 1
    assert "another run" in err and "--overwrite" in err
    assert main(["batch", "simulate", photos, "--out", out, "--T", "2", "--q", "0.9", *args,
                 "--overwrite"]) == 0


@pytest.mark.parametrize("name", ["photos", "list.txt", "per_image.csv"])
def test_example_inputs_exist(tmp_path, name):
    cli_batch.example_inputs(tmp_path)
    assert (tmp_path / name).exists()
