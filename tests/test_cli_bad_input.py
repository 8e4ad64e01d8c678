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


# --------------------------------------------------------------------------------------------
# A malformed-file corpus through the CLI: every case exits non-zero with one line, or
# succeeds with a correct result (same shape and dtype as the input read by veil.io).
# --------------------------------------------------------------------------------------------

def _png_chunk(kind: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))


def _png_header_only(width: int, height: int, depth: int, colour: int) -> bytes:
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr)
            + _png_chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + _png_chunk(b"IEND", b""))


def build_corpus(folder: Path) -> dict[str, tuple[Path, str]]:
    """Generated files: name → (path, expectation: "ok", "error" or "either")."""
    import tifffile
    from PIL import Image

    rng = np.random.default_rng(7)
    rgb = (rng.random((24, 28, 3)) * 255).astype(np.uint8)
    gray16 = rng.integers(0, 65535, (24, 28)).astype(np.uint16)
    rgb16 = rng.integers(0, 65535, (24, 28, 3)).astype(np.uint16)
    cases: dict[str, tuple[Path, str]] = {}

    def add(name: str, data: bytes, expect: str) -> None:
        path = folder / name
        path.write_bytes(data)
        cases[name] = (path, expect)

    def add_file(name: str, write: Callable[[Path], Any], expect: str) -> None:
        path = folder / name
        write(path)
        cases[name] = (path, expect)

    good_png = io.write_image(folder / "_good.png", rgb).read_bytes()
    good_jpg = io.write_image(folder / "_good.jpg", rgb).read_bytes()
    good_tif = io.write_image(folder / "_good.tif", rgb16).read_bytes()
    png16 = io.write_image(folder / "_good16.png", rgb16).read_bytes()
    add("truncated.png", good_png[: len(good_png) // 2], "error")
    add("truncated16.png", png16[: len(png16) // 2], "error")
    add("truncated.jpg", good_jpg[: len(good_jpg) // 3], "either")   # decoders pad JPEGs
    add("truncated.tif", good_tif[: len(good_tif) // 2], "error")
    add("header_only.png", good_png[:33], "error")
    add("wrong_magic.png", b"\x89PNX" + good_png[4:], "error")
    add("wrong_magic.tif", b"MM\x00\x2b" + good_tif[4:], "error")
    add("zero_byte.png", b"", "error")
    add("zero_byte.tif", b"", "error")
    add("zero_byte.npy", b"", "error")
    add("text.png", b"hello, I am not an image\n" * 10, "error")
    add("text.tif", b"II*\x00 not really a tiff" * 5, "error")
    add("html.jpg", b"<html><body>404</body></html>", "error")
    add("bomb_rgba16.png", _png_header_only(15000, 15000, 16, 6), "error")
    add("bomb_gray8.png", _png_header_only(60000, 60000, 8, 0), "error")
    add("zero_size.png", _png_header_only(0, 0, 8, 2), "error")
    add("bad_zlib16.png", png16[:41] + b"\xde\xad\xbe\xef" * 8 + png16[73:], "error")
    add("jpeg_named.png", good_jpg, "ok")
    add_file("one_bit.png", lambda p: Image.fromarray(rgb[..., 0] > 128).save(p), "ok")
    add_file("gray16.png", lambda p: io.write_image(p, gray16), "ok")
    add_file("rgb16.png", lambda p: io.write_image(p, rgb16), "ok")
    add_file("rgba16.png", lambda p: io.write_image(
        p, np.dstack([rgb16, gray16])), "ok")
    add_file("gray_alpha16.png", lambda p: io.write_image(
        p, np.dstack([gray16, gray16[::-1]])), "ok")
    add_file("gray_alpha8.png", lambda p: Image.fromarray(rgb[..., :2].copy()).save(p), "ok")
    add_file("palette.png", lambda p: Image.fromarray(rgb).convert("P").save(p), "ok")
    add_file("palette_transparent.png", lambda p: Image.fromarray(rgb).convert("P").save(
        p, transparency=0), "ok")
    add_file("cmyk.jpg", lambda p: Image.fromarray(rgb).convert("CMYK").save(p), "ok")
    add_file("gray.jpg", lambda p: Image.fromarray(rgb[..., 0]).save(p), "ok")
    add_file("rotated_exif.jpg", lambda p: _save_rotated(Image.fromarray(rgb), p), "ok")
    add_file("gif_named.png", lambda p: Image.fromarray(rgb).convert("P").save(p, "GIF"),
             "ok")
    add_file("tiny.png", lambda p: Image.fromarray(rgb[:1, :1].copy()).save(p), "ok")
    add_file("multipage.tif", lambda p: tifffile.imwrite(
        p, np.stack([gray16] * 4), photometric="minisblack"), "ok")
    add_file("planar.tif", lambda p: tifffile.imwrite(
        p, np.moveaxis(rgb, -1, 0), photometric="rgb", planarconfig="separate"), "ok")
    add_file("rgba16.tif", lambda p: tifffile.imwrite(p, np.dstack([rgb16, gray16])), "ok")
    add_file("float.tif", lambda p: tifffile.imwrite(p, rng.random((24, 28)).astype(
        np.float32)), "ok")
    add_file("nan.tif", lambda p: tifffile.imwrite(p, np.full((24, 28), np.nan, np.float32)),
             "error")
    add_file("palette.tif", lambda p: tifffile.imwrite(
        p, rgb[..., 0], colormap=np.tile(np.arange(256, dtype=np.uint16) * 257, (3, 1))),
        "ok")
    add_file("bool.tif", lambda p: tifffile.imwrite(p, rgb[..., 0] > 100), "ok")
    add_file("volume.tif", lambda p: tifffile.imwrite(
        p, np.zeros((3, 4, 24, 28), np.uint8), photometric="minisblack"),
             "ok")
    add_file("cmyk.tif", lambda p: tifffile.imwrite(p, np.dstack([rgb, rgb[..., :1]]),
                                                   photometric="separated"), "ok")
    add_file("bmp.bmp", lambda p: Image.fromarray(rgb).save(p), "ok")
    add_file("webp.webp", lambda p: Image.fromarray(rgb).save(p), "ok")
    add_file("object.npy", lambda p: np.save(p, np.array([{"a": 1}], dtype=object),
                                             allow_pickle=True), "error")
    add_file("four_d.npy", lambda p: np.save(p, np.zeros((2, 3, 24, 28))), "error")
    add_file("channel_first.npy", lambda p: np.save(p, np.moveaxis(rgb, -1, 0)), "error")
    add_file("complex.npy", lambda p: np.save(p, np.zeros((24, 28), complex)), "error")
    add_file("string.npy", lambda p: np.save(p, np.array([["a"] * 28] * 24)), "error")
    add_file("bool.npy", lambda p: np.save(p, rgb[..., 0] > 100), "ok")
    add_file("int64.npy", lambda p: np.save(p, rgb[..., 0].astype(np.int64)), "ok")
    add_file("negative.npy", lambda p: np.save(p, -rgb[..., 0].astype(np.int16)), "error")
    add_file("float16.npy", lambda p: np.save(p, rng.random((24, 28)).astype(np.float16)),
             "ok")
    add_file("inf.npy", lambda p: np.save(p, np.full((24, 28), np.inf)), "error")
    add_file("empty.npy", lambda p: np.save(p, np.zeros((0, 28))), "error")
    (folder / "dangling.png").symlink_to(folder / "gone.png")
    cases["dangling.png"] = (folder / "dangling.png", "error")
    return cases


def _save_rotated(im: Any, path: Path) -> None:
    exif = im.getexif()
    exif[0x0112] = 6
    im.save(path, exif=exif)


def test_malformed_corpus_through_the_cli(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from veil import simulate

    corpus_dir = tmp_path / "corpus"
    corpus_dir.mkdir()
    cases = build_corpus(corpus_dir)
    failures = []
    for name, (path, expect) in sorted(cases.items()):
        out = tmp_path / "out" / f"{path.name}.tif"
        out.parent.mkdir(exist_ok=True)
        code, err = _run(["simulate", "weather", str(path), str(out), "--T", "1", "--q", "0.9",
                          *PA], capsys)
        lines = err.strip().splitlines()
        one_line = (code != 0 and len(lines) == 1 and lines[0].startswith("veil:")
                    and "Traceback" not in err and not out.exists())
        ok = False
        if code == 0:
            image = io.read_image(path)
            got = io.read_image(out)
            want = simulate.weather(image, 1.0, 0.9, pixel_angle=0.05) \
                if image.ndim == 2 or image.shape[-1] in (1, 3) else None
            ok = got.dtype == image.dtype and got.shape == image.shape and (
                want is None or np.array_equal(got, want.astype(got.dtype)))
        verdict = {"ok": ok, "error": one_line, "either": ok or one_line}[expect]
        if not verdict:
            failures.append(f"{name} (expected {expect}): exit {code}, stderr {err.strip()!r}")
    assert not failures, "\n".join(failures)
    assert len(cases) >= 50


def test_corpus_library_warnings_stay_off_stderr(tmp_path: Path) -> None:
    """tifffile logs a warning before raising on a broken TIFF: still one line."""
    bad = tmp_path / "text.tif"
    bad.write_bytes(b"II*\x00 not really a tiff" * 5)
    proc = subprocess.run([sys.executable, "-m", "veil", "simulate", "weather", str(bad),
                           str(tmp_path / "o.tif"), "--T", "1", "--q", "0.9"],
                          capture_output=True, text=True, timeout=120)
    _assert_one_line_error(proc.returncode, proc.stderr)
