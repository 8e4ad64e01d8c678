"""Tensor transforms: the presets of :mod:`veil.augment` drawn with torch's generator.

The classes are :class:`torch.nn.Module` subclasses with torchvision v2's calling conventions.
torchvision is never imported here: ``tv_tensors`` inputs are recognized when torchvision has
been imported by the caller (an input can only be a ``tv_tensors.Image`` then), so
``import veil.torch`` stays as light as torch itself.
"""

from __future__ import annotations

import importlib.util
import os
import random
import sys
import warnings
from typing import Any

import numpy as np
import torch

from .._errors import VeilError
from ._render import _depth_tensor, from_media, glow, medium

TRANSFORMS = ("Fog", "Haze", "Mist", "RainVeil", "NightGlow", "Underwater", "MistyGlass",
              "LensBlur")


def has_torchvision() -> bool:
    """Whether torchvision's v2 transforms import (imports them; a broken install warns)."""
    if importlib.util.find_spec("torchvision") is None:
        return False
    try:
        from torchvision import tv_tensors  # noqa: F401
        from torchvision.transforms import v2  # noqa: F401
    except Exception as exc:  # installed, but e.g. built for another torch
        warnings.warn(f"torchvision is installed but does not import ({exc!r}); veil.torch "
                      "works without it, but tv_tensors inputs cannot be recognized",
                      RuntimeWarning, stacklevel=2)
        return False
    return True


def _tv_kind(inpt: Any) -> str | None:
    """``"image"``, ``"video"``, ``"other"`` for a tv_tensor, ``None`` for anything else."""
    tvt = sys.modules.get("torchvision.tv_tensors")
    if tvt is None or not isinstance(inpt, tvt.TVTensor):
        return None
    if isinstance(inpt, tvt.Video):
        return "video"
    return "image" if isinstance(inpt, tvt.Image) else "other"


def _synthetic_depth(shape: tuple[int, int], like: torch.Tensor) -> torch.Tensor:
    from ..augment import synthetic_depth

    return torch.as_tensor(synthetic_depth(shape), dtype=like.dtype, device=like.device)


def _plain(x: torch.Tensor) -> torch.Tensor:
    return x.as_subclass(torch.Tensor) if type(x) is not torch.Tensor else x


