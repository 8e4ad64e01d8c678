"""``veil batch`` on the command line."""

from __future__ import annotations

from pathlib import Path

from veil import batch


def test_cli_summary_and_exit_status(images, tmp_path):
    from veil.cli import main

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
