"""veil.batch parameters (fixed, sampled, per image) and inputs (folders, globs, lists)."""

from __future__ import annotations

from pathlib import Path

import pytest
from batch_helpers import N_IMAGES
from hypothesis import given, settings
from hypothesis import strategies as st

from veil import VeilError, batch


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32), names=st.lists(
    st.text("abcxyz/._0123", min_size=1, max_size=12), min_size=2, max_size=8, unique=True))
def test_image_params_depend_only_on_seed_and_path(seed, names):
    params = {"visibility": batch.Uniform(20, 200), "medium": "fog",
              "T": batch.LogUniform(1.5, 4), "kind": batch.Choice(("a", "b", "c"))}
    names = list({Path(n).as_posix(): n for n in names})  # "a/" and "a" are one path
    forward = {n: batch.image_params(params, seed, n) for n in names}
    backward = {n: batch.image_params(params, seed, n) for n in reversed(names)}
    assert forward == backward
    for p in forward.values():
        assert 20 <= p["visibility"] <= 200 and 1.5 <= p["T"] <= 4 and p["medium"] == "fog"
    # Different images get different draws (equal floats would be a broken seed derivation).
    assert len({p["visibility"] for p in forward.values()}) == len(names)


def test_image_params_change_with_seed():
    p = {"x": batch.Uniform(0, 1)}
    assert batch.image_params(p, 0, "a.png") != batch.image_params(p, 1, "a.png")


def test_collect_inputs_folder_glob_list(images, tmp_path):
    root, files = batch.collect_inputs(images)
    assert root == images.resolve() and len(files) == N_IMAGES
    _, globbed = batch.collect_inputs(str(images / "**" / "*.png"))
    assert globbed == files
    listing = tmp_path / "list.txt"
    rels = [f.relative_to(images).as_posix() for f in files[:5]]
    listing.write_text("# some images\n\n" + "\n".join(str(images / r) for r in rels) + "\n")
    _, listed = batch.collect_inputs(listing)
    assert listed == files[:5]
    with pytest.raises(VeilError, match="no such"):
        batch.collect_inputs(tmp_path / "missing")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(VeilError, match="no images"):
        batch.collect_inputs(tmp_path / "empty_dir")
