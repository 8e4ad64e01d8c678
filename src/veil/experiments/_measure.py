"""Feature measurements shared by the invariance report and the thesis tables."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._errors import VeilError
from ..matching import Descriptor, signed_log

__all__ = ["describe_or_nan", "matching_log_domain"]


def describe_or_nan(images: Sequence[np.ndarray], desc: Descriptor) -> np.ndarray:
    """Features with NaN rows (instead of an error) where an image gives non-finite ones."""
    out = np.full((len(images), desc.n_features), np.nan)
    groups: dict[tuple[int, ...], list[int]] = {}
    for i, im in enumerate(images):
        groups.setdefault(im.shape, []).append(i)
    for shape, idx in groups.items():
        step = max(1, 8_000_000 // int(np.prod(shape)))
        for k in range(0, len(idx), step):
            chunk = idx[k:k + step]
            try:
                out[chunk] = desc.compute(np.stack([images[i] for i in chunk]))
            except VeilError:
                for i in chunk:  # isolate the bad image(s)
                    try:
                        out[i] = desc.compute(images[i][None])[0]
                    except VeilError:
                        pass
    out[~np.all(np.isfinite(out), axis=1)] = np.nan
    return out


def matching_log_domain(x: np.ndarray, db: np.ndarray, floor_rel: float = 1e-2) -> np.ndarray:
    """The signed-log map :func:`veil.matching.match` uses, with the database's floor."""
    med = np.median(np.abs(db), axis=0)
    big = np.max(np.abs(db), axis=0)
    floor = floor_rel * np.where(med > 0, med, np.where(big > 0, big, 1.0))
    return signed_log(x, floor)
