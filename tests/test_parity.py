"""Parity of the three renderers: veil.simulate (NumPy), veil.augment's fast renderer, veil.torch.

They share every rule (calibrated range, off-grid glow weights, kernel shape point, glow
scale, block means, interpolation, layer nodes); these tests render the same inputs with each
over a grid of media, depths and image sizes, so that a rule changed in one place cannot leave
another renderer behind. The augment renderer runs with its kernel-shape bins switched off
(``BINNED = False``): the bins are its one intended approximation, bounded separately in
tests/augment.
"""

from __future__ import annotations

import numpy as np
import pytest

from veil import _grid, media, simulate
from veil.augment import _renderer as augment_renderer
from veil.augment import fast_glow, fast_medium

torch = pytest.importorskip("torch")
vt = pytest.importorskip("veil.torch")

PA = 0.02   # radians per pixel: kernels of a few tens of pixels keep the grid cheap

#: atol of float32 arithmetic on images in [0, 1] (the glow is float32 on every path)
F32 = 3e-5


@pytest.fixture(autouse=True)
def _exact_augment_kernels(monkeypatch):
    monkeypatch.setattr(augment_renderer, "BINNED", False)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _media() -> dict[str, media.Medium]:
    return {
        "fog": media.atmosphere("fog", visibility=60.0, pixel_angle=PA),
        "haze": media.atmosphere("haze", visibility=300.0, wavelength_exponent=1.3,
                                 illumination=(0.8, 0.85, 0.9), pixel_angle=PA),
        "rain": media.atmosphere("rain", visibility=150.0, pixel_angle=PA),
        "water-II": media.water("II", pixel_angle=PA),
        "water-5C-backscatter": media.water("5C", backscatter=1.6, scene_depth=3.0,
                                            pixel_angle=PA),
    }


def _depth(kind: str, shape: tuple[int, int], far: float) -> np.ndarray | float:
    h, w = shape
    if kind == "constant":
        return 0.5 * far
    ramp = np.linspace(0.05 * far, far, h)[:, None].repeat(w, axis=1)
    ramp += np.linspace(0.0, 0.1 * far, w)[None, :]
    if kind == "ramp":
        return ramp
    if kind == "ramp-sky":
        ramp[: h // 4] = np.inf
        return ramp
    if kind == "rows":   # constant along rows (the synthetic road's geometry), sky on top
        col = np.linspace(0.05 * far, far, h)[:, None]
        col[: h // 3] = np.inf
        return np.repeat(col, w, axis=1)
    raise AssertionError(kind)


#: (H, W, glow_scale): full resolution, whole coarse blocks (the OpenCV paths of augment),
#: partial coarse blocks (explicit factors that do not
#: divide the image), and "auto" above 2^15 pixels (factor 2, partial blocks).
SIZES = [(24, 40, 1), (48, 64, 4), (50, 70, 3), (37, 45, 4), (191, 201, "auto")]


def _image(shape: tuple[int, int], channels: int = 3, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.random((*shape, channels))
    img[shape[0] // 2, shape[1] // 3] = 1.0          # a bright spot: a visible glow
    return img


def _chw(img: np.ndarray, dtype=torch.float64) -> torch.Tensor:
    return torch.as_tensor(np.moveaxis(img, -1, 0)[None].copy(), dtype=dtype)


def _hwc(t: torch.Tensor) -> np.ndarray:
    return np.moveaxis(t.detach().double().numpy()[0], 0, -1)


def _far(med: media.Medium) -> float:
    # a far distance of a few optical thicknesses, so that the glow matters and the layer
    # optical thicknesses leave the calibrated grid at both ends
    return 6.0 / float(np.mean(med.beta))


DEPTHS = ["constant", "ramp", "ramp-sky", "rows"]

#: every depth and size for a grey and a coloured medium; the others on two sizes
CASES = [(name, kind, size) for name in ("fog", "water-5C-backscatter") for kind in DEPTHS
         for size in SIZES] + [(name, kind, size) for name in ("haze", "rain", "water-II")
                               for kind in ("constant", "ramp-sky") for size in SIZES[2:4]]


@pytest.mark.parametrize("name,depth_kind,size", CASES,
                         ids=["-".join([n, k, "x".join(map(str, s))]) for n, k, s in CASES])
def test_medium_numpy_augment_torch_agree(name, depth_kind, size):
    med = _media()[name]
    h, w, scale = size
    if scale == "auto":
        assert _grid.glow_scale((h, w)) > 1 and h * w > 2 ** 15
    img = _image((h, w))
    depth = _depth(depth_kind, (h, w), _far(med))
    ref = simulate.medium(img, med, depth, layers=4, glow_scale=scale)
    fast = fast_medium(img.astype(np.float32), med, depth, layers=4, glow_scale=scale)
    np.testing.assert_allclose(fast, ref, atol=F32, rtol=0)
    x = _chw(img)
    d = torch.as_tensor(np.broadcast_to(depth, (h, w)).copy())
    out = vt.medium(x, d, layers=4, glow_scale=scale, **vt.from_media(med, x))
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: "x".join(map(str, s)))
def test_medium_gray_images_agree(size):
    med = _media()["haze"]
    h, w, scale = size
    img = _image((h, w), channels=1)[..., 0]
    depth = _depth("ramp-sky", (h, w), _far(med))
    ref = simulate.medium(img, med, depth, layers=3, glow_scale=scale)
    fast = fast_medium(img.astype(np.float32), med, depth, layers=3, glow_scale=scale)
    np.testing.assert_allclose(fast, ref, atol=F32, rtol=0)
    x = torch.as_tensor(img[None, None])
    out = vt.medium(x, torch.as_tensor(depth), layers=3, glow_scale=scale,
                    **vt.from_media(med, x))
    np.testing.assert_allclose(out[0, 0].numpy(), ref, atol=F32, rtol=0)


@pytest.mark.parametrize("layers", [1, 2, 8])
def test_layer_counts_agree(layers):
    med = _media()["fog"]
    img = _image((40, 48))
    depth = _depth("ramp-sky", (40, 48), _far(med))
    ref = simulate.medium(img, med, depth, layers=layers)
    fast = fast_medium(img.astype(np.float32), med, depth, layers=layers)
    np.testing.assert_allclose(fast, ref, atol=F32, rtol=0)
    x = _chw(img)
    out = vt.medium(x, torch.as_tensor(depth), layers=layers, **vt.from_media(med, x))
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: "x".join(map(str, s)))
@pytest.mark.parametrize("kind", ["misty_glass", "lens", "lens-no-ambient"])
def test_constant_media_numpy_and_torch_agree(kind, size):
    # augment renders constant media with veil.simulate.medium itself
    if kind == "misty_glass":
        med = media.misty_glass(2.0, q=0.9, pixel_angle=PA)
    elif kind == "lens":
        med = media.lens(1.5, q=0.88, glare=0.03, ambient=(0.4, 0.5, 0.6), pixel_angle=PA)
    else:
        med = media.lens(0.8, q=0.92, glare=0.02, pixel_angle=PA)
    h, w, scale = size
    img = _image((h, w))
    ref = simulate.medium(img, med, glow_scale=scale)
    x = _chw(img)
    out = vt.medium(x, None, glow_scale=scale, **vt.from_media(med, x))
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)


@pytest.mark.parametrize("T,q", [(1.5, 0.8), (3.0, 0.9)])
def test_glow_full_resolution_agrees(T, q):
    img = _image((30, 44)) * 0.3
    img[12, 20] = 1.0
    img[25, 5] = 0.97
    ref = simulate.glow(img, T, q, threshold=0.9, pixel_angle=PA)
    fast = fast_glow(img, T, q, threshold=0.9, glow_scale=1, pixel_angle=PA)
    np.testing.assert_allclose(fast, ref, atol=F32, rtol=0)
    x = _chw(img)
    out = vt.glow(x, T, q, threshold=0.9, glow_scale=1, pixel_angle=PA)
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)


