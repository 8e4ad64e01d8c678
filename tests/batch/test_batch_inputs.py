"""Inputs: dangling links and unsupported formats are reported, never dropped silently."""

from __future__ import annotations

import pytest
from batch_helpers import make_images

from veil import VeilError, batch


def _with_dangling_and_gif(src):
    make_images(src, 3)
    (src / "gone.png").symlink_to(src / "deleted.png")
    (src / "anim.gif").write_bytes(b"GIF89a" + bytes(20))
    (src / "notes.txt").write_text("not an image: passed over\n")


def test_folder_lists_dangling_links_and_unsupported_images(tmp_path):
    src = tmp_path / "in"
    _with_dangling_and_gif(src)
    root, files = batch.collect_inputs(src)
    names = sorted(f.relative_to(root).as_posix() for f in files)
    assert names == ["a/img00.png", "anim.gif", "b/c/img01.png", "gone.png", "img02.png"]


@pytest.mark.parametrize("how", ["folder", "glob", "list"])
def test_dangling_links_and_gifs_fail_with_their_reason(tmp_path, how):
    src = tmp_path / "in"
    _with_dangling_and_gif(src)
    if how == "folder":
        inputs = src
    elif how == "glob":
        inputs = str(src / "*.*")
    else:
        inputs = tmp_path / "list.txt"
        inputs.write_text("in/img02.png\nin/gone.png\nin/anim.gif\n")
    res = batch.run("test_blur", inputs, tmp_path / "out", scheduler="serial", progress=False)
    failed = dict(res.failures)
    assert set(failed) == {"gone.png", "anim.gif"}
    assert "dangling symbolic link" in failed["gone.png"]
    assert "unsupported image suffix '.gif'" in failed["anim.gif"]
    assert "utf-8" not in failed["anim.gif"]
    assert res.done == (3 if how == "folder" else 1)


def test_a_single_unsupported_or_dangling_input_is_named(tmp_path):
    gif = tmp_path / "anim.gif"
    gif.write_bytes(b"GIF89a" + bytes(20))
    with pytest.raises(VeilError, match=r"unsupported image suffix '\.gif'; accepted: \.png"):
        batch.collect_inputs(gif)
    blob = tmp_path / "data.bin"
    blob.write_bytes(bytes(range(256)))
    with pytest.raises(VeilError, match=r"neither an image.*nor a text list file"):
        batch.collect_inputs(blob)
    link = tmp_path / "gone.png"
    link.symlink_to(tmp_path / "deleted.png")
    with pytest.raises(VeilError, match="dangling symbolic link"):
        batch.collect_inputs(link)


def test_a_symlinked_input_keeps_its_own_name(tmp_path):
    (f,) = make_images(tmp_path / "store", 1)
    photos = tmp_path / "photos"
    photos.mkdir()
    (photos / "alias.png").symlink_to(f)
    root, files = batch.collect_inputs(str(photos / "*.png"))
    assert root == photos.resolve() and [p.name for p in files] == ["alias.png"]
    res = batch.run("test_blur", [photos / "alias.png"], tmp_path / "out", scheduler="serial",
                    progress=False)
    assert res.done == 1 and (tmp_path / "out" / "alias.png").is_file()