class _MediumTransform(torch.nn.Module):
    """A veil.augment preset drawn per sample (or per video) and rendered by veil.torch."""

    _preset = "Fog"

    def __init__(self, *args: Any, p: float = 0.5, seed: int | None = None,
                 same_on_batch: bool = False, glow_scale: int | str = "auto",
                 **kwargs: Any) -> None:
        super().__init__()
        from .. import _validate
        from ..augment import _transforms as presets

        # the preset's ranges and medium construction; its generators are re-seeded from
        # torch's generator at every call
        self.sampler = presets.PLAIN[self._preset](*args, p=p, **kwargs)
        self.seed = None if seed is None else _validate.check_int(seed, "seed", minimum=0)
        if not isinstance(same_on_batch, bool):
            raise VeilError(f"same_on_batch must be True or False, got {same_on_batch!r}")
        self.same_on_batch = same_on_batch
        if not (glow_scale == "auto" or (isinstance(glow_scale, int)
                                         and not isinstance(glow_scale, bool)
                                         and glow_scale >= 1)):
            raise VeilError(f"glow_scale must be 'auto' or an integer >= 1, got {glow_scale!r}")
        self.glow_scale = glow_scale
        self.p = self.sampler.p
        self.params: list[dict[str, Any] | None] = []
        self._generator: torch.Generator | None = None
        self._generator_owner: tuple[int, int | None] | None = None

    def extra_repr(self) -> str:
        args = {"p": self.p, **self.sampler.get_transform_init_args(), "seed": self.seed,
                "same_on_batch": self.same_on_batch}
        return ", ".join(f"{k}={v!r}" for k, v in args.items())

    # -- randomness ---------------------------------------------------------------------------
    def _torch_generator(self) -> torch.Generator | None:
        """``None`` (torch's default generator) without ``seed``; else this process's own.

        A DataLoader worker seeds torch's default generator with ``base_seed + worker_id``
        (``torch.initial_seed()``), so draws from it differ between workers and follow
        ``torch.manual_seed``. A transform with its own ``seed`` derives one generator per
        worker from ``(seed, worker id)``: reproducible, and distinct between workers.
        """
        if self.seed is None:
            return None
        info = torch.utils.data.get_worker_info()
        owner = (os.getpid(), None if info is None else int(info.id))
        if self._generator is None or self._generator_owner != owner:
            entropy = [self.seed] if info is None else [self.seed, int(info.id)]
            state = np.random.SeedSequence(entropy).generate_state(1, np.uint64)[0]
            self._generator = torch.Generator().manual_seed(int(state))
            self._generator_owner = owner
        return self._generator

    def _draw(self, n: int) -> list[dict[str, Any] | None]:
        """Parameters (or None: not applied) for ``n`` samples: one torch draw per call."""
        s = self.sampler
        base = int(torch.randint(0, 2 ** 62, (1,), generator=self._torch_generator()))
        s.random_generator = np.random.default_rng(base)
        s.py_random = random.Random(base)
        if self.same_on_batch:
            one = s.get_params() if s.should_apply() else None
            return [one] * n
        return [s.get_params() if s.should_apply() else None for _ in range(n)]

    # -- the work ----------------------------------------------------------------------------
    def _render(self, x: torch.Tensor, params: list[dict[str, Any]],
                depth: torch.Tensor | None) -> torch.Tensor:
        s = self.sampler
        C = x.shape[1]
        media = [s._angled(s._medium(p, C), x.shape[-1]) for p in params]
        kw = from_media(media, x)
        if "thickness" in kw:
            return medium(x, None, glow_scale=self.glow_scale, **kw)
        if depth is None:
            if "distance" in params[0]:
                depth = torch.as_tensor([p["distance"] for p in params], dtype=x.dtype,
                                        device=x.device)
            else:
                depth = _synthetic_depth((int(x.shape[-2]), int(x.shape[-1])), x)
        return medium(x, depth, layers=s.layers, glow_scale=self.glow_scale, **kw)

    def _apply(self, img: Any, depth: Any = None, *, video: bool = False,
               draws: list[dict[str, Any] | None] | None = None
               ) -> tuple[torch.Tensor, list[dict[str, Any] | None]]:
        """Transform one image / batch / video tensor; returns it and the draws used."""
        if not isinstance(img, torch.Tensor):
            raise VeilError(f"expected an image tensor (C, H, W), (B, C, H, W) or a video "
                            f"(B, T, C, H, W), got {type(img).__name__}")
        shape = tuple(img.shape)
        if video and img.ndim == 4:          # one video (T, C, H, W)
            x = img[None]
        elif img.ndim == 5:                  # videos (B, T, C, H, W): one draw per video
            video, x = True, img
        elif img.ndim == 3 and not video:
            x = img[None, None]
        elif img.ndim == 4 and not video:
            x = img[:, None]
        else:
            raise VeilError(f"image tensors must be (C, H, W) or (B, C, H, W), videos "
                            f"(T, C, H, W) or (B, T, C, H, W); got shape {shape}")
        B, T = int(x.shape[0]), int(x.shape[1])
        xf = _plain(x)
        integer = not xf.is_floating_point()
        top = float(torch.iinfo(xf.dtype).max) if integer else 1.0
        if integer:
            xf = xf.to(torch.float32) / top
        if draws is None or len(draws) != B:
            draws = self._draw(B)
        idx = [i for i, prm in enumerate(draws) if prm is not None]
        if not idx:
            return img, draws
        frames = xf[idx].reshape(len(idx) * T, *xf.shape[2:])
        drawn = [prm for prm in draws if prm is not None for _ in range(T)]
        d = None
        if depth is not None:
            d = _depth_tensor(_plain(depth) if isinstance(depth, torch.Tensor) else depth,
                              xf[:, 0])[idx]
            d = d.repeat_interleave(T, dim=0)
        res = self._render(frames, drawn, d)
        out = xf.clone()
        out[idx] = res.reshape(len(idx), T, *res.shape[1:]).to(out.dtype)
        if integer:
            out = (out * top).round().clamp(0, top).to(x.dtype)
        out = out.reshape(shape)
        if type(img) is not torch.Tensor:    # a tv_tensors.Image / Video keeps its type
            out = out.as_subclass(type(img))
        return out, draws

    # -- calling conventions -----------------------------------------------------------------
    def forward(self, *inputs: Any) -> Any:
        """``t(img)``, ``t(img, target, ...)``, ``t({"image": ..., "depth": ..., ...})``.

        torchvision v2's rule: every ``tv_tensors.Image`` / ``Video`` among the inputs (or a
        dict's values) is transformed, all with the same draws; when there is none, the first
        plain tensor (a dict's ``"image"`` entry first). Everything else — masks, boxes,
        keypoints, target dicts — is returned as the same object (a medium changes radiance,
        not geometry). A dict's ``"depth"`` (metres) is used and returned as it is. A 5-D
        tensor is a batch of videos, one draw per video. The draws of the last call are in
        ``params`` (one dict per sample, ``None`` where ``p`` skipped it).
        """
        if not inputs:
            raise VeilError("call the transform with an image tensor")
        as_dict = len(inputs) == 1 and isinstance(inputs[0], dict)
        single = len(inputs) == 1 and not as_dict
        depth = inputs[0].get("depth") if as_dict else None
        if as_dict:
            keys = [k for k in inputs[0] if k != "depth"]
            if "image" in keys:
                keys = ["image", *(k for k in keys if k != "image")]
            entries = [inputs[0][k] for k in keys]
        else:
            entries = list(inputs)
        kinds = [_tv_kind(v) for v in entries]
        if "image" in kinds or "video" in kinds:
            chosen = [i for i, k in enumerate(kinds) if k in ("image", "video")]
        else:
            first = next((i for i, v in enumerate(entries)
                          if isinstance(v, torch.Tensor) and kinds[i] is None), None)
            if first is None:
                raise VeilError("no image tensor among the inputs; pass a (C, H, W) or "
                                "(B, C, H, W) tensor")
            chosen = [first]
        draws = None
        out = list(entries)
        for i in chosen:
            out[i], draws = self._apply(entries[i], depth, video=kinds[i] == "video",
                                        draws=draws)
        self.params = draws or []
        if as_dict:
            result = dict(inputs[0])
            result.update(zip(keys, out))
            return result
        return out[0] if single else tuple(out)