@pytest.mark.parametrize("size", SIZES[1:], ids=lambda s: "x".join(map(str, s)))
def test_glow_coarse_grid_augment_and_torch_agree(size):
    h, w, scale = size
    img = _image((h, w)) * 0.3
    img[h // 2, w // 2] = 1.0
    img[-1, -1] = 1.0                                   # a light in a partial corner block
    fast = fast_glow(img, 2.0, 0.88, threshold=0.9, glow_scale=scale, pixel_angle=PA)
    x = _chw(img)
    out = vt.glow(x, 2.0, 0.88, threshold=0.9, glow_scale=scale, pixel_angle=PA)
    np.testing.assert_allclose(_hwc(out), fast, atol=F32, rtol=0)


def test_weather_numpy_and_torch_agree():
    img = _image((28, 36))
    ref = simulate.weather(img, 2.2, 0.85, pixel_angle=PA)
    out = vt.weather(_chw(img), 2.2, 0.85, pixel_angle=PA)
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)


def test_float32_torch_agrees_with_float64():
    med = _media()["water-5C-backscatter"]
    img = _image((50, 70))
    depth = _depth("ramp-sky", (50, 70), _far(med))
    ref = simulate.medium(img, med, depth, layers=4, glow_scale=3)
    x = _chw(img, torch.float32)
    out = vt.medium(x, torch.as_tensor(depth, dtype=torch.float32), layers=4, glow_scale=3,
                    **vt.from_media(med, x))
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)


def test_default_pixel_angle_is_the_camera_aware_one_everywhere():
    # pixel_angle=None: 60° over the image width (veil.media.default_pixel_angle) on every path
    med = media.atmosphere("fog", visibility=40.0)
    assert med.pixel_angle is None
    img = _image((30, 48))
    depth = _depth("ramp-sky", (30, 48), 150.0)
    ref = simulate.medium(img, med, depth, layers=3)
    with pytest.warns(UserWarning, match="kernel"):   # 1 mrad: a kernel 29x the image
        narrow = simulate.medium(img, med.replace(pixel_angle=1e-3), depth, layers=3)
    assert not np.allclose(ref, narrow, atol=1e-3)
    np.testing.assert_allclose(fast_medium(img.astype(np.float32), med, depth, layers=3), ref,
                               atol=F32, rtol=0)
    x = _chw(img)
    out = vt.medium(x, torch.as_tensor(depth), layers=3, **vt.from_media(med, x))
    np.testing.assert_allclose(_hwc(out), ref, atol=F32, rtol=0)
    spot = _image((30, 48)) * 0.3
    spot[10, 20] = 1.0
    g_ref = simulate.glow(spot, 2.0, 0.85, threshold=0.9)
    np.testing.assert_allclose(fast_glow(spot, 2.0, 0.85, threshold=0.9, glow_scale=1), g_ref,
                               atol=F32, rtol=0)
    g = vt.glow(_chw(spot), 2.0, 0.85, threshold=0.9, glow_scale=1)
    np.testing.assert_allclose(_hwc(g), g_ref, atol=F32, rtol=0)
    w_ref = simulate.weather(spot, 1.8, 0.9)
    np.testing.assert_allclose(_hwc(vt.weather(_chw(spot), 1.8, 0.9)), w_ref, atol=F32, rtol=0)
