"""Batched, differentiable simulation of participating media on PyTorch tensors.

The NumPy functions of :mod:`veil.simulate` work on one ``(H, W, C)`` image at a time. This
module runs the same image formation (SPEC §4 applications, §5) on batches of
``(B, C, H, W)`` tensors, with per-sample parameters, on whatever device the input lives
(CPU or CUDA; nothing here assumes CUDA), and differentiably with respect to the image *and*
the medium parameters (optical thickness, forward-scattering ``q``, extinction, ambient light),
so that the medium can be fitted by gradient descent or sampled inside a training graph.

- :func:`fft_convolve` — per-sample, per-channel convolution by real FFT (``torch.fft.rfft2``)
  with the border convention of :func:`veil.simulate.convolve`.
- :func:`apsf_kernel` — the calibrated generalized-Gaussian APSF of :mod:`veil.apsf` re-written
  in torch, so that it is differentiable in ``T`` and ``q``.
- :func:`weather` — SPEC §4 application 1: ``g = f * h_{T,q}`` with the energy-conserving
  image-formation kernel.
- :func:`medium` — SPEC §5: attenuation with the depth-dependent multiple-scattering spread plus
  ambient light, by depth layers with *soft* (linear) layer weights so that the result stays
  differentiable in depth and extinction.
- :class:`Fog`, :class:`Haze`, ... — transforms with torchvision v2's calling conventions
  (``torch.nn.Module`` subclasses: they work in ``v2.Compose`` and pass ``tv_tensors`` masks,
  boxes and keypoints through), drawing from torch's generator, picklable for DataLoader
  workers. torchvision is not imported (``HAS_TORCHVISION`` imports it when read).

PyTorch is an optional dependency (``pip install 'veil[torch]'``); ``import veil`` never
imports it, only ``import veil.torch`` does.

Notes
-----
The package is called ``veil.torch``; inside it ``import torch`` is an absolute import
(Python 3) and binds the real PyTorch package, never this package. Its modules:
``_convolution`` (padding, FFT convolution, tensor checks), ``_kernels`` (the calibrated APSF
with its derivatives), ``_render`` (weather, medium, glow) and ``_transforms`` (the
transform classes).
"""

from __future__ import annotations

from typing import Any

try:
    import torch  # noqa: F401  (the real PyTorch: absolute import)
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError("veil.torch needs PyTorch; install it with pip install 'veil[torch]' "
                      "(torch==2.13.0)") from exc

from ._convolution import fft_convolve, pad
from ._kernels import apsf_kernel
from ._render import from_media, glow, layer_weights, medium, weather
from ._transforms import (
    TRANSFORMS,
    Fog,
    Haze,
    LensBlur,
    Mist,
    MistyGlass,
    NightGlow,
    RainVeil,
    Underwater,
)

__all__ = [
    "HAS_TORCHVISION",
    "TRANSFORMS",
    "Fog",
    "Haze",
    "LensBlur",
    "Mist",
    "MistyGlass",
    "NightGlow",
    "RainVeil",
    "Underwater",
    "apsf_kernel",
    "fft_convolve",
    "from_media",
    "glow",
    "layer_weights",
    "medium",
    "pad",
    "weather",
]


def __getattr__(name: str) -> Any:
    # HAS_TORCHVISION imports torchvision, so only when asked (import veil.torch does not)
    if name == "HAS_TORCHVISION":
        from ._transforms import has_torchvision

        return has_torchvision()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
