"""Controlled degradations for testing invariant descriptors (SPEC §2–§3).

Each degradation of the thesis's chapter 1 is a plain function with explicit parameters:
contrast change ``g = η f``; translation; uniform and anisotropic scaling; stretching;
rotation by any angle; Gaussian and pillbox blur (kernels symmetric about both diagonals);
convolution with any given kernel (e.g. an APSF from :mod:`veil.apsf`); additive Gaussian noise
(with ``seed=``); and composition (:func:`compose`, :class:`Degradation`).

The zero background
-------------------
Moments are sums over the *whole* object, so a degradation must not push part of the object
out of the frame. Every geometric function and every blur therefore takes ``pad``:

* ``pad="auto"`` (the default) adds just enough zero border that nothing leaves the frame:
  it finds the bounding box of the non-zero pixels, maps it through the transform (or grows it
  by the kernel's reach), and pads only where the existing zero margin is too small. An image
  already embedded in a large enough zero canvas (see :func:`embed`) keeps its shape, which is
  what a recognition experiment wants (every query in the same frame as the database);
* ``pad=<int>`` adds exactly that many zero pixels on every side first, without checks;
* ``pad=0`` keeps the frame as given: content that leaves it is lost.

Geometric transforms act about the centre of the (padded) frame unless ``center=`` says
otherwise; auto-padding about the frame centre is symmetric, so the content's centre stays
the frame's centre.

Resampling is :func:`scipy.ndimage.affine_transform` (spline ``order=1`` by default: no
ringing, no negative values, mass and centroid preserved to the accuracy of the grid) with a
Gaussian anti-aliasing prefilter of standard deviation ``(1/r − 1)/2`` per axis when shrinking
by ``r < 1`` (the rule of :func:`skimage.transform.rescale`).

Colour
------
Functions work on gray ``(H, W)`` images. With ``channel_axis=`` a colour image is degraded
channel by channel with the *same* geometric transform and kernel (and independent noise per
channel); the channel axis is kept where it was.

Dtype: integer input is converted to float in [0, 1] and converted back at the end (clipped
and rounded, SPEC §0); a contrast gain above one saturates uint8 images, so use float images
for experiments. Float input gives float64 output.

Warnings
--------
Interpolation is itself a small low-pass filter: a rotated or scaled image is also very
slightly blurred, and moment invariants that are exactly invariant in the continuous domain
change slightly on the grid (the invariance report measures this). Noise is added to every
pixel, the zero background included; far from the centroid it dominates high-order moments.

References
----------
.. [1] The thesis, chapter 1 (IEEE Trans. Image Processing, June 2008), §1.1 (degradation
       model ``g = η (f * h)`` after a geometric transform) and §1.5 (experiments).
.. [2] P. Virtanen et al., "SciPy 1.0", Nature Methods 17 (2020) — ``scipy.ndimage``.
"""

from __future__ import annotations

from ._frame import Pad as Pad  # type alias of the pad= arguments
from .blurring import blur, gaussian_blur, pillbox_blur, pillbox_kernel
from .composition import FUNCTIONS, Degradation, compose
from .composition import Step as Step  # type alias of compose()'s steps
from .geometry import anisotropic_scale, embed, rotate, scale, stretch, translate
from .photometric import add_noise, contrast

__all__ = [
    "FUNCTIONS",
    "Degradation",
    "add_noise",
    "anisotropic_scale",
    "blur",
    "compose",
    "contrast",
    "embed",
    "gaussian_blur",
    "pillbox_blur",
    "pillbox_kernel",
    "rotate",
    "scale",
    "stretch",
    "translate",
]
