"""torchvision-v2-style transforms: the presets of :mod:`veil.augment` on tensors."""

from __future__ import annotations

from typing import Any

import torch

from .._errors import VeilError
from ._render import _depth_tensor, from_media, glow, medium

# --------------------------------------------------------------------------------------------
# torchvision-v2-style transforms
# --------------------------------------------------------------------------------------------

def _torchvision() -> Any:
    """``(v2, tv_tensors)`` when torchvision imports, else None (any failure counts)."""
    try:
        from torchvision import tv_tensors
        from torchvision.transforms import v2
    except Exception:  # not installed, or a build that does not match this torch
        return None
    return v2, tv_tensors


_TV = _torchvision()
_Base: Any = _TV[0].Transform if _TV is not None else torch.nn.Module


def _synthetic_depth(shape: tuple[int, int], like: torch.Tensor) -> torch.Tensor:
    from ..augment import synthetic_depth

    return torch.as_tensor(synthetic_depth(shape), dtype=like.dtype, device=like.device)


class _MediumTransform(_Base):
    """A veil.augment preset drawn per sample and rendered on tensors by veil.torch."""

    _preset = "Fog"

    def __init__(self, *args: Any, p: float = 0.5, seed: int | None = None,
                 glow_scale: int | str = "auto", **kwargs: Any) -> None:
        super().__init__()
        from ..augment import _transforms as _augment_transforms

        # the sampler: the NumPy transform's ranges, seeding and medium construction
        self.sampler = _augment_transforms.PLAIN[self._preset](*args, p=p, seed=seed, **kwargs)
        self.glow_scale = glow_scale
        self.p = self.sampler.p

    def extra_repr(self) -> str:
        args = self.sampler.get_transform_init_args()
        return ", ".join(f"{k}={v!r}" for k, v in {"p": self.p, **args}.items())

    # -- the work ----------------------------------------------------------------------------
    def _draw(self, n: int) -> list[dict[str, Any] | None]:
        s = self.sampler
        return [s.get_params() if s.should_apply() else None for _ in range(n)]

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

    def _apply(self, img: torch.Tensor, depth: Any = None) -> torch.Tensor:
        if not isinstance(img, torch.Tensor):
            raise VeilError(f"expected an image tensor (C, H, W) or (B, C, H, W), got "
                            f"{type(img).__name__}")
        single = img.ndim == 3
        x = img[None] if single else img
        if x.ndim != 4:
            raise VeilError(f"image tensors must be (C, H, W) or (B, C, H, W), got shape "
                            f"{tuple(img.shape)}")
        integer = not x.is_floating_point()
        if integer:
            top = float(torch.iinfo(x.dtype).max)
            xf = x.to(torch.float32) / top
        else:
            xf = x
        plain = xf.as_subclass(torch.Tensor) if type(xf) is not torch.Tensor else xf
        params = self._draw(plain.shape[0])
        idx = [i for i, p in enumerate(params) if p is not None]
        if not idx:
            return img
        d = None
        if depth is not None:
            d = _depth_tensor(depth.as_subclass(torch.Tensor) if isinstance(depth, torch.Tensor)
                              else depth, plain)
            d = d[idx]
        sel = plain[idx]
        drawn: list[dict[str, Any]] = [p for p in params if p is not None]
        res = self._render(sel, drawn, d)
        out = plain.clone()
        out[idx] = res.to(out.dtype)
        if integer:
            out = (out * top).round().clamp(0, top).to(x.dtype)
        out = out[0] if single else out
        if type(img) is not torch.Tensor:   # a tv_tensors.Image stays an Image
            out = out.as_subclass(type(img))
        return out

    # -- calling conventions -----------------------------------------------------------------
    def _passes(self, inpt: Any) -> bool:
        if _TV is not None:
            tvt = _TV[1]
            if isinstance(inpt, tvt.TVTensor) and not isinstance(inpt, (tvt.Image, tvt.Video)):
                return True   # masks, boxes, keypoints: geometry is unchanged
        return not isinstance(inpt, torch.Tensor)

    if _TV is not None:
        def forward(self, *inputs: Any) -> Any:
            depth = None
            if len(inputs) == 1 and isinstance(inputs[0], dict) and "depth" in inputs[0]:
                sample = dict(inputs[0])
                depth = sample.pop("depth")
                self._depth = depth
                try:
                    out = super().forward(sample)
                finally:
                    self._depth = None
                out["depth"] = depth
                return out
            self._depth = None
            return super().forward(*inputs)

        def make_params(self, flat_inputs: list[Any]) -> dict[str, Any]:
            del flat_inputs  # the draws happen per image tensor, in transform()
            return {}

        def transform(self, inpt: Any, params: dict[str, Any]) -> Any:
            del params  # empty: see make_params
            if self._passes(inpt):
                return inpt
            return self._apply(inpt, getattr(self, "_depth", None))

        # torchvision < 0.21 names
        _get_params = make_params
        _transform = transform
    else:
        def forward(self, *inputs: Any) -> Any:
            """``t(img)``, ``t(img, target, ...)`` or ``t({"image": ..., "depth": ..., ...})``.

            The first tensor (or the ``"image"`` entry) is transformed; everything else is
            returned unchanged (torchvision's convention for pure tensors).
            """
            if len(inputs) == 1 and isinstance(inputs[0], dict):
                sample = dict(inputs[0])
                if "image" not in sample:
                    raise VeilError("a dict sample needs an 'image' entry")
                sample["image"] = self._apply(sample["image"], sample.get("depth"))
                return sample
            if not inputs:
                raise VeilError("call the transform with an image tensor")
            first = self._apply(inputs[0])
            return first if len(inputs) == 1 else (first, *inputs[1:])


