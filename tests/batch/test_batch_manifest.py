"""The manifest: a header record, and a file veil did not write is never touched."""

from __future__ import annotations

import json

import pytest
from batch_helpers import make_images

from veil import VeilError, batch
from veil.batch.manifest import MANIFEST_FORMAT
from veil.batch.outdir import LOCK_NAME


def test_a_new_manifest_starts_with_a_header(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 2)
    res = batch.run("test_blur", src, out, scheduler="serial", progress=False)
    first = json.loads(res.manifest.read_text().splitlines()[0])
    assert first["format"] == MANIFEST_FORMAT and first["version"] == 1
    records = batch.read_manifest(out)
    assert len(records) == 2  # the header is not an input
    assert all("format" not in r and r["status"] == "done" for r in records.values())


FOREIGN = {
    "a note": "remember to buy milk\nand eggs\n",
    "JSON lines of another program": '{"id": 1, "name": "a"}\n{"id": 2}\nlast line, no JSON',
    "records then a note": ('{"input": "img00.png", "job": "test_blur", "status": "done"}\n'
                            "my notes, no newline"),
    "binary": "\x00\x01\x02 not text",
    "whitespace": "\n\n   \n",
}


@pytest.mark.parametrize("kind", sorted(FOREIGN))
def test_a_foreign_manifest_is_refused_and_left_as_it_is(tmp_path, kind):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 2)
    out.mkdir()
    path = out / batch.MANIFEST_NAME
    path.write_bytes(FOREIGN[kind].encode("utf-8"))
    before = path.read_bytes()
    with pytest.raises(VeilError, match=r"not written by veil|damaged") as err:
        batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert "\n" not in str(err.value)
    assert path.read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == [batch.MANIFEST_NAME]  # nothing else
    assert not (out / LOCK_NAME).exists()


def test_a_symlinked_manifest_is_refused_and_its_target_untouched(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 2)
    out.mkdir()
    note = tmp_path / "note.txt"
    note.write_text("someone's note\n")
    (out / batch.MANIFEST_NAME).symlink_to(note)
    with pytest.raises(VeilError, match=r"symbolic link.*not written by veil"):
        batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert note.read_text() == "someone's note\n"
    assert (out / batch.MANIFEST_NAME).is_symlink()
    # The same for a link to a real veil manifest: veil writes only files it created.
    other = tmp_path / "other"
    batch.run("test_blur", src, other, scheduler="serial", progress=False)
    (out / batch.MANIFEST_NAME).unlink()
    (out / batch.MANIFEST_NAME).symlink_to(other / batch.MANIFEST_NAME)
    before = (other / batch.MANIFEST_NAME).read_bytes()
    with pytest.raises(VeilError, match="symbolic link"):
        batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert (other / batch.MANIFEST_NAME).read_bytes() == before


def test_a_manifest_without_header_from_an_earlier_veil_is_still_used(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 3)
    batch.run("test_blur", src, out, scheduler="serial", progress=False)
    path = out / batch.MANIFEST_NAME
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[1:]) + "\n" + '{"checksum": null, "inp')  # no header, cut
    res = batch.run("test_blur", src, out, scheduler="serial", progress=False)
    assert (res.skipped, res.done, res.failed) == (3, 0, 0)
    assert path.read_text().endswith("\n")  # the cut record was ours to trim
    assert len(batch.read_manifest(out)) == 3


def test_an_empty_manifest_file_is_taken_as_new(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    make_images(src, 2)
    out.mkdir()
    (out / batch.MANIFEST_NAME).touch()
    assert batch.run("test_blur", src, out, scheduler="serial", progress=False).done == 2


def test_read_manifest_refuses_a_foreign_file(tmp_path):
    path = tmp_path / batch.MANIFEST_NAME
    path.write_text("hello\n")
    with pytest.raises(VeilError, match="not written by veil"):
        batch.read_manifest(path)
    assert batch.read_manifest(tmp_path / "absent.jsonl") == {}
