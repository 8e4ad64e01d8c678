"""Input validation shared by every public function (SPEC §0).

Every check raises :class:`veil.VeilError` with a message that names the argument, says what
it was and what is accepted. Public functions call these helpers instead of letting a NumPy
traceback or a silent NaN escape.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ._errors import VeilError

__all__ = [
    "as_float_image",
    "channels_last",
    "check_bool",
    "check_channels_last",
    "check_choice",
    "check_finite",
    "check_int",
    "check_orders",
    "check_scalar",
    "from_float",
    "looks_channel_first",
    "restore_dtype",
]


def _describe(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"array of shape {value.shape} and dtype {value.dtype}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise if ``arr`` holds NaN or ±Inf."""
    if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise VeilError(f"{name} contains {bad} non-finite value(s) (NaN or Inf); "
                        "only finite values are accepted")


def as_array(image: Any, name: str = "image") -> np.ndarray:
    """``np.asarray(image)``, or :class:`VeilError` for what NumPy cannot read as an array
    (None, strings, ragged nested lists); no other check."""
    if isinstance(image, (str, bytes)) or image is None:
        raise VeilError(f"{name} must be a numeric array, got {_describe(image)}")
    try:
        return np.asarray(image)
    except (ValueError, TypeError) as exc:    # ragged nested lists, objects NumPy refuses
        raise VeilError(f"{name} must be a rectangular numeric array, got "
                        f"{_describe(image)} ({exc})") from None


def as_float_image(
    image: Any,
    name: str = "image",
    *,
    min_ndim: int = 2,
    max_ndim: int | None = None,
    dtype: type = np.float64,
    allow_constant: bool = True,
    axes: tuple[int, ...] | None = None,
) -> np.ndarray:
    """Validate an image (or batch) and return it as a float array.

    Integer inputs are scaled to [0, 1] (uint8 / 255, uint16 / 65535, other integer types
    by their maximum); booleans become 0 / 1; floating inputs are used as given (SPEC §0).
    ``axes``: the result is ``transpose(axes)`` of that, C-contiguous, made in the same pass
    (a channel-first copy for the transforms without a second full-size pass).

    Raises
    ------
    VeilError
        Not numeric, fewer than ``min_ndim`` or more than ``max_ndim`` axes, an empty axis,
        non-finite values, or (when ``allow_constant`` is false) a constant image.
    """
    arr = as_array(image, name)
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be a real numeric array (bool, integer or float), "
                        f"got dtype {arr.dtype}")
    if arr.ndim < min_ndim or (max_ndim is not None and arr.ndim > max_ndim):
        want = f"{min_ndim}" if max_ndim == min_ndim else (
            f"at least {min_ndim}" if max_ndim is None else f"{min_ndim} to {max_ndim}")
        raise VeilError(f"{name} must have {want} dimensions, got shape {arr.shape}")
    if arr.size == 0:
        raise VeilError(f"{name} is empty (shape {arr.shape}); every axis needs length >= 1")
    out: np.ndarray
    if axes is not None:
        if sorted(axes) != list(range(arr.ndim)):
            raise VeilError(f"axes {axes!r} is not a permutation of {arr.ndim} axes")
        view = arr.transpose(axes)
    if arr.dtype.kind == "b":
        out = arr.astype(dtype) if axes is None else view.astype(dtype, order="C")
    elif arr.dtype.kind in "iu":
        info = np.iinfo(arr.dtype)
        if arr.dtype.kind == "i" and arr.min() < 0:
            raise VeilError(f"{name} has negative values in a signed integer array; "
                            "integer images must be non-negative intensities")
        # one pass (the cast happens inside the ufunc): the same values as astype, then /
        if axes is None:
            out = np.divide(arr, float(info.max), dtype=dtype)
        else:
            out = np.empty(view.shape, dtype=dtype)
            np.divide(view, float(info.max), out=out, dtype=dtype)
    else:
        check_finite(arr, name)
        out = arr.astype(dtype, copy=False) if axes is None else \
            np.ascontiguousarray(view, dtype=dtype)
    if not allow_constant and out.size > 0 and np.ptp(out) == 0:
        raise VeilError(f"{name} is constant (every value {out.flat[0]!r}); "
                        "this operation needs an image with some variation")
    return out


def from_float(out: np.ndarray, like_dtype: np.dtype) -> np.ndarray:
    """Convert a float result back to ``like_dtype`` (clip and round for integers)."""
    like_dtype = np.dtype(like_dtype)
    if like_dtype.kind in "iu":
        info = np.iinfo(like_dtype)
        return np.clip(np.rint(out * float(info.max)), 0, info.max).astype(like_dtype)
    if like_dtype.kind == "b":
        return out >= 0.5
    return out.astype(like_dtype, copy=False)


def restore_dtype(out: np.ndarray, like: Any) -> np.ndarray:
    """Give a float result the dtype family of the input ``like`` (SPEC §0)."""
    return from_float(out, np.asarray(like).dtype)


def looks_channel_first(shape: tuple[int, ...]) -> bool:
    """Whether a 3-D ``shape`` reads as (C, H, W): C in 1-4, H and W ≥ 8·C, W not in 1-4."""
    if len(shape) != 3:
        return False
    lead, height, width = (int(n) for n in shape)
    return 1 <= lead <= 4 and height >= 8 * lead and width >= 8 * lead and width > 4


