"""Tests of veil.report and the `veil report` command."""

from __future__ import annotations

import io
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from veil import VeilError
from veil.cli import main
from veil.io import write_image
from veil.report import SECTIONS, ReportWarning, build_report
from veil.report._context import optional_import
from veil.report._inputs import section_inputs


def _scene(h: int = 40, w: int = 56, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([xx / w, yy / h, 0.5 + 0.4 * np.cos(xx / 5.0)], axis=-1)
    return (np.clip(base + 0.05 * rng.standard_normal(base.shape), 0, 1) * 255
            ).astype(np.uint8)


@pytest.fixture
def messy_folder(tmp_path: Path) -> Path:
    """Two good images, a text file, a truncated PNG, an empty JPEG and a folder named
    like an image (tests run as root, where chmod 000 does not stop reads)."""
    d = tmp_path / "in"
    d.mkdir()
    write_image(d / "a_good.png", _scene())
    write_image(d / "b_gray.png", _scene(seed=1)[..., 0])
    (d / "notes.txt").write_text("not an image\n")
    full = (d / "a_good.png").read_bytes()
    (d / "truncated.png").write_bytes(full[: len(full) // 3])
    (d / "empty.jpg").write_bytes(b"")
    (d / "folder.png").mkdir()
    (d / ".hidden.png").write_bytes(b"ignored: hidden files are skipped")
    return d


def test_cli_reports_each_problem_on_one_line_and_writes_the_rest(
        messy_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "rep"
    # only the cheap sections: this test is about inputs, not the science
    import veil.report as rep

    monkeypatch.setattr(rep, "SECTIONS", tuple(s for s in SECTIONS if s[0] == "inputs"))
    rc = main(["report", str(messy_folder), "--out", str(out), "--quick"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    problems = [ln for ln in captured.err.splitlines() if ln.startswith("veil report: ")
                and "warning" not in ln]
    bad = ["notes.txt", "truncated.png", "empty.jpg", "folder.png"]
    for name in bad:
        lines = [ln for ln in problems if name in ln]
        assert len(lines) == 1, (name, problems)
    assert len(problems) == len(bad), problems
    assert ".hidden" not in captured.err
    assert (out / "index.html").is_file()
    assert str(out / "index.html") in captured.out
    page = (out / "index.html").read_text(encoding="utf-8")
    for name in bad:
        assert name in page  # listed in the page's problem section too
    summary = json.loads((out / "report.json").read_text())
    assert [i["name"] for i in summary["images"]] == ["a_good", "b_gray"]
    assert len(summary["failed"]) == 4
    assert (out / "assets" / "input_a_good.png").is_file()
    assert (out / "assets" / "input_b_gray.png").is_file()


def test_cli_fails_only_when_nothing_can_be_read(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "bad"
    d.mkdir()
    (d / "x.txt").write_text("x")
    (d / "y.png").write_bytes(b"\x89PNG\r\n\x1a\nnope")
    out = tmp_path / "rep"
    rc = main(["report", str(d), str(tmp_path / "missing.png"), "--out", str(out),
               "--quick"])
    err = capsys.readouterr().err
    assert rc != 0
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 4, err  # 3 + the verdict
    assert "x.txt" in err and "y.png" in err and "missing.png" in err
    assert "none of the 3 input(s)" in err
    assert not (out / "index.html").exists()


def test_refuses_to_overwrite_without_flag(tmp_path: Path) -> None:
    img = {"s": _scene()}
    out = tmp_path / "r"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReportWarning)
        build_report(img, out, quick=True, progress=False, sections=["inputs"])
        with pytest.raises(VeilError, match="overwrite"):
            build_report(img, out, quick=True, progress=False, sections=["inputs"])
        res = build_report(img, out, quick=True, progress=False, sections=["inputs"],
                           overwrite=True)
    assert res.index.is_file()
    assert main(["report", "--out", str(out), "--quick"]) != 0


def test_unknown_section_and_bad_arrays(tmp_path: Path) -> None:
    with pytest.raises(VeilError, match="sections"):
        build_report({"s": _scene()}, tmp_path / "a", sections=["nope"], progress=False)
    log = io.StringIO()
    with pytest.raises(VeilError, match="none of the 2"):
        build_report({"nan": np.full((40, 40), np.nan), "tiny": np.ones((10, 10))},
                     tmp_path / "b", progress=False, log=log)
    lines = log.getvalue().splitlines()
    assert len(lines) == 2
    assert "nan" in lines[0] and "non-finite" in lines[0]
    assert "tiny" in lines[1] and "at least 16 pixels" in lines[1]
    # a single bad input: its problem is the error itself, nothing else is printed
    log = io.StringIO()
    with pytest.raises(VeilError, match=r"tiny.*at least 16 pixels.*no report written"):
        build_report({"tiny": np.ones((10, 10))}, tmp_path / "c", progress=False, log=log)
    assert log.getvalue() == ""
    assert not (tmp_path / "c").exists()


def test_missing_module_gives_visible_note_and_warning(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch
                                                       ) -> None:
    import veil.report as rep

    def broken(_ctx: object) -> str:
        raise ZeroDivisionError("boom")

    def absent(_ctx: object) -> str:
        return optional_import("no_such_module_xyz") and ""

    monkeypatch.setattr(rep, "SECTIONS", (
        ("inputs", "Images", section_inputs),
        ("absent", "Absent", absent),
        ("broken", "Broken", broken),
    ))
    with pytest.warns(ReportWarning) as rec:
        res = rep.build_report({"s": _scene()}, tmp_path / "r", quick=True, progress=False)
    msgs = [str(w.message) for w in rec]
    assert any("absent" in m and "unavailable" in m for m in msgs)
    assert any("broken" in m and "ZeroDivisionError" in m for m in msgs)
    status = {s.key: s.status for s in res.sections}
    assert status == {"inputs": "ok", "absent": "unavailable", "broken": "failed",
                      "timings": "ok"}
    assert not res.ok
    page = res.index.read_text(encoding="utf-8")
    assert page.count("section unavailable:") == 2
    assert "no_such_module_xyz is not installed" in page


def test_page_is_static_and_links_resolve(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReportWarning)
        res = build_report({"a <b>": _scene(), "b": _scene(seed=3)[..., 1]}, tmp_path / "r",
                           quick=True, progress=False, sections=["inputs", "descriptors"])
    page = res.index.read_text(encoding="utf-8")
    assert "<script" not in page
    assert "a <b>" not in page  # names are escaped (and slugged for file names)
    assert not re.search(r"(src|href)=\"(https?:|//|/)", page)
    refs = re.findall(r'(?:src|href)="(?!data:)([^"#][^"]*)"', page)
    assert refs
    for ref in refs:
        assert (res.out_dir / ref).is_file(), ref
    # well-formed: every element closed in order (void elements aside)
    from html.parser import HTMLParser

    class Balance(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.stack: list[str] = []
            self.errors: list[str] = []

        def handle_starttag(self, tag: str, _attrs: object) -> None:
            if tag not in {"meta", "link", "img", "br", "hr"}:
                self.stack.append(tag)

        def handle_endtag(self, tag: str) -> None:
            if self.stack and self.stack[-1] == tag:
                self.stack.pop()
            else:
                self.errors.append(f"</{tag}> at {self.getpos()} inside {self.stack[-3:]}")

    checker = Balance()
    checker.feed(page)
    assert not checker.errors and not checker.stack, (checker.errors, checker.stack)
    keys = [s.key for s in res.sections]
    assert keys == ["inputs", "descriptors", "timings"]
    assert set(res.timings) >= {"reading_inputs", "inputs", "total"}
    summary = json.loads((res.out_dir / "report.json").read_text())
    assert [s["key"] for s in summary["sections"]] == keys
    assert [i["name"] for i in summary["images"]] == ["a-b", "b"]


def test_help_shows_examples(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", "--help"]) == 0
    out = capsys.readouterr().out
    assert "Examples:" in out and "veil report" in out and "--quick" in out


def test_demo_prints_the_table_then_writes_the_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import veil.report as rep

    monkeypatch.setattr(rep, "SECTIONS", tuple(s for s in SECTIONS
                                               if s[0] in ("inputs", "descriptors")))
    out = tmp_path / "demo"
    for _ in range(2):  # the second run replaces the demo's own report
        assert main(["demo", "--quick", "--size", "32", "--out", str(out)]) == 0
        text = capsys.readouterr().out
        assert "k(13,3)" in text and "arg Z(2,1)" in text  # the descriptor table
        assert text.index("k(13,3)") < text.index("report:")
        assert f"report: {out / 'index.html'}" in text
    assert (out / "index.html").is_file()
    summary = json.loads((out / "report.json").read_text())
    assert summary["images"][0]["name"] == "motorcycle"  # the bundled defaults
    assert main(["demo", "--no-report", "--size", "32", "--out",
                 str(tmp_path / "none")]) == 0
    assert not (tmp_path / "none").exists()


def test_media_gallery_covers_every_preset(tmp_path: Path) -> None:
    from veil import media
    from veil.report._optics import distinct_presets

    imgs = {"a": _scene(48, 64), "b": _scene(40, 40, seed=5)}
    res = build_report(imgs, tmp_path / "r", quick=True, progress=False,
                       sections=["media"])
    assert {s.key: s.status for s in res.sections}["media"] == "ok", res.sections
    presets = distinct_presets()
    # aliases (same parameters under two names) are shown once and named in the table
    assert {n for n, _, _ in presets} <= set(media.PRESETS)
    assert sum(1 + len(a) for _, _, a in presets) == len(media.PRESETS)
    import csv as _csv

    with open(res.out_dir / "assets" / "media_gallery.csv", encoding="utf-8") as fh:
        rows = list(_csv.DictReader(fh))
    assert {(r["image"], r["preset"]) for r in rows} == {
        (i, n) for i in ("a", "b") for n, _, _ in presets}
    for i in ("a", "b"):
        for n, _, _ in presets:
            assert (res.out_dir / "assets" / f"medium_{i}_{n.lower()}.png").is_file()
    # clear air over 100 m changes almost nothing; dense fog hides the scene
    psnr = {(r["image"], r["preset"]): float(r["psnr_db"]) for r in rows}
    assert psnr["a", "clear"] > 30.0
    assert psnr["a", "dense_fog"] < psnr["a", "clear"] - 10.0


def test_restoration_with_the_true_medium_beats_the_degraded_image(tmp_path: Path) -> None:
    res = build_report({"a": _scene(48, 64)}, tmp_path / "r", quick=True, progress=False,
                       sections=["restoration"])
    assert {s.key: s.status for s in res.sections}["restoration"] == "ok", res.sections
    summary = json.loads((res.out_dir / "report.json").read_text())["results"]
    med = {r["result"]: r for r in summary["media_restoration"]}
    assert {"degraded", "dark channel prior"} <= set(med)
    # same depth and medium as the simulation: the inversion must recover much of the scene
    known = med["veil, known medium + depth"]
    assert known["psnr_db"] > med["degraded"]["psnr_db"] + 3.0
    assert known["ssim"] > med["degraded"]["ssim"]
    dec = {r["result"]: r for r in summary["deconvolution"]}
    assert dec["Wiener"]["psnr_db"] > dec["degraded"]["psnr_db"]
