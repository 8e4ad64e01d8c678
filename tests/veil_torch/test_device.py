"""veil.torch on a device: the output equals the NumPy path, gradients check in float64.

Every check runs on the CPU and, when torch sees one, on CUDA (the CUDA cases skip without
it): float32 output within 1e-4 of veil.simulate, bfloat16 within 2e-2 (bfloat16 images are
rendered in float32 and rounded back), ``torch.autograd.gradcheck`` in float64 for the image,
β, q, ambient and illumination, and the transforms keep the input's device.
"""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import veil.torch as vt  # noqa: E402
from veil import media, simulate  # noqa: E402

PA = 0.03   # radians per pixel: kernels of ~50 pixels keep the gradchecks small

DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(
    not torch.cuda.is_available(), reason="no CUDA device (the same checks ran on the CPU)"))]
DTYPES = [(torch.float32, 1e-4), (torch.bfloat16, 2e-2)]


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _scene(h: int = 36, w: int = 44) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    img = rng.random((h, w, 3))
    img[h // 2, w // 3] = 1.0
    depth = np.linspace(8.0, 160.0, h)[:, None].repeat(w, axis=1)
    depth[: h // 5] = np.inf
    return img, depth


def _to(img: np.ndarray, device: str, dtype: torch.dtype) -> torch.Tensor:
    return torch.as_tensor(np.moveaxis(img, -1, 0)[None].copy()).to(device, dtype)


def _back(t: torch.Tensor) -> np.ndarray:
    return np.moveaxis(t.detach().float().cpu().double().numpy()[0], 0, -1)


@pytest.mark.parametrize("dtype,tol", DTYPES, ids=["float32", "bfloat16"])
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("name", ["fog", "haze", "water-5C"])
def test_medium_on_the_device_equals_numpy(name, device, dtype, tol):
    med = {"fog": media.atmosphere("fog", visibility=60.0, pixel_angle=PA),
           "haze": media.atmosphere("haze", visibility=400.0, wavelength_exponent=1.2,
                                    pixel_angle=PA),
           "water-5C": media.water("5C", backscatter=1.5, pixel_angle=PA)}[name]
    img, depth = _scene()
    if name == "water-5C":
        depth = np.where(np.isfinite(depth), depth / 20.0, np.inf)
    ref = simulate.medium(img, med, depth, layers=4, glow_scale=2)
    x = _to(img, device, dtype)
    d = torch.as_tensor(depth, device=device)
    out = vt.medium(x, d, layers=4, glow_scale=2, **vt.from_media(med, x))
    assert out.device.type == device and out.dtype == dtype
    np.testing.assert_allclose(_back(out), ref, atol=tol, rtol=0)


@pytest.mark.parametrize("dtype,tol", DTYPES, ids=["float32", "bfloat16"])
@pytest.mark.parametrize("device", DEVICES)
def test_weather_and_glow_on_the_device_equal_numpy(device, dtype, tol):
    img, _ = _scene(28, 36)
    img *= 0.4
    img[10, 12] = 1.0
    x = _to(img, device, dtype)
    np.testing.assert_allclose(_back(vt.weather(x, 2.0, 0.88, pixel_angle=PA)),
                               simulate.weather(img, 2.0, 0.88, pixel_angle=PA),
                               atol=tol, rtol=0)
    np.testing.assert_allclose(
        _back(vt.glow(x, 2.5, 0.9, threshold=0.9, glow_scale=1, pixel_angle=PA)),
        simulate.glow(img, 2.5, 0.9, threshold=0.9, pixel_angle=PA), atol=tol, rtol=0)


@pytest.mark.parametrize("device", DEVICES)
def test_gradcheck_on_the_device_image_beta_q_ambient_illumination(device):
    gen = torch.Generator().manual_seed(0)
    opts = {"dtype": torch.float64, "device": device}
    x = torch.rand(2, 3, 7, 8, generator=gen).to(**opts).requires_grad_()
    depth = torch.linspace(20.0, 90.0, 7, **opts)[:, None].expand(7, 8).contiguous()
    beta = torch.tensor([[0.02, 0.025, 0.03], [0.015, 0.02, 0.02]], **opts).requires_grad_()
    q = torch.tensor([0.86, 0.9], **opts).requires_grad_()
    ambient = torch.tensor([0.7, 0.75, 0.8], **opts).requires_grad_()
    illumination = torch.tensor([0.8, 0.6], **opts).requires_grad_()

    def f(x, beta, q, ambient, illumination):
        return vt.medium(x, depth, beta=beta, q=q, ambient=ambient,
                         illumination=illumination, layers=3, pixel_angle=0.08)

    # fast mode: the Jacobian checked along random directions (every input still enters)
    assert torch.autograd.gradcheck(f, (x, beta, q, ambient, illumination), eps=1e-6,
                                    atol=1e-5, rtol=1e-3, fast_mode=True)


@pytest.mark.parametrize("device", DEVICES)
def test_transforms_keep_the_device_and_dtype(device):
    x = torch.rand(2, 3, 16, 20, device=device)
    for name in vt.TRANSFORMS:
        y = getattr(vt, name)(p=1.0, seed=0)(x)
        assert y.device == x.device and y.dtype == x.dtype and bool(torch.isfinite(y).all())
    y = vt.Fog(p=1.0, seed=0)(x.to(torch.bfloat16))
    assert y.dtype == torch.bfloat16
