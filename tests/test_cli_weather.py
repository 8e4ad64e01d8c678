"""Tests of ``veil simulate weather|glow``, ``veil estimate``, ``veil restore``."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from skimage import data, transform

from veil import io as vio
from veil import simulate
from veil.cli import main

PA = "0.02"


@pytest.fixture
def clear_png(tmp_path):
    img = (transform.resize(data.camera(), (64, 72), anti_aliasing=True) * 255).astype(np.uint8)
    path = tmp_path / "clear.png"
    vio.write_image(path, img)
    return path, img


def test_simulate_weather_keeps_format_and_matches_api(clear_png, tmp_path):
    src, img = clear_png
    out = tmp_path / "fog.png"
    assert main(["simulate", "weather", str(src), str(out), "--T", "2", "--q", "0.85",
                 "--pixel-angle", PA]) == 0
    got = vio.read_image(out)
    assert got.dtype == np.uint8 and got.shape == img.shape
    np.testing.assert_array_equal(got, simulate.weather(img, 2.0, 0.85, pixel_angle=0.02))
    # no overwrite without --overwrite, and the file is unchanged
    before = out.read_bytes()
    assert main(["simulate", "weather", str(src), str(out), "--T", "3", "--q", "0.85",
                 "--pixel-angle", PA]) != 0
    assert out.read_bytes() == before
    assert main(["simulate", "weather", str(src), str(out), "--T", "3", "--q", "0.85",
                 "--pixel-angle", PA, "--overwrite"]) == 0
    assert out.read_bytes() != before


def test_simulate_converts_to_the_output_suffix_and_rejects_bad_values(clear_png, tmp_path,
                                                                        capsys):
    src, img = clear_png
    for name in ("o.jpg", "o.tif", "o.webp"):
        assert main(["simulate", "weather", str(src), str(tmp_path / name), "--T", "2",
                     "--q", "0.85", "--pixel-angle", PA]) == 0
        got = vio.read_image(tmp_path / name)
        assert got.dtype == np.uint8 and got.shape[:2] == img.shape   # WebP stores gray as RGB
    assert main(["simulate", "weather", str(src), str(tmp_path / "o.xyz"), "--T", "2",
                 "--q", "0.85"]) != 0
    assert "suffix" in capsys.readouterr().err
    assert main(["simulate", "weather", str(src), str(tmp_path / "o.png"), "--T", "2",
                 "--q", "1.5", "--pixel-angle", PA]) != 0
    err = capsys.readouterr().err
    assert "--q 1.5" in err and "Traceback" not in err
    assert not (tmp_path / "o.png").exists()


def test_glow_with_lights(tmp_path):
    img = np.full((48, 48), 10, np.uint8)
    img[24, 24] = 255
    src, out = tmp_path / "night.png", tmp_path / "glow.png"
    vio.write_image(src, img)
    assert main(["simulate", "glow", str(src), str(out), "--T", "2", "--q", "0.9",
                 "--pixel-angle", PA, "--light", "24,24", "--gain", "4"]) == 0
    got = vio.read_image(out)
    assert got[24, 28] > 10 and got[2, 2] == 10
    assert main(["simulate", "glow", str(src), str(tmp_path / "g2.png"), "--T", "2",
                 "--q", "0.9", "--light", "24"]) != 0


def test_estimate_json_and_csv(clear_png, tmp_path, capsys):
    _, img = clear_png
    f = img / 255.0
    a, b = tmp_path / "a.tif", tmp_path / "b.tif"
    vio.write_image(a, simulate.weather(f, 3.0, 0.85, pixel_angle=0.02).astype(np.float32))
    vio.write_image(b, simulate.weather(f, 1.5, 0.9, pixel_angle=0.02).astype(np.float32))
    capsys.readouterr()
    assert main(["estimate", str(a), str(b), "--pixel-angle", PA]) == 0
    doc = json.loads(capsys.readouterr().out)
    row = doc[0]
    assert abs(row["T1"] - 3.0) < 0.3 and abs(row["q2"] - 0.9) < 0.03
    assert isinstance(row["determined"], bool)
    assert main(["estimate", str(a), str(b), "--pixel-angle", PA, "--format", "csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(rows) == 1 and float(rows[0]["T1"]) == pytest.approx(row["T1"])


def test_restore_roundtrip(clear_png, tmp_path):
    _, img = clear_png
    foggy = simulate.weather(img, 2.0, 0.9, pixel_angle=0.02)
    src, out = tmp_path / "fog.png", tmp_path / "restored.png"
    vio.write_image(src, foggy)
    assert main(["restore", str(src), str(out), "--T", "2", "--q", "0.9",
                 "--pixel-angle", PA]) == 0
    got = vio.read_image(out).astype(float)
    assert np.abs(got - img).mean() < 0.5 * np.abs(foggy.astype(float) - img).mean()
    assert main(["restore", str(src), str(tmp_path / "x.png")]) != 0  # needs --T/--q


def test_help_has_examples():
    from click.testing import CliRunner

    from veil.cli import cli

    for args in (["simulate", "weather"], ["simulate", "glow"], ["estimate"], ["restore"]):
        res = CliRunner().invoke(cli, [*args, "--help"])
        assert res.exit_code == 0 and "Examples" in res.output


def test_glow_help_example_mixed_lights(tmp_path):
    """The documented ``--light 120,340 --light 80,20,5.0`` (positions scaled down)."""
    img = np.full((48, 48), 10, np.uint8)
    img[24, 24] = 255
    src = tmp_path / "night.png"
    vio.write_image(src, img)
    both, only2, only3 = (tmp_path / n for n in ("both.png", "two.png", "three.png"))
    base = ["--T", "2", "--q", "0.9", "--pixel-angle", PA, "--gain", "4"]
    assert main(["simulate", "glow", str(src), str(both), *base, "--light", "24,24",
                 "--light", "8,10,1.0"]) == 0
    assert main(["simulate", "glow", str(src), str(only2), *base, "--light", "24,24"]) == 0
    assert main(["simulate", "glow", str(src), str(only3), *base, "--light", "8,10,1.0"]) == 0
    got, a, b = (vio.read_image(p).astype(int) for p in (both, only2, only3))
    # linear in the lights: both = only2 + only3 - image (up to rounding)
    assert np.abs(got - (a + b - img)).max() <= 1
    assert got[24, 28] > 10 and got[8, 14] > 10


def test_sixteen_bit_colour_in_sixteen_bit_out(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 65535, (40, 44, 3)).astype(np.uint16)
    for suffix in (".png", ".tif"):
        src, out = tmp_path / f"in{suffix}", tmp_path / f"out{suffix}"
        vio.write_image(src, img)
        assert main(["simulate", "weather", str(src), str(out), "--T", "1", "--q", "0.9",
                     "--pixel-angle", PA]) == 0
        got = vio.read_image(out)
        assert got.dtype == np.uint16 and got.shape == img.shape
        np.testing.assert_array_equal(got, simulate.weather(img, 1.0, 0.9, pixel_angle=0.02))


def test_errors_name_cli_options(clear_png, tmp_path, capsys):
    src, _ = clear_png
    assert main(["simulate", "weather", str(src), str(tmp_path / "o.png"), "--T", "2",
                 "--q", "0.9", "--model", "nn", "--form", "separable", "--pixel-angle",
                 PA]) != 0
    err = capsys.readouterr().err
    assert "--form radial" in err and "form=" not in err and "model=" not in err
    assert main(["simulate", "weather", str(src), str(tmp_path / "o.png"), "--T", "1",
                 "--q", "0", "--pixel-angle", PA]) != 0
    err = capsys.readouterr().err
    assert "--q 0" in err and "q=" not in err


def test_estimate_drives_a_progress_counter(clear_png, monkeypatch):
    """`veil estimate` hands the fit a progress callback (a tqdm counter on a terminal)."""
    from veil import estimate
    from veil.cli import _common

    src, _ = clear_png
    seen = {}
    real = estimate.from_pair

    def spy(*args, **kwargs):
        seen["progress"] = kwargs.get("progress")
        return real(*args, **{**kwargs, "progress": kwargs["progress"]})

    monkeypatch.setattr(estimate, "from_pair", spy)
    assert main(["estimate", str(src), str(src), "--pixel-angle", PA, "--format", "json"]) == 0
    assert callable(seen["progress"])
    with _common.fit_progress("test", disable=True) as step:
        step(3)
        step(7)
