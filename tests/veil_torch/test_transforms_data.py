"""veil.torch transforms in data pipelines: pickling, torch's generator, DataLoader workers,
same_on_batch, videos, and torchvision's conventions without importing torchvision."""

from __future__ import annotations

import pickle
import subprocess
import sys
import types
import warnings

import pytest

torch = pytest.importorskip("torch")

import veil.torch as vt  # noqa: E402
from veil import VeilError  # noqa: E402

TINY = (3, 12, 16)


class FoggyDataset(torch.utils.data.Dataset):
    """Every item is the same image; only the transform's draws make them differ."""

    def __init__(self, transform, n=8):
        self.transform = transform
        self.n = n
        self.image = torch.linspace(0.1, 0.9, TINY[0] * TINY[1] * TINY[2]).reshape(TINY)

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        return self.transform(self.image)


def _epoch(transform, context, seed=None):
    if seed is not None:
        torch.manual_seed(seed)
    loader = torch.utils.data.DataLoader(FoggyDataset(transform), batch_size=None,
                                         num_workers=2, multiprocessing_context=context)
    return torch.stack(list(loader))


def _distinct(batch):
    return len({tuple(x.flatten().tolist()) for x in batch})


@pytest.mark.parametrize("name", vt.TRANSFORMS)
def test_every_transform_pickles_and_keeps_its_draws(name):
    t = getattr(vt, name)(p=1.0, seed=3)
    clone = pickle.loads(pickle.dumps(t))
    x = torch.rand(2, *TINY)
    assert type(clone) is type(t)
    torch.testing.assert_close(clone(x), t(x))
    assert "seed=3" in repr(t)


def test_torch_manual_seed_reproduces_and_seeds_differ():
    t = vt.Fog(p=0.7)
    x = torch.rand(4, *TINY)
    torch.manual_seed(1)
    a = t(x)
    torch.manual_seed(1)
    b = t(x)
    torch.manual_seed(2)
    c = t(x)
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_own_seed_is_independent_of_the_global_generator():
    x = torch.rand(3, *TINY)
    torch.manual_seed(1)
    a = vt.Haze(p=1.0, seed=9)(x)
    torch.manual_seed(2)
    b = vt.Haze(p=1.0, seed=9)(x)
    assert torch.equal(a, b)


def test_same_on_batch_draws_once():
    x = torch.rand(1, *TINY).repeat(5, 1, 1, 1)
    t = vt.Fog(p=0.5, seed=0, same_on_batch=True)
    for _ in range(6):
        y = t(x)
        assert all(p == t.params[0] for p in t.params)
        # equal up to rounding: torch's batched FFT rounds the batch's last entries
        # differently for some sizes (SIMD groups), so identical samples may differ by an ulp
        assert all(torch.allclose(y[0], y[i], rtol=0, atol=1e-6) for i in range(5))
    per_sample = vt.Fog(p=1.0, seed=0)(x)
    assert not torch.equal(per_sample[0], per_sample[1])
    with pytest.raises(VeilError):
        vt.Fog(same_on_batch="yes")


def test_a_video_gets_one_draw_per_video():
    frame = torch.rand(*TINY)
    videos = frame.expand(2, 4, *TINY).clone()          # (B, T, C, H, W), frames equal
    t = vt.Fog(p=0.5, seed=4)
    for _ in range(5):
        out = t(videos)
        assert out.shape == videos.shape and len(t.params) == 2
        for b in range(2):                               # no flicker: every frame the same
            assert all(torch.equal(out[b, 0], out[b, k]) for k in range(4))
    out = vt.Underwater(p=1.0, seed=1)(videos)
    assert not torch.equal(out[0, 0], out[1, 0])          # videos draw independently