_TDOC = """{name} on tensors: ``veil.augment.{name}``'s parameters, drawn per sample.

    Accepts the arguments of :class:`veil.augment.{name}` (ranges, ``p``, ``seed``) plus
    ``same_on_batch`` (one draw for the whole batch) and ``glow_scale``; renders with
    :func:`veil.torch.{fn}` on the input's device. Call it on a ``(C, H, W)`` or
    ``(B, C, H, W)`` tensor (uint8 or float in [0, 1]; dtype kept), a video ``(B, T, C, H,
    W)`` or ``tv_tensors.Video`` (one draw per video: no flicker), a tuple ``(image, target,
    ...)`` or a dict with ``"image"`` (and an optional ``"depth"`` in metres); targets pass
    unchanged. In a batch each sample draws its own parameters and its own ``p`` decision.

    Randomness comes from torch: without ``seed`` from torch's default generator (so
    ``torch.manual_seed`` reproduces a run and DataLoader workers, seeded by torch, draw
    differently); with ``seed`` from the transform's own generator, derived per DataLoader
    worker from ``(seed, worker id)``. Instances pickle (spawn / forkserver workers).

    Examples
    --------
    >>> import torch
    >>> from veil.torch import {name}
    >>> t = {name}(p=1.0, seed=0)
    >>> x = torch.rand(2, 3, 32, 32)
    >>> t(x).shape
    torch.Size([2, 3, 32, 32])
    """


class Fog(_MediumTransform):
    __doc__ = _TDOC.format(name="Fog", fn="medium")
    _preset = "Fog"


class Haze(_MediumTransform):
    __doc__ = _TDOC.format(name="Haze", fn="medium")
    _preset = "Haze"


class Mist(_MediumTransform):
    __doc__ = _TDOC.format(name="Mist", fn="medium")
    _preset = "Mist"


class RainVeil(_MediumTransform):
    __doc__ = _TDOC.format(name="RainVeil", fn="medium")
    _preset = "RainVeil"


class Underwater(_MediumTransform):
    __doc__ = _TDOC.format(name="Underwater", fn="medium")
    _preset = "Underwater"


class MistyGlass(_MediumTransform):
    __doc__ = _TDOC.format(name="MistyGlass", fn="medium")
    _preset = "MistyGlass"


class LensBlur(_MediumTransform):
    __doc__ = _TDOC.format(name="LensBlur", fn="medium")
    _preset = "LensBlur"


class NightGlow(_MediumTransform):
    """NightGlow on tensors: ``veil.augment.NightGlow``'s parameters, drawn per sample.

    Renders with :func:`veil.torch.glow`; otherwise as :class:`Fog` (calling conventions,
    randomness, ``same_on_batch``, videos).

    Examples
    --------
    >>> import torch
    >>> from veil.torch import NightGlow
    >>> NightGlow(p=1.0, seed=0)(torch.rand(3, 32, 32)).shape
    torch.Size([3, 32, 32])
    """

    _preset = "NightGlow"

    def _render(self, x: torch.Tensor, params: list[dict[str, Any]],
                depth: torch.Tensor | None) -> torch.Tensor:
        del depth  # the lights are taken at one distance

        def col(key: str) -> torch.Tensor:
            return torch.as_tensor([p[key] for p in params], dtype=x.dtype, device=x.device)

        return glow(x, col("T"), col("q"), threshold=col("threshold"),
                    glow_scale=self.glow_scale,
                    pixel_angle=self.sampler._pixel_angle(x.shape[-1]))