def check_channels_last(arr: Any, name: str = "image") -> None:
    """Refuse a channel-first ``(C, H, W)`` array given where ``(H, W, C)`` is expected.

    A ``(3, 480, 640)`` array would otherwise be taken as 3 rows of 480 pixels with 640
    channels. Raises :class:`VeilError` naming ``channel_axis``.
    """
    shape = tuple(np.shape(arr))
    if looks_channel_first(shape):
        raise VeilError(
            f"{name} has shape {shape}, which looks channel-first ({shape[0]} channel(s) of "
            f"{shape[1]}x{shape[2]}); veil expects channels last: pass channel_axis=0 or "
            f"np.moveaxis({name}, 0, -1) (if the last axis really holds {shape[2]} channels, "
            "pass channel_axis=2)")


def channels_last(arr: np.ndarray, channel_axis: int | None, name: str = "image") -> np.ndarray:
    """Move ``channel_axis`` to the end (a view); ``None`` leaves ``arr`` untouched.

    With the default ``channel_axis=-1`` a 3-D array that looks channel-first is refused
    (:func:`check_channels_last`); an explicit non-negative axis is taken as given.
    """
    if channel_axis is None:
        return arr
    ax = check_int(channel_axis, "channel_axis", minimum=-arr.ndim)
    if ax >= arr.ndim:
        raise VeilError(f"channel_axis={channel_axis} is out of range for {name} with "
                        f"{arr.ndim} dimensions (accepted: {-arr.ndim}..{arr.ndim - 1})")
    if ax == -1:
        check_channels_last(arr, name)
    return np.moveaxis(arr, ax, -1)


def check_scalar(
    value: Any,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Validate a finite real scalar within ``[low, high]`` (open ends on request)."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.generic)):
        if not (isinstance(value, np.ndarray) and value.ndim == 0):
            raise VeilError(f"{name} must be a real number, got {_describe(value)}")
    v = float(value)
    lo_txt = "" if low is None else ("(" if low_open else "[") + f"{low:g}"
    hi_txt = "" if high is None else f"{high:g}" + (")" if high_open else "]")
    rng = f"{lo_txt or '(-inf'}, {hi_txt or 'inf)'}"
    if not math.isfinite(v):
        raise VeilError(f"{name} must be finite, got {v!r}; accepted range {rng}")
    if low is not None and (v < low or (low_open and v == low)):
        raise VeilError(f"{name}={v:g} is out of range; accepted range {rng}")
    if high is not None and (v > high or (high_open and v == high)):
        raise VeilError(f"{name}={v:g} is out of range; accepted range {rng}")
    return v


def check_int(value: Any, name: str, *, minimum: int | None = None,
              maximum: int | None = None) -> int:
    """Validate an integer (Python or NumPy, not bool, not a float with a fraction)."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise VeilError(f"{name} must be an integer, got {_describe(value)}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise VeilError(f"{name}={v} is too small; accepted: integers >= {minimum}"
                        + ("" if maximum is None else f" and <= {maximum}"))
    if maximum is not None and v > maximum:
        raise VeilError(f"{name}={v} is too large; accepted: integers <= {maximum}"
                        + ("" if minimum is None else f" and >= {minimum}"))
    return v


def check_bool(value: Any, name: str) -> bool:
    """Validate a flag: ``True`` / ``False`` (NumPy booleans too), not a truthy string."""
    if not isinstance(value, (bool, np.bool_)):
        raise VeilError(f"{name} must be True or False, got {_describe(value)}")
    return bool(value)


def check_choice(value: Any, name: str, choices: Iterable[str]) -> str:
    """Validate that ``value`` is one of ``choices`` (strings)."""
    options = list(choices)
    if not isinstance(value, str) or value not in options:
        raise VeilError(f"{name}={_describe(value)} is not accepted; choose one of "
                        + ", ".join(repr(c) for c in options))
    return value


def check_orders(orders: Any, name: str = "orders", *, integer: bool = True,
                 minimum: int = 0) -> list[tuple[int, int]]:
    """Validate a list of ``(s, v)`` order pairs; a single pair is accepted too."""
    if isinstance(orders, np.ndarray):
        orders = orders.tolist()
    if (isinstance(orders, Sequence) and len(orders) == 2
            and all(isinstance(o, (numbers.Number, np.generic)) for o in orders)):
        orders = [tuple(orders)]
    try:
        pairs = [tuple(p) for p in orders]
    except TypeError:
        raise VeilError(f"{name} must be a sequence of (s, v) pairs, got {_describe(orders)}"
                        ) from None
    if not pairs:
        raise VeilError(f"{name} is empty; give at least one (s, v) pair")
    out: list[Any] = []     # (int, int) pairs, or (float, float) with integer=False
    for p in pairs:
        if len(p) != 2:
            raise VeilError(f"{name} must hold (s, v) pairs, got {p!r}")
        if integer:
            out.append((check_int(p[0], f"{name} entry s", minimum=minimum),
                        check_int(p[1], f"{name} entry v", minimum=minimum)))
        else:
            out.append((check_scalar(p[0], f"{name} entry s"),
                        check_scalar(p[1], f"{name} entry v")))
    return out