def _make(name: str, doc: str) -> type:
    cls = type(name, (_MediumTransform,), {"_preset": name, "__doc__": doc,
                                           "__module__": __name__, "__qualname__": name})
    return cls


_TDOC = """{name} on tensors: ``veil.augment.{name}``'s parameters, drawn per sample.

    Accepts the arguments of :class:`veil.augment.{name}` (ranges, ``p``, ``seed``) plus
    ``glow_scale``; renders with :func:`veil.torch.{fn}` on the input's device. Call it on a
    ``(C, H, W)`` or ``(B, C, H, W)`` tensor (uint8 or float in [0, 1]; dtype kept), a tuple
    ``(image, target, ...)`` (only the image changes) or a dict with ``"image"`` (and an
    optional ``"depth"`` in metres). In a batch each sample draws its own parameters and its
    own ``p`` decision. With torchvision installed the class is a
    ``torchvision.transforms.v2.Transform`` (``tv_tensors.Mask``, boxes and keypoints pass
    through); without it a ``torch.nn.Module`` with the same conventions.

    Examples
    --------
    >>> import torch
    >>> from veil.torch import {name}
    >>> t = {name}(p=1.0, seed=0)
    >>> x = torch.rand(2, 3, 32, 32)
    >>> t(x).shape
    torch.Size([2, 3, 32, 32])
    """

Fog = _make("Fog", _TDOC.format(name="Fog", fn="medium"))
Haze = _make("Haze", _TDOC.format(name="Haze", fn="medium"))
Mist = _make("Mist", _TDOC.format(name="Mist", fn="medium"))
RainVeil = _make("RainVeil", _TDOC.format(name="RainVeil", fn="medium"))
Underwater = _make("Underwater", _TDOC.format(name="Underwater", fn="medium"))
MistyGlass = _make("MistyGlass", _TDOC.format(name="MistyGlass", fn="medium"))
LensBlur = _make("LensBlur", _TDOC.format(name="LensBlur", fn="medium"))


class NightGlow(_MediumTransform):
    """NightGlow on tensors: ``veil.augment.NightGlow``'s parameters, drawn per sample.

    Renders with :func:`veil.torch.glow`; otherwise as :class:`Fog` (calling conventions,
    torchvision / ``nn.Module`` base, per-sample ``p``).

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


TRANSFORMS = ("Fog", "Haze", "Mist", "RainVeil", "NightGlow", "Underwater", "MistyGlass",
              "LensBlur")
HAS_TORCHVISION = _TV is not None
