"""veil.batch chunked paths: huge images tile by tile with overlap (Zarr, TIFF, .npy)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from veil import VeilError, batch


def _box_kernel(radius: int) -> np.ndarray:
    x = np.arange(-radius, radius + 1)
    k = np.exp(-(x[:, None] ** 2 + x[None, :] ** 2) / (radius + 1.0))
    return k / k.sum()


@pytest.mark.parametrize("shape", [(70, 53), (61, 47, 3)])
def test_map_chunked_equals_in_memory(shape):
    from veil.simulate import convolve

    image = np.random.default_rng(1).random(shape)
    k = _box_kernel(6)

    def conv(b):
        return convolve(b, k, method="fft", mode="reflect", precision="double")

    whole = conv(image)
    tiled = batch.map_chunked(image, None, conv, radius=6, chunks=16)
    np.testing.assert_allclose(tiled, whole, rtol=0, atol=1e-12)
    # Too small an overlap is visibly wrong: the test can fail.
    short = batch.map_chunked(image, None, conv, radius=2, chunks=16)
    assert np.abs(short - whole).max() > 1e-4


@pytest.mark.parametrize("suffix", [".zarr", ".tif", ".npy"])
def test_map_chunked_files(tmp_path, suffix):
    import tifffile
    import zarr

    image = (np.random.default_rng(2).random((90, 75)) * 255).astype(np.uint8)
    src = tmp_path / "big.tif"
    tifffile.imwrite(src, image, tile=(32, 32))

    def box(b):
        return ndimage.uniform_filter(b, 7, mode="reflect")

    dst = tmp_path / f"out{suffix}"
    assert batch.map_chunked(src, dst, box, radius=3, chunks=32) == dst
    if suffix == ".zarr":
        got = zarr.open_array(str(dst), mode="r")[...]
    elif suffix == ".tif":
        got = tifffile.imread(dst)
        assert tifffile.TiffFile(dst).pages[0].is_tiled
    else:
        got = np.load(dst)
    assert np.array_equal(got, box(image))
    with pytest.raises(VeilError, match="already exists"):
        batch.map_chunked(src, dst, box, radius=3, chunks=32)
    # From the Zarr output back through the chunked reader.
    if suffix == ".zarr":
        again = batch.map_chunked(dst, None, box, radius=3, chunks=32)
        assert np.array_equal(again, box(box(image)))


def test_simulate_chunked_equals_simulate_weather(tmp_path):
    import tifffile

    from veil import simulate

    kw = {"pixel_angle": 0.02}  # a kernel of radius ~30: small enough for a test image
    radius = batch.kernel_radius(2.0, 0.9, **kw)
    assert radius == simulate.weather_kernel(2.0, 0.9, **kw).shape[0] // 2
    assert 8 < radius <= 48  # the chunks below (48) must hold the overlap
    image = np.random.default_rng(3).random((150, 130))
    whole = simulate.weather(image, 2.0, 0.9, precision="double", **kw)
    tiled = batch.simulate_chunked(image, None, T=2.0, q=0.9, chunks=48, precision="double",
                                   **kw)
    np.testing.assert_allclose(tiled, whole, rtol=0, atol=1e-12)
    # uint8 colour through a tiled TIFF: the same bytes as the in-memory simulation (away
    # from rounding ties, which float rounding differences of ~1e-16 cannot reach here).
    rgb = (np.random.default_rng(4).random((120, 100, 3)) * 255).astype(np.uint8)
    src = tmp_path / "in.tif"
    tifffile.imwrite(src, rgb, tile=(32, 32), photometric="rgb")
    out = batch.simulate_chunked(src, tmp_path / "out.tif", T=2.0, q=0.9, chunks=48,
                                 precision="double", **kw)
    got = tifffile.imread(out)
    ref = simulate.weather(rgb, 2.0, 0.9, precision="double", **kw)
    assert got.dtype == np.uint8 and np.abs(got.astype(int) - ref).max() <= 1
    assert np.mean(got != ref) < 1e-3


def test_restore_chunked_approximates_whole_image_restoration():
    from veil import restore, simulate

    # One operator for the whole image and every tile: with glow_scale="auto" each tile
    # would choose its own coarse glow grid (a known limit of the chunked paths).
    kw = {"pixel_angle": 0.02, "glow_scale": 1}
    f = np.random.default_rng(5).random((160, 140))
    g = simulate.weather(f, 1.5, 0.9, precision="double", **kw)
    whole = restore.unweather(g, 1.5, 0.9, balance=1e-3, precision="double", **kw)
    errs = []
    for depth in (32, 128):
        tiled = batch.restore_chunked(g, None, T=1.5, q=0.9, balance=1e-3, depth=depth,
                                      chunks=48, precision="double", **kw)
        errs.append(np.abs(tiled - whole).max())
    # Deconvolution is not local: the match improves with the overlap and is close at 4 radii.
    assert errs[1] < errs[0] and errs[1] < 1e-9
    with pytest.raises(VeilError, match="balance"):
        batch.restore_chunked(g, None, T=1.5, q=0.9, balance=0, **kw)


# --------------------------------------------------------------------------------------------
# boundary names (Dask's) and the memory estimate
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("boundary", "scipy_mode", "cval"), [
    ("reflect", "reflect", 0.0),      # Dask's reflect = SciPy's reflect = NumPy's symmetric
    ("periodic", "wrap", 0.0),
    ("nearest", "nearest", 0.0),
    ("constant", "constant", 0.0),
    ("mirror", "mirror", 0.0),        # SciPy's mirror = NumPy's reflect
    ("symmetric", "reflect", 0.0),    # NumPy's names are accepted as what they equal
    ("wrap", "wrap", 0.0),
    ("edge", "nearest", 0.0),
])
@pytest.mark.parametrize("shape", [(45, 38), (5, 40), (30, 28, 3)])
def test_boundary_names_match_scipy_modes(boundary, scipy_mode, cval, shape):
    image = np.random.default_rng(7).random(shape)
    size = (7, 7, 1) if len(shape) == 3 else 7

    def ref(b):
        return ndimage.uniform_filter(b, size, mode=scipy_mode, cval=cval)

    got = batch.map_chunked(image, None, ref, radius=3, chunks=16, boundary=boundary)
    np.testing.assert_allclose(got, ref(image), rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode", ["reflect", "nearest", "mirror", "constant"])
def test_boundary_none_leaves_the_edges_to_func(mode):
    """Exact for any edge rule that looks only near the edge (not SciPy's wrap)."""
    image = np.random.default_rng(8).random((50, 41))

    def func(b):
        return ndimage.uniform_filter(b, 7, mode=mode)

    got = batch.map_chunked(image, None, func, radius=3, chunks=16, boundary="none")
    np.testing.assert_allclose(got, func(image), rtol=0, atol=1e-12)


def test_dask_boundary_names_mean_what_dask_means():
    """The NumPy pad mode behind each name extends like dask.array.overlap of that name."""
    import dask.array as da

    image = np.arange(20.0).reshape(4, 5)
    for name in ("reflect", "periodic", "nearest"):
        ext = da.overlap.overlap(da.from_array(image, chunks=(4, 5)), depth={0: 2, 1: 2},
                                 boundary={0: name, 1: name}).compute()
        mode = batch.chunked.BOUNDARIES[name]
        assert np.array_equal(ext, np.pad(image, 2, mode=mode)), name
    for bad in ("bogus", 3):
        with pytest.raises(VeilError, match=r"boundary=.*'reflect'.*'periodic'"):
            batch.map_chunked(image, None, lambda b: b, radius=1, boundary=bad)


def test_working_memory_is_checked_before_anything_is_read(tmp_path, monkeypatch):
    image = np.zeros((300, 200))
    with pytest.raises(VeilError, match=r"working memory.*max_memory"):
        batch.map_chunked(image, None, lambda b: b, radius=4, chunks=64, max_memory="1M")
    assert batch.map_chunked(image, None, lambda b: b, radius=4, chunks=64,
                             max_memory="1G").shape == (300, 200)
    monkeypatch.setenv("VEIL_MEMORY_LIMIT", "100K")
    with pytest.raises(VeilError, match="VEIL_MEMORY_LIMIT"):
        batch.map_chunked(image, None, lambda b: b, radius=4, chunks=64)
    monkeypatch.setenv("VEIL_MEMORY_LIMIT", "off")  # disables the check
    assert batch.map_chunked(image, None, lambda b: b, radius=4, chunks=64).shape == (300, 200)
    monkeypatch.delenv("VEIL_MEMORY_LIMIT")
    # A file source is refused on its shape alone: no tile of it is read.
    src = tmp_path / "big.npy"
    np.lib.format.open_memmap(src, mode="w+", dtype=np.float32, shape=(4000, 3000))
    opened = []
    from veil.batch import chunked

    original = chunked._ChunkFile.__getitem__
    monkeypatch.setattr(chunked._ChunkFile, "__getitem__",
                        lambda self, key: opened.append(key) or original(self, key))
    with pytest.raises(VeilError, match="working memory"):
        batch.simulate_chunked(src, tmp_path / "out.npy", T=2.0, q=0.9, chunks=2048,
                               max_memory="10M", pixel_angle=0.02)
    assert not opened and not (tmp_path / "out.npy").exists()
    with pytest.raises(VeilError, match="max_memory must be"):
        batch.map_chunked(image, None, lambda b: b, radius=1, max_memory="lots")
