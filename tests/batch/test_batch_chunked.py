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

    kw = {"pixel_angle": 0.02}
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
