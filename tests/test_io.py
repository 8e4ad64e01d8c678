"""Image files: native dtypes, atomic writes, no silent overwrite, clear errors."""

import os
import stat
import struct
import zlib

import numpy as np
import pytest
import tifffile
from PIL import Image

from veil import VeilError, _png
from veil.io import atomic_write, convert_for, read_image, to_gray, write_image


@pytest.mark.parametrize(
    ("suffix", "dtype", "shape"),
    [
        (".png", np.uint8, (8, 9)),
        (".png", np.uint8, (8, 9, 3)),
        (".png", np.uint16, (8, 9)),
        (".tif", np.uint16, (8, 9, 3)),
        (".tif", np.float32, (8, 9)),
        (".npy", np.float64, (8, 9, 3)),
        (".bmp", np.uint8, (8, 9, 3)),
    ],
)
def test_round_trip_lossless(tmp_path, suffix, dtype, shape):
    rng = np.random.default_rng(0)
    if np.dtype(dtype).kind == "f":
        img = rng.random(shape).astype(dtype)
    else:
        img = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    path = tmp_path / f"a{suffix}"
    write_image(path, img)
    back = read_image(path)
    assert back.dtype == img.dtype
    np.testing.assert_array_equal(back, img)


def test_no_overwrite_without_flag(tmp_path):
    path = tmp_path / "a.png"
    write_image(path, np.zeros((4, 4), np.uint8))
    with pytest.raises(VeilError, match="already exists"):
        write_image(path, np.ones((4, 4), np.uint8))
    np.testing.assert_array_equal(read_image(path), 0)
    write_image(path, np.ones((4, 4), np.uint8), overwrite=True)
    np.testing.assert_array_equal(read_image(path), 1)


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(VeilError, match="8-bit"):
        write_image(tmp_path / "a.png", np.zeros((4, 4), np.float64))
    assert os.listdir(tmp_path) == []


def test_rejects_nonfinite_and_unknown_suffix(tmp_path):
    with pytest.raises(VeilError, match="non-finite"):
        write_image(tmp_path / "a.npy", np.full((2, 2), np.nan))
    with pytest.raises(VeilError, match="suffix"):
        write_image(tmp_path / "a.xyz", np.zeros((2, 2), np.uint8))


def test_read_errors(tmp_path):
    with pytest.raises(VeilError, match="no such file"):
        read_image(tmp_path / "missing.png")
    with pytest.raises(VeilError, match="folder"):
        read_image(tmp_path)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(VeilError, match="not a readable image"):
        read_image(bad)
    big = tmp_path / "big.png"
    write_image(big, np.zeros((20, 20), np.uint8))
    with pytest.raises(VeilError, match="max_pixels"):
        read_image(big, max_pixels=100)


def test_gray_conversion():
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 1] = 255
    np.testing.assert_allclose(to_gray(rgb), 0.7154)
    rgba = np.concatenate([rgb, np.zeros((2, 2, 1), np.uint8)], axis=-1)
    np.testing.assert_allclose(to_gray(rgba), 0.7154)
    with pytest.raises(VeilError, match="channels"):
        to_gray(np.zeros((2, 2, 5)))


def test_read_as_gray(tmp_path):
    path = tmp_path / "c.png"
    write_image(path, np.full((3, 3, 3), 255, np.uint8))
    np.testing.assert_allclose(read_image(path, as_gray=True), 1.0)


# --------------------------------------------------------------------------------------------
# modes, bit depths, layouts, guards
# --------------------------------------------------------------------------------------------



@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_written_files_get_the_umask_mode(tmp_path, umask):
    old = os.umask(umask)
    try:
        paths = [write_image(tmp_path / f"a{s}", np.zeros((4, 4), np.uint8))
                 for s in (".png", ".tif", ".npy", ".jpg")]
        paths.append(atomic_write(tmp_path / "t.txt", lambda tmp: open(tmp, "w").write("x")))
        # a writer that replaces the temporary file keeps the mode too
        def recreate(tmp):
            os.unlink(tmp)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT, 0o600)
            os.close(fd)
        paths.append(atomic_write(tmp_path / "r.bin", recreate))
    finally:
        os.umask(old)
    for p in paths:
        assert stat.S_IMODE(os.stat(p).st_mode) == 0o666 & ~umask, p
    assert sorted(os.listdir(tmp_path)) == sorted(p.name for p in paths)   # no temp left


