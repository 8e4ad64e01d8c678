"""Tensor-product B-splines evaluated at one point with plain NumPy (a private leaf module).

The calibration tables of :mod:`veil.apsf` are interpolating splines over ``(T, q)``, each
evaluated at one point per ``(T, q)``. A SciPy spline object costs tens of microseconds per
call in argument handling; here the nonzero basis values of each axis are computed once per
point (the Cox–de Boor recurrence, as FITPACK's ``fpbspl``) and contracted with the
coefficients of every spline that shares the knots in one product.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np


def basis(knots: Sequence[float], degree: int, x: float) -> tuple[int, list[float]]:
    """``(first, values)``: the ``degree + 1`` B-splines nonzero at ``x`` (clamped to the
    base interval ``[knots[degree], knots[-degree - 1]]``), coefficients ``first`` onwards.

    ``knots`` must have a non-empty base interval (every spline an interpolation builds).
    """
    left, x = _interval(knots, degree, x)
    if degree == 3:
        return left - 3, _cubic(knots, left, x, _quadratic(knots, left, x))
    values = [1.0]
    for j in range(1, degree + 1):
        grown = [0.0] * (j + 1)
        for i in range(j):
            hi, lo = knots[left + i + 1], knots[left + i + 1 - j]
            f = values[i] / (hi - lo)
            grown[i] += f * (hi - x)
            grown[i + 1] = f * (x - lo)
        values = grown
    return left - degree, values


def _interval(knots: Sequence[float], degree: int, x: float) -> tuple[int, float]:
    """``(left, x)``: the knot interval holding ``x``, clamped to the base interval."""
    last = len(knots) - degree - 1
    x = min(max(x, knots[degree]), knots[last])
    return min(max(bisect.bisect_right(knots, x) - 1, degree), last - 1), x


def _quadratic(t: Sequence[float], left: int, x: float) -> tuple[float, float, float]:
    """The recurrence of :func:`basis` up to degree 2 (unrolled, the same operations): the
    quadratic B-splines ``left − 2 … left`` at ``x``."""
    t_m1, t_0, t_1, t_2 = t[left - 1:left + 3]
    f = 1.0 / (t_1 - t_0)
    g0, g1 = f * (t_1 - x), f * (x - t_0)
    f = g0 / (t_1 - t_m1)
    h0, h1 = f * (t_1 - x), f * (x - t_m1)
    f = g1 / (t_2 - t_0)
    h1 += f * (t_2 - x)
    return h0, h1, f * (x - t_0)


def _cubic(t: Sequence[float], left: int, x: float, quadratic: tuple[float, float, float]
           ) -> list[float]:
    """The recurrence's last step for ``degree = 3`` from its quadratic values."""
    t_m2, t_m1, t_0, t_1, t_2, t_3 = t[left - 2:left + 4]
    h0, h1, h2 = quadratic
    f = h0 / (t_1 - t_m2)
    b0, b1 = f * (t_1 - x), f * (x - t_m2)
    f = h1 / (t_2 - t_m1)
    b1 += f * (t_2 - x)
    b2 = f * (x - t_m1)
    f = h2 / (t_3 - t_0)
    b2 += f * (t_3 - x)
    return [b0, b1, b2, f * (x - t_0)]


def cubic_with_derivative(knots: Sequence[float], x: float
                          ) -> tuple[int, list[float], list[float]]:
    """``(first, values, derivatives)``: the 4 cubic B-splines nonzero at ``x`` (clamped as
    in :func:`basis`) and their derivatives, ``B'_m = 3 (B_{m,2} / (t_{m+3} − t_m) −
    B_{m+1,2} / (t_{m+4} − t_{m+1}))`` (de Boor) from the recurrence's quadratic values."""
    left, x = _interval(knots, 3, x)
    quad = _quadratic(knots, left, x)
    h0, h1, h2 = quad
    t_m2, t_m1, t_0, t_1, t_2, t_3 = knots[left - 2:left + 4]
    a0, a1, a2 = 3.0 * h0 / (t_1 - t_m2), 3.0 * h1 / (t_2 - t_m1), 3.0 * h2 / (t_3 - t_0)
    return left - 3, _cubic(knots, left, x, quad), [-a0, a0 - a1, a1 - a2, a2]


class TensorSpline:
    """Splines over two axes sharing their knots: ``coefficients`` ``(n_x, n_y, values)``.

    The terms are summed in the order SciPy's evaluators sum them (coefficient by
    coefficient, the ``x`` index outer), each term formed as FITPACK's ``bispev`` does,
    ``(c · b_x) · b_y`` (``pairwise_basis`` false: ``RectBivariateSpline``), or as
    ``NdBSpline`` does, ``c · (b_x · b_y)``: the values are SciPy's to the last bit, which
    matters where a caller amplifies them (extrapolating cubic splines in ``veil.apsf._single``).
    """

    def __init__(self, knots_x: Sequence[float], knots_y: Sequence[float], degree_x: int,
                 degree_y: int, coefficients: np.ndarray, *, pairwise_basis: bool = False
                 ) -> None:
        self.knots_x, self.knots_y = tuple(map(float, knots_x)), tuple(map(float, knots_y))
        self.degree_x, self.degree_y = int(degree_x), int(degree_y)
        self.pairwise_basis = pairwise_basis
        n_x, n_y = degree_x + 1, degree_y + 1
        c = np.asarray(coefficients, dtype=np.float64)
        c = c.reshape((*c.shape[:2], -1))
        # The (n_x · n_y, values) block of coefficients of every pair of knot intervals,
        # contiguous, in the order its terms are summed.
        self._blocks = np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(
            c, (n_x, n_y), axis=(0, 1)).transpose(0, 1, 3, 4, 2)).reshape(
            c.shape[0] - n_x + 1, c.shape[1] - n_y + 1, n_x * n_y, c.shape[2])

    def __call__(self, x: float, y: float) -> np.ndarray:
        """Every spline's value at ``(x, y)`` (clamped to the knots' base box)."""
        return self.many([x], [y])[0]

    def many(self, xs: Sequence[float], ys: Sequence[float]) -> np.ndarray:
        """Every spline's value at each point ``(xs[k], ys[k])``, one row each (each row as
        the point alone gives it)."""
        first_x, first_y, weight_x, weight_y = [], [], [], []
        for x, y in zip(xs, ys):
            ix, bx = basis(self.knots_x, self.degree_x, x)
            iy, by = basis(self.knots_y, self.degree_y, y)
            first_x.append(ix)
            first_y.append(iy)
            if self.pairwise_basis:
                weight_x.append([u * v for u in bx for v in by])
            else:
                weight_x.append([u for u in bx for _ in by])
                weight_y.append(by * len(bx))
        blocks = (self._blocks[first_x[0], first_y[0]][None] if len(first_x) == 1
                  else self._blocks[first_x, first_y])
        terms = blocks * np.array(weight_x)[:, :, None]
        if not self.pairwise_basis:
            terms *= np.array(weight_y)[:, :, None]
        # A reduction over a leading axis adds the terms one after another.
        return np.add.reduce(terms, axis=1)