def test_integer_videos_and_depth_per_video():
    videos = (torch.rand(2, 3, *TINY) * 255).to(torch.uint8)
    depth = torch.stack([torch.full(TINY[1:], 20.0), torch.full(TINY[1:], 200.0)])
    out = vt.Fog(p=1.0, seed=0, same_on_batch=True)({"image": videos, "depth": depth})
    assert out["image"].dtype == torch.uint8 and out["depth"] is depth
    near, far = out["image"][0].float(), out["image"][1].float()
    assert (far.std() < near.std())                       # farther: lower contrast


@pytest.mark.slow
@pytest.mark.parametrize("context,seed", [("fork", None), ("fork", 7), ("spawn", None)])
def test_dataloader_workers_draw_distinct_reproducible_outputs(context, seed):
    # spawn workers unpickle the transform (and import torch: the slow part of this test)
    t = vt.Fog(p=1.0, seed=seed)
    first = _epoch(t, context, seed=0)
    again = _epoch(t, context, seed=0)
    assert first.shape == (8, *TINY)
    assert _distinct(first) == 8                          # the two workers do not repeat
    torch.testing.assert_close(first, again, rtol=0, atol=0)
    if seed is None and context == "fork":                # torch.manual_seed drives it
        assert not torch.equal(_epoch(t, context, seed=1), first)


def _run(code: str, env_path: str | None = None) -> str:
    import os

    env = dict(os.environ)
    if env_path:
        env["PYTHONPATH"] = env_path + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True, env=env)
    return out.stdout.strip()


def test_import_does_not_import_torchvision_and_a_broken_one_warns(tmp_path):
    # a torchvision that fails to import, as a mismatched build does
    (tmp_path / "torchvision").mkdir()
    (tmp_path / "torchvision" / "__init__.py").write_text(
        "raise RuntimeError('operator torchvision::nms does not exist')\n")
    code = ("import sys, warnings\n"
            "import veil.torch as vt\n"
            "print('torchvision' in sys.modules)\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    print(vt.HAS_TORCHVISION, any('does not import' in str(x.message) for x in w))")
    assert _run(code, str(tmp_path)) == "False\nFalse True"


@pytest.fixture()
def fake_tv_tensors(monkeypatch):
    """A stand-in for torchvision.tv_tensors (the real one needs a matching torchvision)."""
    mod = types.ModuleType("torchvision.tv_tensors")

    class TVTensor(torch.Tensor):
        pass

    class Image(TVTensor):
        pass

    class Video(TVTensor):
        pass

    class Mask(TVTensor):
        pass

    mod.TVTensor, mod.Image, mod.Video, mod.Mask = TVTensor, Image, Video, Mask
    monkeypatch.setitem(sys.modules, "torchvision.tv_tensors", mod)
    return mod


def test_tv_tensors_follow_torchvision_rules(fake_tv_tensors):
    tvt = fake_tv_tensors
    img = torch.rand(*TINY).as_subclass(tvt.Image)
    mask = torch.randint(0, 2, TINY[1:]).as_subclass(tvt.Mask)
    plain = torch.rand(*TINY)
    out_img, out_mask, out_plain = vt.Fog(p=1.0, seed=0)(img, mask, plain)
    assert type(out_img) is tvt.Image and not torch.equal(out_img, img)
    assert out_mask is mask and out_plain is plain        # an explicit Image: plain passes
    video = torch.rand(4, *TINY).as_subclass(tvt.Video)   # (T, C, H, W): one video
    t = vt.Haze(p=1.0, seed=0, distance=500.0)
    out = t({"video": video, "mask": mask})
    assert type(out["video"]) is tvt.Video and len(t.params) == 1
    same = torch.rand(*TINY).expand(4, *TINY).clone().as_subclass(tvt.Video)
    res = t(same)
    assert all(torch.equal(res[0], res[k]) for k in range(4))


def test_targets_keep_their_identity():
    img = torch.rand(*TINY)
    target = {"boxes": torch.tensor([[1.0, 2.0, 5.0, 6.0]])}
    out, t2 = vt.Fog(p=1.0, seed=0)(img, target)
    assert t2 is target and out.shape == img.shape
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vt.Fog(p=0.0)(img)
