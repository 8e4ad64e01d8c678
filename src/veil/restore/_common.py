"""Helpers shared by the restoration modules (private): argument checks, the output dtype,
and the dark channel prior's transmission."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import _validate
from .._convolution import channel_values
from .._dark import dark_channel as dark_channel_map
from .._errors import VeilError
from .._guided import auto_subsample, guided_filter


def guided_subsample(subsample: Any, shape: tuple[int, int], radius: int) -> int:
    if subsample == "auto" or subsample is None:
        return auto_subsample(shape, radius)
    return _validate.check_int(subsample, "subsample", minimum=1)


def check_ambient(ambient: Any, n: int) -> np.ndarray:
    a = channel_values(ambient, "ambient")
    if a.size not in (1, n):
        raise VeilError(f"ambient must be a scalar or {n} values (one per channel), "
                        f"got {ambient!r}")
    for v in a:
        _validate.check_scalar(v, "ambient", low=0.0)
    return np.broadcast_to(a, (n,)).astype(np.float64)


def dcp_transmission(f: np.ndarray, amb: np.ndarray, patch: int, omega: float, refine: bool,
                      radius: int, eps: float, subsample: int) -> np.ndarray:
    # He, Sun & Tang eq. (12): t = 1 − ω · dark(I / A); refined by the guided filter (TPAMI
    # 2013 §4.2, replacing the soft matting of the 2009 paper).
    t = 1.0 - omega * dark_channel_map(f / np.maximum(amb, 1e-6), patch)
    if refine:
        guide = f if f.shape[-1] == 3 else f.mean(axis=-1)
        t = guided_filter(guide, t, radius, eps, subsample=subsample)
    return np.clip(t, 0.0, 1.0)



def restore_output(out: np.ndarray, image: Any, channel_axis: int | None) -> np.ndarray:
    if np.ndim(image) == 3 and channel_axis is not None and channel_axis not in (-1, 2):
        out = np.moveaxis(out, -1, channel_axis)
    return _validate.restore_dtype(out, image)


