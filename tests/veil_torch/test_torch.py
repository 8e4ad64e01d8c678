"""Tests of veil.torch: agreement with the NumPy paths, gradients, tensor transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

import veil.torch as vt  # noqa: E402
from veil import VeilError, apsf, media, simulate  # noqa: E402

RNG = np.random.default_rng(7)
PA = 0.02  # radians per pixel: small kernels keep the tests fast


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    # The tensors here are tiny: thread-pool synchronization would cost more than the work.
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _chw(img: np.ndarray, dtype=torch.float64) -> torch.Tensor:
    return torch.as_tensor(np.moveaxis(img, -1, 0)[None].copy(), dtype=dtype)


def _hwc(t: torch.Tensor) -> np.ndarray:
    return np.moveaxis(t.detach().double().numpy()[0], 0, -1)


# ------------------------------------------------------------------ padding and convolution

@given(st.integers(1, 7), st.integers(1, 7), st.integers(0, 12),
       st.sampled_from(["reflect", "mirror", "wrap", "nearest"]))
@settings(max_examples=60, deadline=None)
def test_pad_matches_numpy_for_any_width(h, w, r, mode):
    x = RNG.random((h, w))
    np_mode = {"reflect": "symmetric", "mirror": "reflect", "wrap": "wrap",
               "nearest": "edge"}[mode]
    if mode == "mirror" and min(h, w) == 1:
        return  # numpy's "reflect" is undefined on a length-1 axis
    ref = np.pad(x, r, mode=np_mode)
    np.testing.assert_array_equal(vt.pad(torch.as_tensor(x), r, mode).numpy(), ref)


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-12), (torch.float32, 2e-6)])
def test_fft_convolve_matches_simulate_convolve(dtype, tol):
    img = RNG.random((23, 31, 3))
    k = RNG.random((9, 13))
    k /= k.sum()
    ref = simulate.convolve(img, k, method="direct")
    out = vt.fft_convolve(_chw(img, dtype), k)
    assert out.dtype == dtype
    np.testing.assert_allclose(_hwc(out), ref, atol=tol)


def test_fft_convolve_kernel_wider_than_image_and_per_sample_kernels():
    img = RNG.random((2, 1, 6, 5))
    k = RNG.random((2, 1, 15, 15))
    out = vt.fft_convolve(torch.as_tensor(img), torch.as_tensor(k))
    for b in range(2):
        ref = simulate.convolve(img[b, 0], k[b, 0], method="direct")
        np.testing.assert_allclose(out[b, 0].numpy(), ref, atol=1e-12)


def test_bad_inputs_raise():
    with pytest.raises(VeilError, match="shape"):
        vt.fft_convolve(torch.zeros(3, 8, 8), np.ones((3, 3)))
    with pytest.raises(VeilError, match="odd"):
        vt.fft_convolve(torch.zeros(1, 1, 8, 8), np.ones((2, 2)))
    with pytest.raises(VeilError, match="floating"):
        vt.fft_convolve(torch.zeros(1, 1, 8, 8, dtype=torch.uint8), np.ones((3, 3)))
    with pytest.raises(VeilError):
        vt.medium(torch.rand(1, 3, 8, 8), -torch.ones(8, 8), beta=0.1, pixel_angle=PA)
    with pytest.raises(VeilError, match="calibrated"):
        vt.apsf_kernel(50.0, 0.9, pixel_angle=PA)   # beyond the grid


# ------------------------------------------------------------------ kernels

@pytest.mark.parametrize("T,q,include_direct", [(1.0, 0.7, False), (2.3, 0.9, True),
                                                (7.5, 0.95, False), (4.0, 0.8, True)])
def test_apsf_kernel_equals_numpy_kernel(T, q, include_direct):
    k = vt.apsf_kernel(torch.tensor(T, dtype=torch.float64), q, pixel_angle=PA,
                       include_direct=include_direct)
    ref = apsf.kernel(T, q, pixel_angle=PA, include_direct=include_direct)
    assert tuple(k.shape) == ref.shape
    np.testing.assert_allclose(k.numpy(), ref, atol=1e-13, rtol=0)


def test_batched_kernels_share_a_size_and_sum_to_one():
    T = torch.tensor([[1.2, 3.0], [5.0, 8.0]], dtype=torch.float64)
    k = vt.apsf_kernel(T, torch.tensor([0.75, 0.9], dtype=torch.float64), pixel_angle=PA)
    assert k.shape[:2] == (2, 2)
    np.testing.assert_allclose(k.sum(dim=(-2, -1)).numpy(), 1.0, atol=1e-12)
    ref = apsf.kernel(3.0, 0.9, pixel_angle=PA)
    c, r = k.shape[-1] // 2, ref.shape[0] // 2
    np.testing.assert_allclose(k[0, 1, c - r:c + r + 1, c - r:c + r + 1].numpy(), ref,
                               atol=1e-13)


# ------------------------------------------------------------------ NumPy vs torch

def test_weather_matches_simulate_weather_float32():
    img = RNG.random((30, 36, 3))
    ref = simulate.weather(img, 2.5, 0.88, pixel_angle=PA, precision="double")
    out = vt.weather(_chw(img, torch.float32), 2.5, 0.88, pixel_angle=PA)
    np.testing.assert_allclose(_hwc(out), ref, atol=2e-6)


def _media_cases():
    depth = np.tile(np.linspace(4.0, 90.0, 32)[:, None], (1, 40))
    depth[:4] = np.inf
    rough = 3.0 + 60.0 * RNG.random((32, 40))
    return [
        ("fog", media.atmosphere("fog", visibility=35.0, pixel_angle=PA), depth, 4),
        ("haze", media.atmosphere("haze", visibility=900.0, pixel_angle=PA), rough, 3),
        ("water", media.water("5C", backscatter=1.7, pixel_angle=PA), rough, 2),
        ("misty", media.misty_glass(1.6, pixel_angle=PA), None, 1),
        ("lens", media.lens(0.8, glare=0.03, pixel_angle=PA), None, 1),
        ("thin", media.atmosphere("mist", visibility=2000.0, pixel_angle=PA), 12.0, 1),
    ]


@pytest.mark.parametrize("name,med,depth,layers", _media_cases(),
                         ids=[c[0] for c in _media_cases()])
# simulate.medium sums its glow in float32: both dtypes agree to float32 rounding (the
# surface weights' incidence, from float32 layer weights, adds up to 2.1e-5 near grazing;
# 3.06e-5 seen on one pixel of the random images one test order draws, so 6e-5)
@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-6), (torch.float32, 6e-5)])
def test_medium_matches_simulate_medium(name, med, depth, layers, dtype, tol):
    del name  # the case's label
    img = RNG.random((32, 40, 3))
    ref = simulate.medium(img, med, depth, layers=layers)
    x = _chw(img, dtype)
    d = None if depth is None else torch.as_tensor(np.asarray(depth, dtype=np.float64))
    out = vt.medium(x, d, layers=layers, **vt.from_media(med, x))
    assert out.dtype == dtype
    np.testing.assert_allclose(_hwc(out), ref, atol=tol)


def test_medium_coarse_glow_grid_matches():
    img = RNG.random((64, 96, 3))
    depth = 5.0 + 100.0 * RNG.random((64, 96))
    med = media.atmosphere("fog", visibility=50.0, pixel_angle=PA)
    ref = simulate.medium(img, med, depth, layers=3, glow_scale=4)
    x = _chw(img)
    out = vt.medium(x, torch.as_tensor(depth), layers=3, glow_scale=4, **vt.from_media(med, x))
    np.testing.assert_allclose(_hwc(out), ref, atol=1e-6)


def test_per_sample_media_equal_separate_calls():
    img = RNG.random((2, 3, 24, 28))
    meds = [media.atmosphere("fog", visibility=v, q=qq, pixel_angle=PA)
            for v, qq in ((30.0, 0.86), (120.0, 0.9))]
    depth = np.stack([np.full((24, 28), 20.0), 5.0 + 50 * RNG.random((24, 28))])
    x = torch.as_tensor(img)
    out = vt.medium(x, torch.as_tensor(depth), layers=2, **vt.from_media(meds, x))
    for b in range(2):
        ref = simulate.medium(np.moveaxis(img[b], 0, -1), meds[b], depth[b], layers=2)
        np.testing.assert_allclose(np.moveaxis(out[b].numpy(), 0, -1), ref, atol=1e-6)


def test_glow_matches_the_numpy_fast_glow_on_a_bin():
    from veil.augment import fast_glow

    img = RNG.random((40, 48, 3)) ** 5
    T, q = math.exp(1.0), 0.9   # a kernel bin of fast_glow: the same kernel
    ref = fast_glow(img, T, q, threshold=0.7, pixel_angle=PA, glow_scale=2)
    out = vt.glow(_chw(img), T, q, threshold=0.7, pixel_angle=PA, glow_scale=2)
    np.testing.assert_allclose(_hwc(out), ref, atol=2e-5)


# ------------------------------------------------------------------ gradients

def test_gradcheck_fft_convolve_image_and_kernel():
    x = torch.rand(1, 2, 5, 6, dtype=torch.float64, requires_grad=True)
    k = torch.rand(2, 3, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: vt.fft_convolve(a, b), (x, k), fast_mode=True)


def test_gradcheck_kernel_in_T_and_q():
    T = torch.tensor([1.7, 4.2], dtype=torch.float64, requires_grad=True)
    q = torch.tensor([0.82, 0.91], dtype=torch.float64, requires_grad=True)
    k0 = vt.apsf_kernel(T.detach(), q.detach(), pixel_angle=0.1, include_direct=True)
    w = torch.rand(k0.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(0))

    def f(a, b):  # a random projection of the kernels: one backward pass per check
        return (vt.apsf_kernel(a, b, pixel_angle=0.1, include_direct=True) * w).sum()

    assert torch.autograd.gradcheck(f, (T, q), atol=1e-6, rtol=1e-4)


def test_gradcheck_medium_in_image_and_medium_parameters():
    x = torch.rand(1, 3, 4, 5, dtype=torch.float64, requires_grad=True)
    depth = torch.linspace(5.0, 40.0, 4, dtype=torch.float64)[:, None].expand(4, 5)
    beta = torch.tensor([[0.05, 0.06, 0.08]], dtype=torch.float64, requires_grad=True)
    q = torch.tensor([0.87], dtype=torch.float64, requires_grad=True)
    amb = torch.tensor([[0.7, 0.75, 0.8]], dtype=torch.float64, requires_grad=True)
    ill = torch.tensor([[0.8, 0.8, 0.8]], dtype=torch.float64, requires_grad=True)
    w = torch.rand(1, 3, 4, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(1))

    def f(x, beta, q, amb, ill):
        out = vt.medium(x, depth, beta=beta, q=q, ambient=amb, illumination=ill, layers=2,
                        pixel_angle=0.1, glow_limit=math.inf)
        return (out * w).sum()

    # fast_mode: the Jacobian checked along random directions (every input at once)
    assert torch.autograd.gradcheck(f, (x, beta, q, amb, ill), atol=1e-6, rtol=1e-4,
                                    fast_mode=True)
    # and the medium parameters alone, element by element
    assert torch.autograd.gradcheck(lambda *a: f(x.detach(), *a), (beta, q, amb, ill),
                                    atol=1e-6, rtol=1e-4)


def test_gradcheck_medium_in_the_albedo():
    # the surface weights' tables are differentiable in the single-scattering albedo too
    x = torch.rand(1, 3, 4, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    depth = torch.linspace(5.0, 40.0, 4, dtype=torch.float64)[:, None].expand(4, 5)
    alb = torch.tensor([[0.6, 0.8, 0.95]], dtype=torch.float64, requires_grad=True)

    def f(alb):
        return vt.medium(x, depth, beta=0.06, q=0.87, ambient=0.7, layers=2, pixel_angle=0.1,
                         albedo=alb).sum()

    assert torch.autograd.gradcheck(f, (alb,), atol=1e-6, rtol=1e-4)
    # and absorption lowers the glow of a bright scene
    bright = vt.medium(torch.ones(1, 3, 4, 5, dtype=torch.float64), depth, beta=0.06, q=0.87,
                       ambient=0.0, layers=2, pixel_angle=0.1, albedo=0.5)
    clear = vt.medium(torch.ones(1, 3, 4, 5, dtype=torch.float64), depth, beta=0.06, q=0.87,
                      ambient=0.0, layers=2, pixel_angle=0.1)
    assert bool((bright < clear).all())


def test_gradients_reach_depth_and_thickness():
    x = torch.rand(2, 3, 10, 12, dtype=torch.float64)
    depth = (5.0 + 30.0 * torch.rand(2, 10, 12, dtype=torch.float64)).requires_grad_()
    out = vt.medium(x, depth, beta=0.05, q=0.9, ambient=0.8, layers=3, pixel_angle=0.05)
    out.sum().backward()
    assert depth.grad is not None and torch.isfinite(depth.grad).all()
    assert float(depth.grad.abs().sum()) > 0
    T = torch.tensor([1.3, 2.6], dtype=torch.float64, requires_grad=True)
    out = vt.medium(x, None, thickness=T, q=0.9, ambient=0.8, pixel_angle=0.05)
    out.mean().backward()
    assert T.grad is not None and bool((T.grad != 0).all())


# ------------------------------------------------------------------ transforms

def test_transforms_in_sequential_keep_shape_dtype_and_reproduce():
    x = (torch.rand(4, 3, 24, 32) * 255).to(torch.uint8)

    def pipe(seed):
        return torch.nn.Sequential(vt.Fog(p=1.0, seed=seed), vt.LensBlur(p=0.5, seed=seed + 1))

    a, b, c = pipe(3)(x), pipe(3)(x), pipe(4)(x)
    assert a.dtype == torch.uint8 and a.shape == x.shape
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_transform_p_is_per_sample():
    t = vt.Fog(p=0.5, seed=0, distance=40.0)
    x = torch.rand(40, 3, 8, 8)
    y = t(x)
    changed = (y - x).abs().flatten(1).amax(dim=1) > 0
    assert 8 <= int(changed.sum()) <= 32            # binomial(40, 0.5) within ±3.8 sd
    assert torch.equal(vt.Fog(p=0.0)(x), x)


def test_transform_call_conventions_pass_targets_through():
    img = torch.rand(3, 20, 24)
    mask = torch.randint(0, 3, (20, 24))
    target = {"boxes": torch.tensor([[1.0, 2.0, 5.0, 6.0]]), "labels": torch.tensor([2])}
    out, t2 = vt.Haze(p=1.0, seed=0, distance=3000.0)(img, target)
    assert out.shape == img.shape and t2 is target
    depth = torch.full((20, 24), 60.0)
    sample = vt.Fog(p=1.0, seed=0)({"image": img, "mask": mask, "depth": depth})
    assert sample["mask"] is mask and sample["depth"] is depth
    assert not torch.equal(sample["image"], img)


def test_transform_renders_like_the_numpy_transform_with_the_same_parameters():
    from veil import augment

    img = RNG.random((24, 32, 3)).astype(np.float32)
    t = vt.Mist(p=1.0, seed=5, distance=(200.0, 900.0))
    out = t(torch.as_tensor(np.moveaxis(img, -1, 0).copy()))
    (params,) = t.params
    assert 200.0 <= params["distance"] <= 900.0
    ref = augment.Mist(p=1.0, distance=(200.0, 900.0), fast=False).apply(img, **params)
    np.testing.assert_allclose(np.moveaxis(out.numpy(), 0, -1), ref, atol=1e-4)


def test_all_tensor_presets_run():
    x = torch.rand(2, 3, 16, 20)
    for name in vt.TRANSFORMS:
        y = getattr(vt, name)(p=1.0, seed=1)(x)
        assert y.shape == x.shape and torch.isfinite(y).all(), name


def test_torchvision_compose():
    if not vt.HAS_TORCHVISION:
        pytest.skip("torchvision is not installed (PyPI's torchvision does not import beside "
                    "the pinned torch 2.13.0 CPU build); the nn.Module base is tested above")
    from torchvision import tv_tensors
    from torchvision.transforms import v2

    img = tv_tensors.Image(torch.rand(3, 20, 24))
    mask = tv_tensors.Mask(torch.randint(0, 2, (20, 24)))
    out_img, out_mask = v2.Compose([v2.RandomHorizontalFlip(p=1.0), vt.Fog(p=1.0)])(img, mask)
    assert isinstance(out_img, tv_tensors.Image) and torch.equal(out_mask, mask.flip(-1))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_follows_the_input_device():
    x = torch.rand(2, 3, 16, 16, device="cuda")
    y = vt.medium(x, torch.full((16, 16), 30.0, device="cuda"), beta=0.05, pixel_angle=PA)
    assert y.device == x.device
    np.testing.assert_allclose(
        y.cpu().numpy(),
        vt.medium(x.cpu(), torch.full((16, 16), 30.0), beta=0.05, pixel_angle=PA).numpy(),
        atol=1e-5)


def test_from_one_medium_broadcasts_over_a_batch():
    # one Medium for a batch of 2 (the docs/augment.md example): q, glare... of shape (1,)
    x = torch.rand(2, 3, 20, 24, dtype=torch.float64)
    depth = torch.full((2, 20, 24), 40.0, dtype=torch.float64)
    fog = media.atmosphere("fog", visibility=80.0, pixel_angle=PA)
    out = vt.medium(x, depth, layers=2, **vt.from_media(fog))
    ref = vt.medium(x, depth, layers=2, **vt.from_media([fog, fog], x))
    torch.testing.assert_close(out, ref)
    lens = vt.medium(x, None, **vt.from_media(media.lens(1.0, glare=0.02, pixel_angle=PA)))
    assert lens.shape == x.shape
