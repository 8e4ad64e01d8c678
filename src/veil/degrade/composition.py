"""Chains of degradations: :data:`FUNCTIONS` by name, :class:`Degradation`, :func:`compose`."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_choice
from ._frame import rng_from_seed
from .blurring import blur, gaussian_blur, pillbox_blur
from .geometry import anisotropic_scale, embed, rotate, scale, stretch, translate
from .photometric import add_noise, contrast

__all__ = ["FUNCTIONS", "Degradation", "compose"]

#: Degradations by name, for :class:`Degradation` and the CLI.
FUNCTIONS: dict[str, Callable[..., np.ndarray]] = {
    "contrast": contrast,
    "translate": translate,
    "scale": scale,
    "anisotropic_scale": anisotropic_scale,
    "stretch": stretch,
    "rotate": rotate,
    "gaussian_blur": gaussian_blur,
    "pillbox_blur": pillbox_blur,
    "blur": blur,
    "add_noise": add_noise,
    "embed": embed,
}


@dataclass(frozen=True)
class Degradation:
    """One degradation step: a function of :data:`FUNCTIONS` by name, and its parameters.

    Parameters
    ----------
    kind : str
        A key of :data:`FUNCTIONS` (``"rotate"``, ``"gaussian_blur"``, ...).
    params : mapping
        Keyword arguments of that function (without the image).

    Examples
    --------
    >>> d = Degradation("contrast", {"eta": 2.0})
    >>> d.apply(np.ones((1, 2)))
    array([[2., 2.]])
    """

    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice(self.kind, "kind", FUNCTIONS)
        if not isinstance(self.params, Mapping):
            raise VeilError(f"params must be a mapping of keyword arguments, "
                            f"got {type(self.params).__name__}")
        sig = inspect.signature(FUNCTIONS[self.kind])
        names = [p for p in sig.parameters if p != "image"]
        for key in self.params:
            if key not in names:
                raise VeilError(f"{self.kind} has no parameter {key!r}; accepted: "
                                + ", ".join(names))

    def apply(self, image: Any, *, seed: int | np.random.Generator | None = None
              ) -> np.ndarray:
        """Apply to ``image``; ``seed`` is used by random steps without their own seed."""
        kwargs = dict(self.params)
        if "seed" in inspect.signature(FUNCTIONS[self.kind]).parameters:
            kwargs.setdefault("seed", seed)
        return FUNCTIONS[self.kind](image, **kwargs)


Step = Degradation | tuple[Callable[..., np.ndarray] | str, Mapping[str, Any]]


def compose(image: Any, steps: Sequence[Step], *,
            seed: int | np.random.Generator | None = None) -> np.ndarray:
    """Apply degradations one after another.

    Parameters
    ----------
    image : array_like
        The input image.
    steps : sequence
        Each a :class:`Degradation`, or a pair ``(function_or_name, kwargs)``.
    seed : int or numpy.random.Generator, optional
        Seeds every random step that has no ``seed`` of its own (each gets an independent
        stream drawn from this one, so the whole chain is reproducible).

    Returns
    -------
    ndarray
        The degraded image.

    Raises
    ------
    VeilError
        A malformed step, an unknown name, or an error of a step.

    Examples
    --------
    >>> f = embed(np.ones((8, 8)), pad=8)
    >>> g = compose(f, [("contrast", {"eta": 2.0}), (gaussian_blur, {"sigma": 1.0}),
    ...                 ("add_noise", {"sigma": 0.01})], seed=1)
    >>> g.shape
    (24, 24)
    """
    if isinstance(steps, (Degradation, str)) or not isinstance(steps, Sequence):
        raise VeilError("steps must be a list of Degradation objects or (function, kwargs) "
                        "pairs")
    rng = rng_from_seed(seed)
    out = image
    for i, step in enumerate(steps):
        if isinstance(step, Degradation):
            out = step.apply(out, seed=int(rng.integers(2**63)))
            continue
        try:
            fn, kwargs = step
        except (TypeError, ValueError):
            raise VeilError(f"steps[{i}] must be a Degradation or a (function, kwargs) pair, "
                            f"got {step!r}") from None
        if isinstance(fn, str):
            fn = FUNCTIONS[check_choice(fn, f"steps[{i}] name", FUNCTIONS)]
        if not callable(fn) or not isinstance(kwargs, Mapping):
            raise VeilError(f"steps[{i}] must be (callable or name, dict of kwargs)")
        kw = dict(kwargs)
        try:
            takes_seed = "seed" in inspect.signature(fn).parameters
        except (TypeError, ValueError):
            takes_seed = False
        if takes_seed:
            kw.setdefault("seed", int(rng.integers(2**63)))
        out = fn(out, **kw)
    return np.asarray(out)
