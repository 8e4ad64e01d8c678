"""The invariance report and the thesis's chapter-1 experiments, regenerated (SPEC §3).

:func:`invariance_report` is the thesis's experiment made systematic: for each descriptor
family and each degradation type at three strengths it measures how far the features move
(median relative deviation), whether a degraded query still retrieves its original from a
database of distinct images (top-1 accuracy), how well the features separate the images
(between/within-class variance ratio, eqs. 1.34–1.35) and the compute time per image.

Degradations are pluggable: a degradation type is a function ``fn(image, strength, rng)``
registered under a name with :func:`register_degradation` (or passed in a dict to
:func:`invariance_report`), so other areas (weather, media) add theirs without touching this
module::

    from veil import experiments, simulate
    experiments.register_degradation(
        "fog", lambda im, T, rng: simulate.weather(im, T, 0.9), strengths=(0.5, 1.0, 2.0),
        description="simulated fog of optical thickness T")

The ``thesis_*`` functions regenerate analogues of the thesis's Tables 1.1 (k), 1.3/1.6
(comparison with Flusser's C), 1.4–1.5 (P) and the B and Z experiments on the scikit-image
moon (the thesis used a moon photograph as the class of interest, its Figure 1.3) with other
bundled images as the foreign images. The images differ from the thesis's, so the numbers do;
the *shape* of the result — which descriptor stays put, which discriminates — is what compares.

All images are embedded in a common zero canvas large enough that no degradation pushes the
object out of the frame (moments need the whole object, SPEC §3); the Mellin invariant k is
measured in that canvas, so its results depend on it (k is not translation invariant).

References
----------
.. [1] The thesis, chapter 1, §1.5 and Tables 1.1–1.6.
.. [2] J. Flusser and T. Suk, "Degraded image analysis: an invariant approach", IEEE PAMI
       20(6), 1998 (the C(p, q) blur invariants).
"""

from __future__ import annotations

from .degradations import DEGRADATIONS, DegradationType, register_degradation
from .images import DEFAULT_IMAGE_NAMES, bundled_images, common_canvas
from .invariance import invariance_report
from .thesis import (
    ThesisTable,
    k_vs_c_timing,
    thesis_combined,
    thesis_complex,
    thesis_flusser_comparison,
    thesis_table_1_1,
    thesis_table_1_4,
    thesis_table_1_5,
)

__all__ = [
    "DEFAULT_IMAGE_NAMES",
    "DEGRADATIONS",
    "DegradationType",
    "ThesisTable",
    "bundled_images",
    "common_canvas",
    "invariance_report",
    "k_vs_c_timing",
    "register_degradation",
    "thesis_combined",
    "thesis_complex",
    "thesis_flusser_comparison",
    "thesis_table_1_1",
    "thesis_table_1_4",
    "thesis_table_1_5",
]