LAYOUTS = [(8, 9), (8, 9, 2), (8, 9, 3), (8, 9, 4)]


@pytest.mark.parametrize("shape", LAYOUTS)
@pytest.mark.parametrize("suffix", [".png", ".tif"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_every_layout_round_trips_in_its_bit_depth(tmp_path, shape, suffix, dtype):
    rng = np.random.default_rng(1)
    img = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    path = write_image(tmp_path / f"a{suffix}", img)
    back = read_image(path)
    assert back.dtype == img.dtype and back.shape == img.shape
    np.testing.assert_array_equal(back, img)


def test_16bit_colour_png_is_a_valid_png_for_other_readers(tmp_path):
    img = np.arange(6 * 7 * 3, dtype=np.uint16).reshape(6, 7, 3) * 1000
    path = write_image(tmp_path / "c.png", img)
    with Image.open(path) as im:     # Pillow reads it (as 8-bit), so the file is well formed
        assert im.size == (7, 6) and im.mode == "RGB"
    cv2 = pytest.importorskip("cv2")
    np.testing.assert_array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED)[..., ::-1], img)


def test_16bit_png_from_other_writers_all_filters(tmp_path):
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(2)
    for channels in (3, 4):
        img = rng.integers(0, 65536, (23, 31, channels)).astype(np.uint16)
        img[:8] = img[:1]    # smooth rows: the encoder mixes filter types
        path = str(tmp_path / f"cv{channels}.png")
        order = [2, 1, 0, 3][:channels]
        cv2.imwrite(path, img[..., order])
        np.testing.assert_array_equal(read_image(path), img)


def test_16bit_interlaced_png(tmp_path):
    """Adam7 passes, each stored unfiltered, decode to the image."""
    rng = np.random.default_rng(3)
    img = rng.integers(0, 65536, (11, 13, 3)).astype(np.uint16)
    raw = b""
    for r0, c0, dr, dc in _png.ADAM7:
        sub = img[r0::dr, c0::dc]
        if sub.size == 0:
            continue
        rows = sub.astype(">u2").reshape(sub.shape[0], -1).view(np.uint8)
        raw += np.concatenate([np.zeros((len(rows), 1), np.uint8), rows], axis=1).tobytes()

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    data = (_png.SIGNATURE + chunk(b"IHDR", struct.pack(">IIBBBBB", 13, 11, 16, 2, 0, 0, 1))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    path = tmp_path / "i.png"
    path.write_bytes(data)
    np.testing.assert_array_equal(read_image(path), img)


def test_paeth_and_average_filters_decode():
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (5, 6, 2)).astype(np.uint8)   # as bytes, bpp = 2
    h, w, bpp = img.shape
    a = np.zeros((h + 1, w + 1, bpp), np.int32)
    a[1:, 1:] = img
    rows = []
    for r in range(h):
        kind = 3 + r % 2           # Average, Paeth
        left, up, ul = a[r + 1, :-1], a[r, 1:], a[r, :-1]
        if kind == 3:
            pred = (left + up) >> 1
        else:
            p = left + up - ul
            pa, pb, pc = abs(p - left), abs(p - up), abs(p - ul)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, ul))
        rows.append(np.concatenate([[kind], ((img[r] - pred) & 255).ravel()]))
    got = _png._unfilter(np.array(rows, np.uint8), h, w, bpp)
    np.testing.assert_array_equal(got, img)


