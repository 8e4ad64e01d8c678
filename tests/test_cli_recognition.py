"""``veil describe`` / ``veil match`` on temporary files, errors included."""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from veil import degrade
from veil.cli import main
from veil.io import read_image, to_gray
from veil.matching import Descriptor, describe

NAMES = ["moon", "camera", "coins", "page", "clock"]


@pytest.fixture
def files(tmp_path):
    import skimage.data

    db = tmp_path / "db"
    db.mkdir()
    for n in NAMES:
        Image.fromarray(getattr(skimage.data, n)()[::6, ::6]).save(db / f"{n}.png")
    coins = skimage.data.coins()[::6, ::6]
    q = tmp_path / "query_coins.png"
    Image.fromarray(np.clip(degrade.contrast(coins, 0.6), 0, 255).astype(np.uint8)).save(q)
    rgb = skimage.data.astronaut()[::8, ::8]
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    (tmp_path / "bad.png").write_text("not an image")
    (tmp_path / "empty").mkdir()
    return tmp_path


def run(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_describe_csv_round_trip(files, capsys):
    out = files / "f.csv"
    rc, _, err = run(capsys, "describe", files / "db", "--output", out, "-q")
    assert rc == 0, err
    df = pd.read_csv(out)
    assert list(df["file"]) == sorted(str(files / "db" / f"{n}.png") for n in NAMES)
    assert list(df.columns[3:]) == list(Descriptor("central").feature_names)
    ref = describe([read_image(f, as_gray=True) for f in df["file"]], "central")
    np.testing.assert_allclose(df.iloc[:, 3:].to_numpy(), ref, rtol=1e-12)


def test_describe_orders_forms_and_json(files, capsys):
    img = files / "db" / "moon.png"
    rc, a, _ = run(capsys, "describe", "--orders", "6,3", "4,3", img, "--format", "json")
    assert rc == 0
    rc, b, _ = run(capsys, "describe", img, "--orders", "6,3 4,3", "--format", "json")
    rc2, c, _ = run(capsys, "describe", img, "--orders", "6,3", "--orders", "4,3",
                    "--format", "json")
    assert rc == rc2 == 0
    ra, rb, rc_ = (json.loads(t)[0] for t in (a, b, c))
    assert ra == rb == rc_
    assert set(ra) == {"file", "family", "n", "P(6,3)", "P(4,3)"}
    rc, _, err = run(capsys, "describe", img, "--orders", "6;x")
    assert rc != 0 and "not an order pair" in err


def test_colour_is_converted_to_luminance(files, capsys):
    rc, out, _ = run(capsys, "describe", files / "rgb.png", "--descriptor", "hu",
                     "--format", "json")
    assert rc == 0
    got = [v for k, v in json.loads(out)[0].items() if k.startswith("hu")]
    rgb = np.asarray(Image.open(files / "rgb.png"))
    np.testing.assert_allclose(got, describe(to_gray(rgb), "hu")[0], rtol=1e-10)


@pytest.mark.parametrize("family", ["central", "complex", "blur_ratio"])
def test_match_with_a_folder_and_with_feature_files(files, capsys, family):
    rc, by_dir, err = run(capsys, "match", files / "query_coins.png", "--db", files / "db",
                          "--top", 2, "--descriptor", family)
    assert rc == 0, err
    rows = pd.read_csv(io.StringIO(by_dir))
    assert rows["match"].iloc[0].endswith("coins.png")
    assert list(rows["rank"]) == [1, 2]
    for fmt in ("csv", "json"):
        feat = files / f"features.{fmt}"
        run(capsys, "describe", files / "db", "--descriptor", family, "-o", feat, "-q")
        rc, by_file, err = run(capsys, "match", files / "query_coins.png", "--db", feat,
                               "--top", 2)
        assert rc == 0, err
        assert by_file == by_dir


def test_match_json_output_file(files, capsys):
    out = files / "m.json"
    rc, _, _ = run(capsys, "match", files / "query_coins.png", files / "db" / "moon.png",
                   "--db", files / "db", "-o", out)
    assert rc == 0
    res = json.loads(out.read_text())
    assert [r["match"].rsplit("/", 1)[-1] for r in res] == ["coins.png", "moon.png"]
    assert res[1]["distance"] == 0.0


def test_per_file_errors_one_line_each(files, capsys):
    out = files / "never.csv"
    rc, stdout, err = run(capsys, "describe", files / "bad.png", files / "missing.png",
                          files / "empty", files / "db" / "moon.png", "-o", out)
    assert rc != 0 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 4
    assert any("bad.png: not a readable image" in ln for ln in lines)
    assert any("missing.png: no such file" in ln for ln in lines)
    assert any("folder has no image files" in ln for ln in lines)
    assert "3 problem(s)" in lines[-1]
    assert not out.exists()
    assert "Traceback" not in err


def test_match_errors(files, capsys):
    rc, _, err = run(capsys, "match", files / "query_coins.png", "--db", files / "nope")
    assert rc != 0 and "no such file or folder" in err
    rc, _, err = run(capsys, "match", files / "query_coins.png", "--db", files / "empty")
    assert rc != 0 and "no image files" in err
    rc, _, err = run(capsys, "match", files / "query_coins.png", "--db", files / "db",
                     "--top", 99)
    assert rc != 0 and "--top 99 is out of range" in err
    rc, _, err = run(capsys, "match", files / "query_coins.png", "--db", files / "bad.png")
    assert rc != 0 and "not a feature file" in err
    feat = files / "f.csv"
    run(capsys, "describe", files / "db", "-o", feat, "-q")
    rc, _, err = run(capsys, "match", files / "query_coins.png", "--db", feat,
                     "--descriptor", "hu")
    assert rc != 0 and "holds central features" in err
    rc, _, err = run(capsys, "match", "--db", files / "db")
    assert rc != 0 and "no queries" in err


def test_no_overwrite_without_flag(files, capsys):
    out = files / "f.csv"
    out.write_text("keep")
    rc, _, err = run(capsys, "describe", files / "db", "-o", out)
    assert rc != 0 and "already exists" in err and out.read_text() == "keep"
    rc, _, _ = run(capsys, "describe", files / "db", "-o", out, "--overwrite", "-q")
    assert rc == 0 and out.read_text().startswith("file,family,n")


def test_help_shows_examples(capsys):
    for cmd in ("describe", "match"):
        rc, out, _ = run(capsys, cmd, "--help")
        assert rc == 0 and "Examples:" in out and f"veil {cmd}" in out


def test_cli_family_choices_are_the_matching_families():
    from veil.cli import recognition
    from veil.matching import FAMILIES

    assert recognition._FAMILIES == list(FAMILIES)
