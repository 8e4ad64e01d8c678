"""Bad-input sweep of every CLI command (standards: "Bad input").

Each command gets a missing input file, a non-image file, a folder where a file is expected,
a NaN image, an unknown option value, and an existing output without ``--overwrite``. It
must exit non-zero with exactly one line on stderr starting with ``veil:``, print no
traceback, and leave an existing output untouched.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from veil import io
from veil.cli import main

PA = ["--pixel-angle", "0.05"]      # small kernels


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    rng = np.random.default_rng(0)
    good = io.write_image(tmp_path / "good.png", (rng.random((16, 16, 3)) * 255).astype(np.uint8))
    good2 = io.write_image(tmp_path / "good2.png",
                           (rng.random((16, 16, 3)) * 255).astype(np.uint8))
    text = tmp_path / "notes.png"
    text.write_text("not an image\n")
    nan = tmp_path / "nan.npy"
    arr = rng.random((16, 16))
    arr[3, 4] = np.nan
    np.save(nan, arr)
    folder = tmp_path / "folder"
    folder.mkdir()
    existing = tmp_path / "existing.png"
    existing.write_bytes(b"keep me")
    return {"good": good, "good2": good2, "missing": tmp_path / "missing.png", "text": text,
            "nan": nan, "folder": folder, "existing": existing, "out": tmp_path / "out.png",
            "tmp": tmp_path}


# command name → builder(files, input path, output path) → argv
Builder = Callable[[dict[str, Path], Path, Path], list[str]]
COMMANDS: dict[str, Builder] = {
    "simulate weather": lambda f, i, o: ["simulate", "weather", str(i), str(o), "--T", "1",
                                         "--q", "0.9", *PA],
    "simulate glow": lambda f, i, o: ["simulate", "glow", str(i), str(o), "--T", "1",
                                      "--q", "0.9", *PA],
    "simulate medium": lambda f, i, o: ["simulate", "medium", str(i), str(o), "--medium", "fog",
                                        "--depth", "10", *PA],
    "restore": lambda f, i, o: ["restore", str(i), str(o), "--T", "1", "--q", "0.9", *PA],
    "describe": lambda f, i, o: ["describe", str(i), "-q", "-o", str(o.with_suffix(".csv"))],
    "match": lambda f, i, o: ["match", str(i), "--db", str(f["good2"]), "-q",
                              "-o", str(o.with_suffix(".csv"))],
    "estimate": lambda f, i, o: ["estimate", str(i), str(f["good2"]), *PA],
    "batch": lambda f, i, o: ["batch", "simulate", str(i), "--out", str(o.with_suffix("")),
                              "--T", "1", "--q", "0.9", "--param", "pixel_angle=0.05",
                              "--scheduler", "serial", "--no-progress"],
    "report": lambda f, i, o: ["report", str(i), "--out", str(o.with_suffix("")), "--quick"],
}

# An unknown or out-of-range option value per command (appended to a valid call).
BAD_OPTION: dict[str, list[list[str]]] = {
    "simulate weather": [["--model", "bogus"], ["--q", "1.5"], ["--T", "abc"], ["--T", "-1"]],
    "simulate glow": [["--threshold", "nan"], ["--gain", "-1"], ["--light", "a,b"]],
    "simulate medium": [["--medium", "bogus"], ["--layers", "0"], ["--ambient", "x,y,z"],
                        ["--visibility", "-5"], ["--depth", "no_such_depth.npy"],
                        ["--depth", "-3"], ["--camera", "1,2"], ["--depth-scale", "0"]],
    "restore": [["--method", "bogus"], ["--balance", "-1"], ["--q", "nan"],
                ["--iterations", "0"], ["--form", "bogus"]],
    "describe": [["--descriptor", "bogus"], ["--orders", "a,b"], ["--n", "-3"]],
    "match": [["--top", "0"], ["--descriptor", "bogus"]],
    "estimate": [["--model", "bogus"], ["--method", "bogus"], ["--pixel-angle", "-1"]],
    "batch": [["--seed", "-1"], ["--T", "5:1"], ["--param", "nonsense"],
              ["--param", "bogus=1"], ["--workers", "0"], ["--scheduler", "bogus"],
              ["--params", "no_such.csv"], ["--medium", "bogus"]],
    "report": [["--bogus-flag"]],
}

# Commands whose code other developers are editing now; strict xfail, fixed by the owners.
OWNER_XFAIL: dict[tuple[str, str], str] = {}


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


def _assert_one_line_error(code: int, err: str, *, per_item: bool = False) -> None:
    assert code != 0
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    if per_item:
        # `veil batch` runs on: one line per failed image, then a one-line summary (the
        # images that fail are part of the result, recorded in the manifest).
        assert all(ln.startswith("veil") for ln in lines), err
        assert lines[-1].startswith("veil:"), err
        return
    assert len(lines) == 1, err
    assert lines[0].startswith("veil:"), err


def _param(cmd: str, kind: str) -> Any:
    reason = OWNER_XFAIL.get((cmd, kind))
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(cmd, kind, id=f"{cmd.replace(' ', '-')}-{kind}", marks=marks)


INPUT_KINDS = ("missing", "text", "folder", "nan")


@pytest.mark.parametrize(("cmd", "kind"), [_param(c, k) for c in COMMANDS for k in INPUT_KINDS])
def test_bad_input_file(cmd: str, kind: str, files: dict[str, Path],
                        capsys: pytest.CaptureFixture[str]) -> None:
    if cmd in ("batch", "report") and kind == "folder":
        pytest.skip(f"{cmd} takes a folder of images as input")
    argv = COMMANDS[cmd](files, files[kind], files["out"])
    code, err = _run(argv, capsys)
    _assert_one_line_error(code, err, per_item=cmd == "batch" and kind in ("text", "nan"))
    assert not files["out"].exists()


@pytest.mark.parametrize(("cmd", "opt"), [
    pytest.param(c, o, id=f"{c.replace(' ', '-')}-{'='.join(o)}",
                 marks=[pytest.mark.xfail(strict=True, reason=OWNER_XFAIL[(c, "option")])]
                 if (c, "option") in OWNER_XFAIL else [])
    for c, opts in BAD_OPTION.items() for o in opts])
def test_bad_option_value(cmd: str, opt: list[str], files: dict[str, Path],
                          capsys: pytest.CaptureFixture[str]) -> None:
    argv = COMMANDS[cmd](files, files["good"], files["out"]) + opt
    code, err = _run(argv, capsys)
    _assert_one_line_error(code, err)
    assert not files["out"].exists()


# Commands with an output file: (builder of the argv writing to `existing`).
OUTPUT_COMMANDS: dict[str, Builder] = {
    "simulate weather": COMMANDS["simulate weather"],
    "simulate glow": COMMANDS["simulate glow"],
    "simulate medium": COMMANDS["simulate medium"],
    "restore": COMMANDS["restore"],
    "describe": lambda f, i, o: ["describe", str(i), "-q", "-o", str(o)],
    "match": lambda f, i, o: ["match", str(i), "--db", str(f["good2"]), "-q", "-o", str(o)],
}


@pytest.mark.parametrize("cmd", sorted(OUTPUT_COMMANDS))
def test_existing_output_untouched(cmd: str, files: dict[str, Path],
                                   capsys: pytest.CaptureFixture[str]) -> None:
    target = files["existing"]
    if cmd in ("describe", "match"):
        target = target.with_suffix(".csv")
        target.write_bytes(b"keep me")
    code, err = _run(OUTPUT_COMMANDS[cmd](files, files["good"], target), capsys)
    _assert_one_line_error(code, err)
    assert target.read_bytes() == b"keep me"


def test_batch_existing_output_untouched(files: dict[str, Path],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    src = files["tmp"] / "inputs"
    src.mkdir()
    io.write_image(src / "a.png", np.zeros((16, 16), np.uint8))
    out = files["tmp"] / "results"
    out.mkdir()
    (out / "a.png").write_bytes(b"keep me")       # an output the batch did not write
    code, err = _run(COMMANDS["batch"](files, src, out.with_suffix(".png")), capsys)
    _assert_one_line_error(code, err, per_item=True)
    assert "already exists" in err
    assert (out / "a.png").read_bytes() == b"keep me"


def test_report_existing_output_untouched(files: dict[str, Path],
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = files["tmp"] / "rep"
    out.mkdir()
    (out / "index.html").write_bytes(b"keep me")
    code, err = _run(["report", str(files["good"]), "--out", str(out), "--quick"], capsys)
    _assert_one_line_error(code, err)
    assert (out / "index.html").read_bytes() == b"keep me"


def test_demo_bad_option(capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run(["demo", "--size", "0", "--no-report"], capsys)
    _assert_one_line_error(code, err)


def test_unknown_command(capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run(["bogus"], capsys)
    _assert_one_line_error(code, err)


def test_subprocess_missing_file_one_line(tmp_path: Path) -> None:
    """The real entry point (``python -m veil``): exit status and stderr, no traceback."""
    proc = subprocess.run([sys.executable, "-m", "veil", "restore", str(tmp_path / "no.png"),
                           str(tmp_path / "out.png"), "--T", "1", "--q", "0.9"],
                          capture_output=True, text=True, timeout=120)
    _assert_one_line_error(proc.returncode, proc.stderr)
    assert not (tmp_path / "out.png").exists()


@pytest.mark.parametrize("cmd", sorted(OUTPUT_COMMANDS))
@pytest.mark.parametrize("where", ["bad_suffix", "missing_folder", "folder"])
def test_bad_output_path(cmd: str, where: str, files: dict[str, Path],
                         capsys: pytest.CaptureFixture[str]) -> None:
    target = {"bad_suffix": files["tmp"] / "out.xyz",
              "missing_folder": files["tmp"] / "nowhere" / "out.png",
              "folder": files["folder"]}[where]
    if cmd in ("describe", "match") and where != "folder":
        target = target.with_suffix(".csv")
        if where == "bad_suffix":
            pytest.skip("tables go to any file name (the format comes from --format)")
    code, err = _run(OUTPUT_COMMANDS[cmd](files, files["good"], target), capsys)
    _assert_one_line_error(code, err)
    assert not (files["tmp"] / "nowhere").exists()
    assert list(files["folder"].iterdir()) == []


def test_batch_out_is_a_file(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    argv = COMMANDS["batch"](files, files["good"], files["out"])
    argv[argv.index("--out") + 1] = str(files["existing"])
    code, err = _run(argv, capsys)
    _assert_one_line_error(code, err)
    assert files["existing"].read_bytes() == b"keep me"


def test_estimate_shape_mismatch(files: dict[str, Path], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    small = io.write_image(tmp_path / "small.png", np.zeros((8, 8), np.uint8))
    code, err = _run(["estimate", str(files["good"]), str(small), *PA], capsys)
    _assert_one_line_error(code, err)
