"""Per-image parameters: fixed values, seeded random draws and rows of a CSV file.

A draw (:class:`Uniform`, :class:`LogUniform`, :class:`Choice`) is made with a random stream
derived from ``(seed, relative path)`` only (:func:`image_seed`), so an image gets the same
parameters whatever the scheduling order, the worker count or the other inputs.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_int, check_scalar
from ._common import plain

__all__ = ["DISTRIBUTIONS", "Choice", "LogUniform", "Uniform", "image_params", "image_seed",
           "read_params_csv"]


@dataclass(frozen=True)
class Uniform:
    """A parameter drawn uniformly from ``[low, high]`` for each image.

    Examples
    --------
    >>> Uniform(20, 200).sample(np.random.default_rng(0))
    134.6...
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        lo = check_scalar(self.low, "Uniform low")
        check_scalar(self.high, "Uniform high", low=lo)

    def sample(self, rng: np.random.Generator) -> float:
        """One draw from ``rng``."""
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class LogUniform:
    """A positive parameter whose logarithm is uniform on ``[log low, log high]``.

    Examples
    --------
    >>> 20 <= LogUniform(20, 200).sample(np.random.default_rng(0)) <= 200
    True
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        lo = check_scalar(self.low, "LogUniform low", low=0, low_open=True)
        check_scalar(self.high, "LogUniform high", low=lo)

    def sample(self, rng: np.random.Generator) -> float:
        """One draw from ``rng``."""
        return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))


@dataclass(frozen=True)
class Choice:
    """A parameter drawn (with equal probabilities) from a list of values.

    Examples
    --------
    >>> Choice(("fog", "haze")).sample(np.random.default_rng(0)) in ("fog", "haze")
    True
    """

    values: tuple[Any, ...]

    def __post_init__(self) -> None:
        if isinstance(self.values, (str, bytes)) or not isinstance(self.values, Iterable):
            raise VeilError(f"Choice values must be a sequence of values, got {self.values!r}")
        if len(tuple(self.values)) == 0:
            raise VeilError("Choice values is empty; give at least one value")
        object.__setattr__(self, "values", tuple(self.values))

    def sample(self, rng: np.random.Generator) -> Any:
        """One draw from ``rng``."""
        return plain(self.values[int(rng.integers(len(self.values)))])


#: The parameter types that are sampled per image.
DISTRIBUTIONS = (Uniform, LogUniform, Choice)


def image_seed(seed: int, relpath: str) -> np.random.SeedSequence:
    """The random stream of one image: a function of ``(seed, relative path)`` only.

    The relative path is hashed (SHA-256) into the entropy of a
    :class:`numpy.random.SeedSequence`, so draws do not depend on the order in which images
    are listed or processed.

    Examples
    --------
    >>> a = image_seed(0, "a/b.png").generate_state(1)[0]
    >>> b = image_seed(0, "a/b.png").generate_state(1)[0]
    >>> bool(a == b), bool(a == image_seed(1, "a/b.png").generate_state(1)[0])
    (True, False)
    """
    seed = check_int(seed, "seed", minimum=0)
    if not isinstance(relpath, (str, os.PathLike)):
        raise VeilError(f"relpath must be a relative path (str), got {relpath!r}")
    digest = hashlib.sha256(Path(relpath).as_posix().encode("utf-8")).digest()
    return np.random.SeedSequence([seed, int.from_bytes(digest[:16], "little")])


def image_params(params: Mapping[str, Any] | None, seed: int, relpath: str) -> dict[str, Any]:
    """Resolve the parameters of one image: fixed values kept, distributions sampled.

    Parameters
    ----------
    params : mapping or None
        Name → fixed value, or a :class:`Uniform` / :class:`LogUniform` / :class:`Choice`.
    seed : int
        The batch seed (non-negative).
    relpath : str
        The image's path relative to the input root (the second half of its seed).

    Returns
    -------
    dict
        Name → value, JSON-serialisable for plain values.

    Examples
    --------
    >>> p = {"medium": "fog", "visibility": Uniform(20, 200)}
    >>> image_params(p, 0, "x.png") == image_params(p, 0, "x.png")
    True
    >>> image_params(p, 0, "x.png")["medium"]
    'fog'
    """
    out: dict[str, Any] = {}
    if params is not None and not isinstance(params, Mapping):
        raise VeilError(f"params must be a mapping name -> value or distribution, got "
                        f"{params!r}")
    if not params:
        return out
    rng = np.random.default_rng(image_seed(seed, relpath))
    # Sorted names: the draws do not depend on the order of the mapping either.
    for name in sorted(params):
        value = params[name]
        out[name] = value.sample(rng) if isinstance(value, DISTRIBUTIONS) else plain(value)
    return out


def read_params_csv(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Rows of a per-image parameter CSV: ``path`` → {column: value}.

    An empty cell means "use the batch value" and is left out of the row.

    Raises
    ------
    VeilError
        No such file, not a CSV, no ``path`` column, or a path listed twice.
    """
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise VeilError(f"params CSV {p}: no such file")
    try:
        df = pd.read_csv(p)
    except Exception as exc:
        raise VeilError(f"params CSV {p}: not a readable CSV ({type(exc).__name__}: {exc})"
                        ) from None
    if "path" not in df.columns:
        raise VeilError(f"params CSV {p}: needs a 'path' column; found "
                        + ", ".join(map(str, df.columns)))
    if df["path"].duplicated().any():
        dup = df["path"][df["path"].duplicated()].iloc[0]
        raise VeilError(f"params CSV {p}: path {dup!r} appears more than once")
    rows: dict[str, dict[str, Any]] = {}
    for rec in df.to_dict("records"):
        key = str(rec.pop("path"))
        rows[key] = {str(k): plain(v) for k, v in rec.items()
                     if not (isinstance(v, float) and math.isnan(v))}
    return rows
