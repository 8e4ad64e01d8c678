"""The descriptor table of ``veil demo``: the four thesis descriptors on degraded copies.

Kept apart from the CLI so the report can reuse the rows (:func:`descriptor_table`) and the
text rendering (:func:`format_table`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import invariants as inv
from ._validate import as_float_image, check_int

__all__ = ["DEMO_DESCRIPTORS", "demo_copies", "descriptor_table", "format_table"]

#: (label, function, orders, keyword arguments); one or two orders per thesis descriptor.
DEMO_DESCRIPTORS: tuple[tuple[str, Any, tuple[int, int], dict[str, Any]], ...] = (
    ("k(13,3)", inv.mellin_invariant, (13, 3), {}),
    ("k(4,9)", inv.mellin_invariant, (4, 9), {}),
    ("P(6,3)", inv.central_invariant, (6, 3), {}),
    ("P(3,2)", inv.central_invariant, (3, 2), {}),
    ("B(3,2)", inv.combined_invariant, (3, 2), {}),
    ("B(4,3)", inv.combined_invariant, (4, 3), {}),
    ("arg Z(2,1)", inv.complex_invariant, (2, 1), {"phase": True}),
    ("arg Z(3,1)", inv.complex_invariant, (3, 1), {"phase": True}),
)


def demo_copies(image: Any = None, *, size: int = 128) -> dict[str, np.ndarray]:
    """The original (embedded in a zero canvas twice its size) and its degraded copies.

    Copies (scipy.ndimage resampling, SPEC §3): contrast ×0.6, Gaussian blur σ = 2 px,
    translation by (17, −23) px, rotation by 30° (cubic spline, clipped at 0).
    """
    from scipy import ndimage

    if image is None:
        from skimage import data

        image = data.camera()
    img = as_float_image(image, "image", min_ndim=2, max_ndim=2)
    size = check_int(size, "size", minimum=16, maximum=2048)
    if img.shape != (size, size):
        from skimage.transform import resize

        img = resize(img, (size, size), anti_aliasing=True)
    canvas = np.zeros((2 * size, 2 * size))
    canvas[size // 2:size // 2 + size, size // 2:size // 2 + size] = img
    return {
        "original": canvas,
        "contrast x0.6": 0.6 * canvas,
        "blur sigma=2": ndimage.gaussian_filter(canvas, 2.0, mode="constant"),
        "shift (17,-23)": ndimage.shift(canvas, (17, -23), order=0, mode="constant"),
        "rotate 30deg": np.clip(ndimage.rotate(canvas, 30.0, reshape=False, order=3,
                                               mode="constant"), 0, None),
    }


def descriptor_table(image: Any = None, *, size: int = 128) -> list[dict[str, Any]]:
    """Rows ``{descriptor, copy, value, deviation, measure}`` for the demo table.

    ``deviation`` is the relative deviation ``|d − d0| / |d0|`` from the original's value, or,
    for the phase of Z, the circular distance in radians (``measure`` says which).

    Examples
    --------
    >>> from veil._demo_table import descriptor_table
    >>> rows = descriptor_table(size=32)
    >>> sorted({r["copy"] for r in rows})[:2]
    ['blur sigma=2', 'contrast x0.6']
    """
    copies = demo_copies(image, size=size)
    names = list(copies)
    stack = np.stack([copies[n] for n in names])
    rows: list[dict[str, Any]] = []
    for label, func, order, kw in DEMO_DESCRIPTORS:
        vals = func(stack, [order], **kw)[:, 0]
        v0 = vals[0]
        for name, v in zip(names, vals):
            if kw.get("phase"):
                dev = float(np.abs(np.angle(np.exp(1j * (v - v0)))))
                measure = "rad"
            else:
                dev = float(abs(v - v0) / abs(v0))
                measure = "rel"
            rows.append({"descriptor": label, "copy": name, "value": float(v),
                         "deviation": dev, "measure": measure})
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """A fixed-width text table: one line per descriptor, ``value (deviation)`` per copy."""
    copies = list(dict.fromkeys(r["copy"] for r in rows))
    labels = list(dict.fromkeys(r["descriptor"] for r in rows))
    cell = {(r["descriptor"], r["copy"]): r for r in rows}
    w0, w = 11, 20
    lines = ["descriptor".ljust(w0) + "".join(c.rjust(w) for c in copies)]
    for lab in labels:
        parts = []
        for c in copies:
            r = cell[lab, c]
            if c == copies[0]:
                parts.append(f"{r['value']:.6g}".rjust(w))
            else:
                unit = " rad" if r["measure"] == "rad" else ""
                parts.append(f"({r['deviation']:.1e}{unit})".rjust(w))
        lines.append(lab.ljust(w0) + "".join(parts))
    return "\n".join(lines)
