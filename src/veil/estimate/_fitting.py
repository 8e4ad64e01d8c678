"""What every pair fit returns, and its standard errors from the Jacobian (private)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: Typical magnitudes of changes in (T1, q1, T2, q2): the fits' ``x_scale``.
PARAMETER_SCALE = np.array([1.0, 0.05, 1.0, 0.05])
PARAMETER_SCALE.setflags(write=False)


@dataclass(frozen=True)
class FitResult:
    """``(T1, q1, T2, q2)``, their standard errors and the fit's verdict."""

    x: np.ndarray
    se: np.ndarray
    residual: float
    determined: bool
    reason: str
    n_bands: int

    @classmethod
    def undetermined(cls, reason: str, n_bands: int) -> FitResult:
        """No estimate: NaN values, infinite errors."""
        return cls(np.full(4, np.nan), np.full(4, np.inf), float("nan"), False, reason,
                   n_bands)


def uncertainty(res: Any, m: int) -> tuple[np.ndarray, bool, str]:
    """Standard errors ``sqrt(diag(s² (JᵀJ)⁻¹))`` of a least-squares result with ``m``
    residuals, whether the Jacobian determines all four parameters, and why not."""
    scale = PARAMETER_SCALE
    jac = np.asarray(res.jac) * scale
    sv = np.linalg.svd(jac, compute_uv=False)
    dof = max(m - 4, 1)
    s2 = max(2.0 * res.cost / dof, 1e-300)
    if sv[0] == 0 or sv[-1] < 1e-6 * sv[0]:
        _, _, vt = np.linalg.svd(jac)
        v = vt[-1] * scale
        v = v / np.abs(v).max()
        combo = ", ".join(f"{c:+.2f}·{n}" for c, n in zip(v, ("T1", "q1", "T2", "q2")))
        return (np.full(4, np.inf), False,
                f"the pair does not determine all four parameters: the data are "
                f"insensitive to the direction ({combo}) (Jacobian singular values "
                f"{sv[-1]:.2g} / {sv[0]:.2g})")
    cov = np.linalg.pinv(jac.T @ jac) * s2
    se = np.sqrt(np.maximum(np.diag(cov), 0)) * scale
    return se, True, ""