def test_one_bit_and_bool_images_are_8bit(tmp_path):
    mask = np.zeros((10, 12), bool)
    mask[2:5, 3:9] = True
    Image.fromarray(mask).save(tmp_path / "one.png")
    got = read_image(tmp_path / "one.png")
    assert got.dtype == np.uint8 and set(np.unique(got)) == {0, 255}
    tifffile.imwrite(tmp_path / "one.tif", mask)
    assert read_image(tmp_path / "one.tif").dtype == np.uint8
    for suffix in (".png", ".jpg", ".tif", ".bmp"):
        path = write_image(tmp_path / f"w{suffix}", mask)       # bool results can be written
        assert read_image(path).dtype == np.uint8


def test_tiff_planar_and_multipage(tmp_path):
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 65535, (40, 50, 3)).astype(np.uint16)
    tifffile.imwrite(tmp_path / "planar.tif", np.moveaxis(rgb, -1, 0), photometric="rgb",
                     planarconfig="separate")
    np.testing.assert_array_equal(read_image(tmp_path / "planar.tif"), rgb)
    stack = rng.integers(0, 255, (5, 40, 50)).astype(np.uint8)
    tifffile.imwrite(tmp_path / "stack.tif", stack)
    np.testing.assert_array_equal(read_image(tmp_path / "stack.tif"), stack[0])
    np.testing.assert_array_equal(read_image(tmp_path / "stack.tif", page=4), stack[4])
    with pytest.raises(VeilError, match="page=5 is out of range"):
        read_image(tmp_path / "stack.tif", page=5)
    colour = rng.integers(0, 255, (3, 40, 50, 3)).astype(np.uint8)
    tifffile.imwrite(tmp_path / "cstack.tif", colour, photometric="rgb")
    np.testing.assert_array_equal(read_image(tmp_path / "cstack.tif", page=2), colour[2])
    hyper = rng.integers(0, 65535, (2, 3, 40, 50)).astype(np.uint16)
    tifffile.imwrite(tmp_path / "ij.tif", hyper, imagej=True, metadata={"axes": "TCYX"})
    np.testing.assert_array_equal(read_image(tmp_path / "ij.tif", page=1),
                                  np.moveaxis(hyper[1], 0, -1))
    with tifffile.TiffWriter(tmp_path / "two.tif") as tw:
        tw.write(stack[0])
        tw.write(rgb)
    np.testing.assert_array_equal(read_image(tmp_path / "two.tif", page=1), rgb)


def test_size_guard_counts_samples_and_bytes_before_decoding(tmp_path):
    # 3 x 40 x 50 planar: the first two dimensions (3 x 40) are not the pixels
    tifffile.imwrite(tmp_path / "p.tif", np.zeros((3, 40, 50), np.uint16), photometric="rgb",
                     planarconfig="separate")
    with pytest.raises(VeilError, match="max_pixels"):
        read_image(tmp_path / "p.tif", max_pixels=1999)
    assert read_image(tmp_path / "p.tif", max_pixels=2000).shape == (40, 50, 3)
    with pytest.raises(VeilError, match="max_bytes"):
        read_image(tmp_path / "p.tif", max_bytes=40 * 50 * 3 * 2 - 1)
    # a PNG bomb: tiny file, huge header; refused from the header (no decoding)
    rgba16 = _png.encode(np.zeros((1, 1, 4), np.uint16))
    ihdr = struct.pack(">IIBBBBB", 15000, 15000, 16, 6, 0, 0, 0)
    bomb = (rgba16[:8] + struct.pack(">I", 13) + b"IHDR" + ihdr
            + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xFFFFFFFF) + rgba16[33:])
    (tmp_path / "bomb.png").write_bytes(bomb)
    with pytest.raises(VeilError, match="max_bytes"):
        read_image(tmp_path / "bomb.png")
    write_image(tmp_path / "g.png", np.zeros((30, 30, 3), np.uint8))
    with pytest.raises(VeilError, match="max_bytes"):
        read_image(tmp_path / "g.png", max_bytes=30 * 30 * 3 - 1)
    np.save(tmp_path / "a.npy", np.zeros((30, 30, 3)))
    with pytest.raises(VeilError, match="max_bytes"):
        read_image(tmp_path / "a.npy", max_bytes=1000)
    with pytest.raises(VeilError, match="max_bytes"):
        read_image(tmp_path / "g.png", max_bytes=0)


def test_no_global_pillow_setting(tmp_path):
    import PIL.Image

    before = PIL.Image.MAX_IMAGE_PIXELS
    path = write_image(tmp_path / "a.png", np.zeros((4, 4), np.uint8))
    read_image(path)
    assert PIL.Image.MAX_IMAGE_PIXELS == before
    # a limit set by the user for Pillow does not stop veil's own (checked) reads
    PIL.Image.MAX_IMAGE_PIXELS = 4
    try:
        assert read_image(write_image(tmp_path / "b.png", np.zeros((9, 9), np.uint8))).shape \
            == (9, 9)
    finally:
        PIL.Image.MAX_IMAGE_PIXELS = before


@pytest.mark.parametrize(("code", "expect"), [
    (1, lambda a: a), (2, lambda a: a[:, ::-1]), (3, lambda a: a[::-1, ::-1]),
    (4, lambda a: a[::-1]), (5, lambda a: a.T), (6, lambda a: np.rot90(a, -1)),
    (7, lambda a: a.T[::-1, ::-1]), (8, lambda a: np.rot90(a, 1))])
def test_exif_orientation_is_applied(tmp_path, code, expect):
    from PIL import ImageOps

    img = np.arange(5 * 7, dtype=np.uint8).reshape(5, 7) * 7
    im = Image.fromarray(img)
    exif = im.getexif()
    exif[0x0112] = code
    im.save(tmp_path / "o.png", exif=exif)
    got = read_image(tmp_path / "o.png")
    np.testing.assert_array_equal(got, expect(img))
    with Image.open(tmp_path / "o.png") as reopened:
        np.testing.assert_array_equal(got, np.asarray(ImageOps.exif_transpose(reopened)))


def test_modes_palette_cmyk_gray_alpha(tmp_path):
    rgb = np.random.default_rng(6).integers(0, 255, (12, 10, 3)).astype(np.uint8)
    Image.fromarray(rgb).convert("P").save(tmp_path / "p.png")
    assert read_image(tmp_path / "p.png").shape == (12, 10, 3)
    Image.fromarray(rgb).convert("CMYK").save(tmp_path / "c.jpg")
    assert read_image(tmp_path / "c.jpg").shape == (12, 10, 3)
    la = np.dstack([rgb[..., 0], rgb[..., 1]])
    Image.fromarray(la).save(tmp_path / "la.png")
    np.testing.assert_array_equal(read_image(tmp_path / "la.png"), la)


def test_convert_on_write(tmp_path):
    rgba16 = np.full((6, 6, 4), 65535, np.uint16)
    with pytest.raises(VeilError, match="8-bit"):
        write_image(tmp_path / "a.jpg", rgba16)
    got = read_image(write_image(tmp_path / "a.jpg", rgba16, convert=True))
    assert got.dtype == np.uint8 and got.shape == (6, 6, 3) and got.min() >= 250
    f = np.linspace(0, 1, 36).reshape(6, 6)
    back = read_image(write_image(tmp_path / "f.png", f, convert=True))
    assert back.dtype == np.uint16
    np.testing.assert_allclose(back / 65535, f, atol=1e-5)
    assert convert_for("x.tif", f) is f
    np.testing.assert_array_equal(convert_for("x.bmp", np.zeros((3, 20, 2), np.uint8)).shape,
                                  (3, 20, 4))


def test_channel_first_arrays_refused_for_image_formats(tmp_path):
    with pytest.raises(VeilError, match="channel_axis"):
        write_image(tmp_path / "a.png", np.zeros((3, 32, 40), np.uint8))
    with pytest.raises(VeilError, match="channel_axis"):
        to_gray(np.zeros((3, 32, 40)))
    write_image(tmp_path / "a.npy", np.zeros((3, 32, 40)))     # .npy holds any array


def test_dangling_link_is_named(tmp_path):
    (tmp_path / "l.png").symlink_to(tmp_path / "gone.png")
    with pytest.raises(VeilError, match="link to a missing file"):
        read_image(tmp_path / "l.png")
