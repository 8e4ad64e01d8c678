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

import math
import time
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import degrade
from ._errors import VeilError
from ._validate import as_float_image, check_bool, check_choice, check_int, check_scalar
from .matching import FAMILIES, Descriptor, match, signed_log, variance_ratio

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

#: scikit-image images that load without a download and give finite features for every
#: family (``cat`` duplicates ``chelsea``; ``checkerboard``, ``shepp_logan_phantom`` and
#: ``colorwheel`` are symmetric, which makes some ratio denominators vanish).
DEFAULT_IMAGE_NAMES: tuple[str, ...] = (
    "moon", "camera", "coins", "astronaut", "coffee", "chelsea", "rocket", "page", "text",
    "clock", "brick", "grass", "gravel", "cell", "hubble_deep_field", "immunohistochemistry",
    "microaneurysms",
)


# --------------------------------------------------------------------------------------------
# images
# --------------------------------------------------------------------------------------------
def bundled_images(names: Iterable[str] | None = None, *, size: int | None = 160
                   ) -> dict[str, np.ndarray]:
    """Gray float64 versions of scikit-image's bundled images.

    Parameters
    ----------
    names : iterable of str, optional
        ``skimage.data`` function names (default :data:`DEFAULT_IMAGE_NAMES`).
    size : int or None
        Longest side after an anti-aliased resize (:func:`skimage.transform.resize`),
        ``[8, 4096]``; None keeps the full size.

    Returns
    -------
    dict
        name → ``(H, W)`` float64 in [0, 1] (colour through :func:`veil.io.to_gray`).

    Raises
    ------
    VeilError
        An unknown name or a bad ``size``.

    Examples
    --------
    >>> bundled_images(["moon"], size=64)["moon"].shape
    (64, 64)
    """
    import skimage.data
    import skimage.transform

    from .io import to_gray

    names = list(DEFAULT_IMAGE_NAMES if names is None else names)
    if size is not None:
        size = check_int(size, "size", minimum=8, maximum=4096)
    out = {}
    for name in names:
        fn = getattr(skimage.data, str(name), None)
        if fn is None or not callable(fn) or str(name).startswith("_"):
            raise VeilError(f"{name!r} is not an image of skimage.data")
        img = to_gray(np.asarray(fn()))
        if size is not None and max(img.shape) != size:
            f = size / max(img.shape)
            shape = (max(1, round(img.shape[0] * f)), max(1, round(img.shape[1] * f)))
            img = skimage.transform.resize(img, shape, anti_aliasing=True, order=1)
        out[str(name)] = np.clip(img, 0.0, None)
    return out


def common_canvas(images: Mapping[str, Any], *, growth: float = 1.2
                  ) -> dict[str, np.ndarray]:
    """Embed every image in the centre of one square zero canvas.

    The side is ``ceil(growth · max diagonal)`` rounded up to even, so each image survives a
    rotation by any angle combined with a scaling up to ``growth / 1`` and a translation of
    about ``(growth − 1) · diagonal / 2`` without leaving the frame.

    Parameters
    ----------
    images : mapping
        name → 2-D image.
    growth : float
        Canvas side over the largest diagonal, ``[1, 10]``.

    Returns
    -------
    dict
        name → embedded float64 image, all of the same shape.

    Raises
    ------
    VeilError
        Empty mapping, non-2-D images, ``growth`` out of range.

    Examples
    --------
    >>> c = common_canvas({"a": np.ones((3, 4)), "b": np.ones((5, 2))}, growth=1.0)
    >>> {k: v.shape for k, v in c.items()}
    {'a': (6, 6), 'b': (6, 6)}
    """
    growth = check_scalar(growth, "growth", low=1.0, high=10.0)
    if not images:
        raise VeilError("images is empty")
    ims = {k: as_float_image(v, f"images[{k!r}]", min_ndim=2, max_ndim=2)
           for k, v in images.items()}
    diag = max(math.hypot(*im.shape) for im in ims.values())
    side = math.ceil(growth * diag)
    side += side % 2
    return {k: degrade.embed(im, shape=(side, side)) for k, im in ims.items()}


# --------------------------------------------------------------------------------------------
# degradation types
# --------------------------------------------------------------------------------------------
DegradeFn = Callable[[np.ndarray, float, np.random.Generator], np.ndarray]


@dataclass(frozen=True)
class DegradationType:
    """A named degradation family for the invariance report.

    Parameters
    ----------
    name : str
        Key in :data:`DEGRADATIONS`.
    apply : callable
        ``apply(image, strength, rng) -> image``; ``rng`` is a NumPy Generator for any random
        choice (direction of a shift, sign of an angle, noise).
    strengths : tuple of float
        The default strengths, mildest first.
    description : str
        One line for the report, naming the unit of the strength.
    exact_for : tuple of str
        Families that are exactly invariant in the continuous domain (for the report's
        "expected" column; an empty tuple when none is).
    """

    name: str
    apply: DegradeFn
    strengths: tuple[float, ...]
    description: str = ""
    exact_for: tuple[str, ...] = field(default_factory=tuple)


#: The registered degradation types (name → :class:`DegradationType`), in report order.
DEGRADATIONS: dict[str, DegradationType] = {}


def register_degradation(name: str, apply: DegradeFn, strengths: Sequence[float], *,
                         description: str = "", exact_for: Sequence[str] = (),
                         overwrite: bool = False) -> DegradationType:
    """Add a degradation type to :data:`DEGRADATIONS` (for :func:`invariance_report`).

    Parameters
    ----------
    name : str
        New name (letters, digits, ``_``, ``-``, ``×``, spaces).
    apply : callable
        ``apply(image, strength, rng) -> image`` of any shape (the report describes it with
        every family); it must not rely on global random state.
    strengths : sequence of float
        Default strengths, mildest first (at least one).
    description : str
        One line for the report (say the unit).
    exact_for : sequence of str
        Families exactly invariant to it (see :data:`veil.matching.FAMILIES`).
    overwrite : bool
        Replace an existing entry of that name.

    Returns
    -------
    DegradationType

    Raises
    ------
    VeilError
        An existing name without ``overwrite``, a non-callable, empty strengths, unknown
        families.

    Examples
    --------
    >>> t = register_degradation("double", lambda im, s, rng: im * s, (2.0,),
    ...                          exact_for=("central",), overwrite=True)
    >>> t.strengths
    (2.0,)
    >>> del DEGRADATIONS["double"]
    """
    if not isinstance(name, str) or not name.strip():
        raise VeilError(f"name must be a non-empty string, got {name!r}")
    if name in DEGRADATIONS and not check_bool(overwrite, "overwrite"):
        raise VeilError(f"degradation {name!r} is already registered; pass overwrite=True")
    if not callable(apply):
        raise VeilError("apply must be callable as apply(image, strength, rng)")
    st = tuple(check_scalar(s, "strengths entry") for s in strengths)
    if not st:
        raise VeilError("strengths is empty; give at least one strength")
    ex = tuple(check_choice(f, "exact_for entry", FAMILIES) for f in exact_for)
    entry = DegradationType(name, apply, st, description, ex)
    DEGRADATIONS[name] = entry
    return entry


def _pm(rng: np.random.Generator) -> int:
    return 1 if rng.random() < 0.5 else -1


def _contrast(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.contrast(im, s ** _pm(rng))


def _translation(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    phi = rng.uniform(0, 2 * math.pi)
    return degrade.translate(im, round(s * math.sin(phi)), round(s * math.cos(phi)))


def _scaling(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.scale(im, s ** _pm(rng))


def _anisotropic(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    r = s ** _pm(rng)
    return degrade.anisotropic_scale(im, *((r, 1.0) if rng.random() < 0.5 else (1.0, r)))


def _stretching(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.stretch(im, s ** _pm(rng))


def _rotation(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.rotate(im, s * _pm(rng))


def _gaussian(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.gaussian_blur(im, s)


def _pillbox(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.pillbox_blur(im, s)


def _frame(im: np.ndarray) -> np.ndarray:
    """Mask of the image's frame inside the zero canvas: the bounding box of its support."""
    mask = np.zeros(im.shape, dtype=bool)
    nz = im != 0
    rows, cols = np.flatnonzero(nz.any(axis=1)), np.flatnonzero(nz.any(axis=0))
    if rows.size:
        mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] = True
    return mask


def _noise(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.add_noise(im, s, seed=rng, where=_frame(im))


def _noise_canvas(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    return degrade.add_noise(im, s, seed=rng)


# levels 1, 2, 3 of the combination: every component at that level's strength
_COMBO_TRANSLATION = (4.0, 8.0, 12.0)
_COMBO_SCALING = (1.1, 1.2, 1.3)
_COMBO_NOISE = (0.0025, 0.005, 0.01)


def _combination(im: np.ndarray, s: float, rng: np.random.Generator) -> np.ndarray:
    """Pose (shift, scale), then optics (contrast, blur), then sensor noise on the frame."""
    level = min(3, max(1, round(s)))
    phi = rng.uniform(0, 2 * math.pi)
    d = _COMBO_TRANSLATION[level - 1]
    dy, dx = round(d * math.sin(phi)), round(d * math.cos(phi))
    r = _COMBO_SCALING[level - 1] ** _pm(rng)
    eta = math.exp(rng.uniform(math.log(0.5), math.log(2.0)))
    sigma = float(level)
    # the frame travels with the image through the same geometric steps and blur
    both = np.stack([im, _frame(im).astype(float)], axis=-1)
    both = degrade.translate(both, dy, dx, channel_axis=-1)
    both = degrade.scale(both, r, channel_axis=-1)
    both = degrade.gaussian_blur(both, sigma, channel_axis=-1)
    out = degrade.contrast(both[..., 0], eta)
    return degrade.add_noise(out, _COMBO_NOISE[level - 1], seed=rng,
                             where=both[..., 1] > 1e-3)


# Hu's invariants are normalized for scale at fixed contrast (η_pq = μ_pq / μ00^((p+q)/2+1)
# scales as η^(−(p+q)/2)); Flusser's C is divided by μ00 (contrast, not scale, invariant).
register_degradation("contrast", _contrast, (1.5, 3.0, 10.0),
                     description="g = η f with η = s or 1/s (random)",
                     exact_for=("mellin", "central", "combined", "complex", "blur",
                                "blur_ratio", "blur_combined"))
register_degradation("translation", _translation, (4.0, 12.0, 24.0),
                     description="integer shift of s pixels in a random direction",
                     exact_for=("central", "combined", "complex", "hu", "blur",
                                "blur_ratio", "blur_combined"))
register_degradation("scaling", _scaling, (1.1, 1.25, 1.5),
                     description="uniform scaling by s or 1/s about the frame centre",
                     exact_for=("central", "combined", "complex", "hu", "blur_ratio",
                                "blur_combined"))
register_degradation("anisotropic_scaling", _anisotropic, (1.1, 1.25, 1.5),
                     description="one axis (random) scaled by s or 1/s",
                     exact_for=("combined", "blur_combined"))
register_degradation("stretching", _stretching, (1.1, 1.25, 1.5),
                     description="(x, y) -> (r x, y / r) with r = s or 1/s",
                     exact_for=("combined", "blur_combined"))
register_degradation("rotation", _rotation, (math.pi / 18, math.pi / 6, math.pi / 3),
                     description="rotation by ±s radians (10°, 30°, 60°) about the centre",
                     exact_for=("complex", "hu"))
register_degradation("gaussian_blur", _gaussian, (1.0, 3.0, 8.0),
                     description="Gaussian blur of standard deviation s pixels",
                     exact_for=("blur", "blur_ratio", "blur_combined"))
register_degradation("pillbox_blur", _pillbox, (2.0, 5.0, 10.0),
                     description="uniform-disk (defocus) blur of radius s pixels",
                     exact_for=("blur", "blur_ratio", "blur_combined"))
register_degradation("noise", _noise, (0.005, 0.0125, 0.025),
                     description="additive white Gaussian noise of σ = s (image in [0, 1]; "
                                 "the thesis's 3.18 grey levels is 0.0125) on the image's "
                                 "frame, not on the zero background")
register_degradation("noise_canvas", _noise_canvas, (0.005, 0.0125, 0.025),
                     description="the same noise on the whole canvas, zero background "
                                 "included (what an unsegmented image gives)")
register_degradation("combination", _combination, (1.0, 2.0, 3.0),
                     description="level s = 1, 2, 3: shift of (4, 8, 12) px × scaling by "
                                 "(1.1, 1.2, 1.3)^±1 × contrast η ∈ [1/2, 2] (log-uniform) × "
                                 "Gaussian blur σ = s px × noise σ = (0.0025, 0.005, 0.01) on "
                                 "the (moved, blurred) frame")


# --------------------------------------------------------------------------------------------
# the invariance report
# --------------------------------------------------------------------------------------------
def _features(images: Sequence[np.ndarray], desc: Descriptor) -> np.ndarray:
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


def _embed_for_ratio(x: np.ndarray, db: np.ndarray, floor_rel: float = 1e-2) -> np.ndarray:
    """The signed-log map :func:`veil.matching.match` uses, with the database's floor."""
    med = np.median(np.abs(db), axis=0)
    big = np.max(np.abs(db), axis=0)
    floor = floor_rel * np.where(med > 0, med, np.where(big > 0, big, 1.0))
    return signed_log(x, floor)


def _deviation(q: np.ndarray, ref: np.ndarray, periodic: bool) -> np.ndarray:
    if periodic:
        return np.abs(np.angle(np.exp(1j * (q - ref)))) / math.pi
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(q - ref) / np.abs(ref)


def _class_values(q: np.ndarray, ref: np.ndarray, db: np.ndarray, periodic: bool
                  ) -> np.ndarray:
    """Per-sample values for the variance ratio, in the matching's (log / circular) domain."""
    if periodic:
        return ref + np.angle(np.exp(1j * (q - ref)))
    return _embed_for_ratio(q, db)


def _resolve_degradations(degradations: Any, strengths: Any) -> list[tuple[str, DegradeFn,
                                                                        tuple[float, ...]]]:
    if degradations is None:
        items: list[tuple[str, Any]] = [(k, v) for k, v in DEGRADATIONS.items()]
    elif isinstance(degradations, Mapping):
        items = list(degradations.items())
    elif isinstance(degradations, str):
        items = [(degradations, None)]
    else:
        items = [(d, None) for d in degradations]
    out = []
    strengths = {} if strengths is None else strengths
    if not isinstance(strengths, Mapping):
        raise VeilError("strengths must be a mapping: degradation name -> list of strengths")
    for name, value in items:
        if value is None:
            entry = DEGRADATIONS.get(check_choice(name, "degradations entry", DEGRADATIONS))
            assert entry is not None
            fn, default = entry.apply, entry.strengths
        elif isinstance(value, DegradationType):
            fn, default = value.apply, value.strengths
        elif callable(value):
            fn = value
            default = DEGRADATIONS[name].strengths if name in DEGRADATIONS else (1.0, 2.0, 3.0)
        else:
            raise VeilError(f"degradations[{name!r}] must be callable(image, strength, rng) or "
                            "a DegradationType")
        st = tuple(check_scalar(s, f"strengths[{name!r}] entry")
                   for s in strengths.get(name, default))
        if not st:
            raise VeilError(f"strengths[{name!r}] is empty")
        out.append((str(name), fn, st))
    if not out:
        raise VeilError("degradations is empty")
    return out


def invariance_report(images: Mapping[str, Any] | None = None,
                      families: Sequence[str | Descriptor] | None = None,
                      degradations: Any = None,
                      strengths: Mapping[str, Sequence[float]] | None = None,
                      *, repeats: int = 2, seed: int = 0, size: int = 128,
                      growth: float = 1.2) -> Any:
    """Measure every descriptor family under every degradation (SPEC §3).

    The database holds the features of the original images (each embedded in one common
    zero canvas, :func:`common_canvas`); every image is degraded ``repeats`` times per
    degradation and strength (random directions, signs and noise from ``seed``), and each
    degraded query is matched against the database with :func:`veil.matching.match`.

    Parameters
    ----------
    images : mapping, optional
        name → 2-D gray image (at least 2). Default: :func:`bundled_images` at ``size``.
    families : sequence of str or Descriptor, optional
        Default: every family of :data:`veil.matching.FAMILIES` with its default orders.
    degradations : None, sequence of names, or mapping
        None: every entry of :data:`DEGRADATIONS`. A sequence picks registered names. A
        mapping name → ``callable(image, strength, rng)`` (or :class:`DegradationType`) adds
        or overrides degradations for this call only.
    strengths : mapping, optional
        name → strengths, overriding the defaults.
    repeats : int
        Degraded queries per image, degradation and strength, ``[1, 100]``.
    seed : int
        Seed of every random choice (the report is reproducible).
    size : int
        Longest side of the default images (ignored when ``images`` is given).
    growth : float
        Canvas side over the largest image diagonal (:func:`common_canvas`).

    Returns
    -------
    pandas.DataFrame
        One record per (family, degradation, strength) with columns ``family``,
        ``degradation``, ``strength``, ``median_rel_deviation`` (median over images, repeats
        and features of ``|f_q − f_0| / |f_0|``; for Z phases ``|Δθ| / π``), ``top1``
        (fraction of queries whose nearest database entry is their original), ``variance_ratio``
        (median over features of eqs. 1.34–1.35, samples = originals and their degraded
        queries, classes = images, in the matching's signed-log / circular domain),
        ``seconds_per_image`` (describe time of the queries per image), ``failed`` (queries
        whose features were not finite: counted as misses), ``n_queries`` and ``exact``
        (whether the family is exactly invariant to the degradation in the continuous
        domain).

    Raises
    ------
    VeilError
        Bad arguments, fewer than 2 images, or a database image with non-finite features.

    Warnings
    --------
    Top-1 on a small database is coarse (1 / (images · repeats) per query); the variance
    ratio is dominated by the worst class. The Mellin family is measured in the common
    canvas; its translation results show its dependence on the origin.

    Examples
    --------
    >>> ims = {n: im for n, im in bundled_images(["moon", "camera", "coins"], size=32).items()}
    >>> df = invariance_report(ims, ["central"], ["contrast"], repeats=1)
    >>> df.loc[0, "family"], df.loc[0, "degradation"], float(df.loc[0, "top1"])
    ('central', 'contrast', 1.0)
    """
    import pandas as pd

    repeats = check_int(repeats, "repeats", minimum=1, maximum=100)
    seed = check_int(seed, "seed", minimum=0)
    if images is None:
        images = bundled_images(size=size)
    if not isinstance(images, Mapping) or len(images) < 2:
        raise VeilError("images must be a mapping name -> image with at least 2 images")
    canvas = common_canvas(images, growth=growth)
    names = list(canvas)
    originals = [canvas[n] for n in names]
    descs = [f if isinstance(f, Descriptor) else Descriptor(f)
             for f in (list(FAMILIES) if families is None else families)]
    if not descs:
        raise VeilError("families is empty")
    plan = _resolve_degradations(degradations, strengths)

    # degrade once, describe with every family
    records = []
    db_feats = {}
    for d in descs:
        feats = _features(originals, d)
        bad = [names[i] for i in np.flatnonzero(np.isnan(feats[:, 0]))]
        if bad:
            raise VeilError(f"{d.family}: database image(s) {', '.join(bad)} give non-finite "
                            "features; remove them or choose other orders")
        db_feats[d] = feats
    labels = np.repeat(np.arange(len(names)), repeats)
    for dname, fn, sts in plan:
        for si, s in enumerate(sts):
            # seeded by name, so a degradation gets the same draws in any report
            rng = np.random.default_rng([seed, zlib.crc32(dname.encode()), si])
            queries = [np.asarray(fn(im, s, rng), dtype=np.float64)
                       for im in originals for _ in range(repeats)]
            for d in descs:
                db = db_feats[d]
                t0 = time.perf_counter()
                qf = _features(queries, d)
                dt = (time.perf_counter() - t0) / len(queries)
                ok = ~np.isnan(qf[:, 0])
                hit = np.zeros(len(queries), dtype=bool)
                if ok.any():
                    idx, _ = match(qf[ok], db, 1, descriptor=d)
                    hit[ok] = idx[:, 0] == labels[ok]
                ref = db[labels]
                dev = _deviation(qf[ok], ref[ok], d.periodic)
                dev = dev[np.isfinite(dev)]
                vr = np.nan
                if ok.any():
                    x = np.concatenate([_class_values(db, db, db, d.periodic),
                                        _class_values(qf[ok], ref[ok], db, d.periodic)])
                    lab = np.concatenate([np.arange(len(names)), labels[ok]])
                    try:
                        vr = float(np.median(variance_ratio(x, lab)))
                    except VeilError:
                        vr = np.nan
                entry = DEGRADATIONS.get(dname)
                records.append({
                    "family": d.family,
                    "degradation": dname,
                    "strength": float(s),
                    "median_rel_deviation": float(np.median(dev)) if dev.size else np.nan,
                    "top1": float(hit.mean()),
                    "variance_ratio": vr,
                    "seconds_per_image": dt,
                    "failed": int((~ok).sum()),
                    "n_queries": len(queries),
                    "exact": bool(entry is not None and entry.apply is fn
                                  and d.family in entry.exact_for),
                })
    return pd.DataFrame.from_records(records)


# --------------------------------------------------------------------------------------------
# the thesis's chapter-1 experiments, on scikit-image's moon
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ThesisTable:
    """One regenerated thesis table.

    Attributes
    ----------
    name : str
        Which thesis table it is an analogue of.
    values : pandas.DataFrame
        Rows: features (e.g. ``"P(6,3)"``); columns: image labels ``"(a)"``, ``"(b)"``, ...
        NaN where the feature is undefined (a vanishing denominator; C for even orders).
    images : dict
        label → description of the image.
    classes : dict
        label → class (``"moon"`` for the class of interest, else the foreign image's name).
    summary : pandas.DataFrame
        Per feature: ``within_rel_std`` (standard deviation of value / original's value over
        the moon class — the thesis's "normalized" spread), ``within_max_rel_dev``,
        ``foreign_min_rel_dev`` (smallest ``|value / original − 1|`` over foreign images;
        for Z phases all three use the circular difference ``|Δθ| / π`` instead),
        ``variance_ratio`` (eqs. 1.34–1.35 on the signed-log values, classes as in
        ``classes``) and ``top1`` (all moon variants and foreign degraded images matched
        against the originals with the whole feature vector, a single number repeated).
    seconds_per_image : float
        Median compute time of the descriptor per image.
    """

    name: str
    values: Any
    images: dict[str, str]
    classes: dict[str, str]
    summary: Any
    seconds_per_image: float


def _kernel_sigma(size: int) -> float:
    """The Gaussian standing for the thesis's "k × k" kernels: ±3σ spans the kernel."""
    return (size - 1) / 6.0


def _thesis_images(size: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    ims = bundled_images(["moon", "coins", "camera", "hubble_deep_field", "cell", "clock",
                          "page", "astronaut", "rocket"], size=size)
    moon = ims.pop("moon")
    return moon, ims


def _summarize(desc: Descriptor, feats: np.ndarray, labels: list[str],
               classes: dict[str, str], originals: dict[str, str]) -> Any:
    """Per-feature summary of a thesis table (see :class:`ThesisTable`)."""
    import pandas as pd

    cls = np.array([classes[lab] for lab in labels])
    ref = feats[labels.index(originals["moon"])]
    moon = cls == "moon"
    if desc.periodic:  # phases: circular differences in units of π
        dev = np.angle(np.exp(1j * (feats - ref))) / math.pi
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            dev = feats / ref - 1.0
    within_std = np.nanstd(dev[moon], axis=0)
    within_max = np.nanmax(np.abs(dev[moon]), axis=0)
    foreign_min = np.nanmin(np.abs(dev[~moon]), axis=0)
    vr = np.full(feats.shape[1], np.nan)
    top1 = np.nan
    finite = np.all(np.isfinite(feats), axis=0)
    if finite.any():
        x = (ref[finite] + dev[:, finite] * math.pi if desc.periodic
             else _embed_for_ratio(feats[:, finite], feats[:, finite]))
        try:
            vr[finite] = variance_ratio(x, cls)
        except VeilError:
            pass
        db_labels = [originals[c] for c in dict.fromkeys(cls)]
        db = feats[[labels.index(lab) for lab in db_labels]][:, finite]
        idx, _ = match(feats[:, finite], db, 1, descriptor=desc)
        names = list(dict.fromkeys(cls))
        top1 = float(np.mean([names[i] == c for i, c in zip(idx[:, 0], cls)]))
    return pd.DataFrame({"within_rel_std": within_std, "within_max_rel_dev": within_max,
                         "foreign_min_rel_dev": foreign_min, "variance_ratio": vr,
                         "top1": top1}, index=list(desc.feature_names))


def _table(name: str, desc: Descriptor, entries: list[tuple[str, str, str, np.ndarray]]
           ) -> ThesisTable:
    """entries: (label, class, description, image)."""
    import pandas as pd

    labels = [e[0] for e in entries]
    images = [e[3] for e in entries]
    times = []
    feats = np.empty((len(images), desc.n_features))
    for i, im in enumerate(images):
        t0 = time.perf_counter()
        feats[i] = _features([im], desc)[0]
        times.append(time.perf_counter() - t0)
    classes = {e[0]: e[1] for e in entries}
    originals: dict[str, str] = {}
    for lab, c, _, _ in entries:
        originals.setdefault(c, lab)
    values = pd.DataFrame(feats.T, index=list(desc.feature_names), columns=labels)
    summary = _summarize(desc, feats, labels, classes, originals)
    return ThesisTable(name, values, {e[0]: e[2] for e in entries}, classes, summary,
                       float(np.median(times)))


def _labels(n: int) -> list[str]:
    return [f"({chr(ord('a') + i)})" for i in range(n)]


def _canvas_all(images: Sequence[np.ndarray], margin: int) -> list[np.ndarray]:
    """One common zero canvas for every image (k needs the same frame for all)."""
    h = max(im.shape[0] for im in images) + 2 * margin
    w = max(im.shape[1] for im in images) + 2 * margin
    return [degrade.embed(im, shape=(h, w)) for im in images]


def thesis_table_1_1(*, size: int = 192, eta: float = 0.6, seed: int = 0) -> ThesisTable:
    """Analogue of Table 1.1: k(s, v) on contrasted, blurred and noisy moons vs foreign images.

    Images (thesis Figure 1.1, with the moon as the class of interest): (a) original;
    (b–d) foreign images (coins, camera, Hubble deep field); (e) contrast ``η``; (f, g) blurred
    with the thesis's 7 × 7 and 13 × 13 kernels (Gaussians with ±3σ spanning the kernel, the
    thesis does not say which kernel); (h, i) (f, g) plus noise of σ = 3.18 grey levels;
    (j, k) contrast of (f, g); (l, m) contrast of (h, i); (n) (b) blurred 13 × 13 with noise of
    σ = 7.65 grey levels. Every image sits in one common zero canvas (k depends on the frame);
    noise covers the image's frame only.

    Parameters
    ----------
    size : int
        Longest side of the images before embedding, ``[16, 1024]``.
    eta : float
        Contrast factor of (e) and (j–m), ``(0, 100]``.
    seed : int
        Seed of the noise.

    Returns
    -------
    ThesisTable

    Examples
    --------
    >>> t = thesis_table_1_1(size=48)
    >>> list(t.values.columns[:3]), t.classes["(e)"]
    (['(a)', '(b)', '(c)'], 'moon')
    """
    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    rng = np.random.default_rng(seed)
    moon, foreign = _thesis_images(size)
    margin = int(3 * _kernel_sigma(13)) + 8
    fb, fc, fd = (foreign[n] for n in ("coins", "camera", "hubble_deep_field"))
    a, b, c, d = _canvas_all([moon, fb, fc, fd], margin)

    def blur(im: np.ndarray, k: int) -> np.ndarray:
        return degrade.gaussian_blur(im, _kernel_sigma(k), truncate=3.0, pad=0)

    def noise(im: np.ndarray, grey: float) -> np.ndarray:
        return degrade.add_noise(im, grey / 255.0, seed=rng, where=_frame(im))

    f, g = blur(a, 7), blur(a, 13)
    h, i = noise(f, 3.18), noise(g, 3.18)
    entries = [
        ("moon", "original", a), ("coins", "foreign (coins)", b),
        ("camera", "foreign (camera)", c), ("hubble_deep_field", "foreign (Hubble)", d),
        ("moon", f"contrast η = {eta:g}", degrade.contrast(a, eta)),
        ("moon", "blurred 7 × 7", f), ("moon", "blurred 13 × 13", g),
        ("moon", "(f) + noise σ = 3.18", h), ("moon", "(g) + noise σ = 3.18", i),
        ("moon", "contrast of (f)", degrade.contrast(f, eta)),
        ("moon", "contrast of (g)", degrade.contrast(g, eta)),
        ("moon", "contrast of (h)", degrade.contrast(h, eta)),
        ("moon", "contrast of (i)", degrade.contrast(i, eta)),
        ("coins", "(b) blurred 13 × 13 + noise σ = 7.65", noise(blur(b, 13), 7.65)),
    ]
    labs = _labels(len(entries))
    return _table("Table 1.1 (k)", Descriptor("mellin"),
                  [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)])


def thesis_table_1_4(*, size: int = 160, eta: float = 1.4, seed: int = 0) -> ThesisTable:
    """Analogue of Table 1.4: P(s, v) with contrast, translation, scaling and blur.

    Images (thesis Figure 1.3; the moon for the moon, the Hubble deep field for Jupiter):
    (a) original; (b) foreign; (c) contrast; (d–f) contrast of translated and rescaled moons
    (scales 0.8, 1.2, 1.5); (g–i) (d–f) blurred with 7 × 7, 11 × 11 and 15 × 15 kernels;
    (j, k) the foreign image blurred (7 × 7, 9 × 9), translated and rescaled. Orders:
    :data:`veil.invariants.DEFAULT_CENTRAL_ORDERS`.

    Parameters
    ----------
    size : int
        Longest side of the images before embedding, ``[16, 1024]``.
    eta : float
        Contrast factor, ``(0, 100]``.
    seed : int
        Seed of the shift directions.

    Returns
    -------
    ThesisTable

    Examples
    --------
    >>> t = thesis_table_1_4(size=48)
    >>> t.values.shape
    (8, 11)
    """
    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    rng = np.random.default_rng(seed)
    moon, foreign = _thesis_images(size)
    jup = foreign["hubble_deep_field"]

    def pose(im: np.ndarray, r: float) -> np.ndarray:
        phi = rng.uniform(0, 2 * math.pi)
        d = 0.1 * size
        return degrade.scale(degrade.translate(im, round(d * math.sin(phi)),
                                               round(d * math.cos(phi))), r)

    def blur(im: np.ndarray, k: int) -> np.ndarray:
        return degrade.gaussian_blur(im, _kernel_sigma(k), truncate=3.0)

    dd, ee, ff = (degrade.contrast(pose(moon, r), eta) for r in (0.8, 1.2, 1.5))
    entries = [
        ("moon", "original", moon), ("hubble_deep_field", "foreign (Hubble, for Jupiter)", jup),
        ("moon", f"contrast η = {eta:g}", degrade.contrast(moon, eta)),
        ("moon", "contrast, shifted, scaled 0.8", dd),
        ("moon", "contrast, shifted, scaled 1.2", ee),
        ("moon", "contrast, shifted, scaled 1.5", ff),
        ("moon", "(d) blurred 7 × 7", blur(dd, 7)), ("moon", "(e) blurred 11 × 11", blur(ee, 11)),
        ("moon", "(f) blurred 15 × 15", blur(ff, 15)),
        ("hubble_deep_field", "(b) blurred 7 × 7, shifted, scaled 1.3", pose(blur(jup, 7), 1.3)),
        ("hubble_deep_field", "(b) blurred 9 × 9, shifted, scaled 0.7", pose(blur(jup, 9), 0.7)),
    ]
    labs = _labels(len(entries))
    return _table("Table 1.4 (P)", Descriptor("central"),
                  [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)])


def _table_1_5_entries(size: int, eta: float) -> list[tuple[str, str, np.ndarray]]:
    moon, foreign = _thesis_images(size)
    names = ["coins", "camera", "hubble_deep_field", "cell", "clock", "page", "astronaut"]

    def blur(im: np.ndarray, k: int) -> np.ndarray:
        return degrade.gaussian_blur(im, _kernel_sigma(k), truncate=3.0)

    entries = [("moon", "original", moon), ("moon", "blurred 11 × 11", blur(moon, 11)),
               ("moon", f"contrast η = {eta:g}", degrade.contrast(moon, eta)),
               ("coins", "foreign (coins)", foreign["coins"]),
               ("coins", "(d) blurred 9 × 9", blur(foreign["coins"], 9))]
    entries += [(n, f"foreign ({n})", foreign[n]) for n in names[1:]]
    return entries[:10]


def thesis_table_1_5(*, size: int = 160, eta: float = 0.7) -> ThesisTable:
    """Analogue of Table 1.5: discrimination of P(s, v) among foreign images.

    Images (thesis Figure 1.4): (a) original moon; (b) blurred 11 × 11; (c) contrast;
    (d–j) foreign images, (e) being (d) blurred 9 × 9. Orders:
    :data:`veil.invariants.DEFAULT_CENTRAL_ORDERS_TABLE_1_5`.

    Parameters
    ----------
    size : int
        Longest side of the images, ``[16, 1024]``.
    eta : float
        Contrast factor, ``(0, 100]``.

    Returns
    -------
    ThesisTable

    Examples
    --------
    >>> thesis_table_1_5(size=48).values.shape
    (8, 10)
    """
    from .invariants import DEFAULT_CENTRAL_ORDERS_TABLE_1_5

    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    entries = _table_1_5_entries(size, eta)
    labs = _labels(len(entries))
    return _table("Table 1.5 (P)", Descriptor("central", DEFAULT_CENTRAL_ORDERS_TABLE_1_5),
                  [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)])


def thesis_flusser_comparison(*, size: int = 160, eta: float = 0.7) -> dict[str, ThesisTable]:
    """Analogue of Tables 1.3 / 1.6: P(s, v) against Flusser & Suk's C(s, v), same images.

    The images of :func:`thesis_table_1_5`; P at the orders of Table 1.5, C at the same orders
    (undefined, NaN, where ``s + v`` is even: C vanishes there, the thesis's "0 (n/a)") and
    normalized by ``μ00`` (contrast invariant — the thesis used an unnormalized C, which is
    not). The :class:`ThesisTable` summaries give, per order, the normalized spread within the
    moon class and the variance ratio; ``seconds_per_image`` the compute time.

    Parameters
    ----------
    size : int
        Longest side of the images, ``[16, 1024]``.
    eta : float
        Contrast factor, ``(0, 100]``.

    Returns
    -------
    dict
        ``{"P": ThesisTable, "C": ThesisTable}``.

    Examples
    --------
    >>> out = thesis_flusser_comparison(size=48)
    >>> bool(out["C"].values.loc["C(2,6)"].isna().all())
    True
    """
    import pandas as pd

    from .invariants import DEFAULT_CENTRAL_ORDERS_TABLE_1_5

    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    entries = _table_1_5_entries(size, eta)
    labs = _labels(len(entries))
    rows = [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)]
    p_tab = _table("Table 1.6 (P)", Descriptor("central", DEFAULT_CENTRAL_ORDERS_TABLE_1_5), rows)
    odd = [o for o in DEFAULT_CENTRAL_ORDERS_TABLE_1_5 if sum(o) % 2 == 1]
    c_odd = _table("Table 1.6 (C)", Descriptor("blur", odd), rows)
    names = [f"C({s},{v})" for s, v in DEFAULT_CENTRAL_ORDERS_TABLE_1_5]
    values = pd.DataFrame(np.nan, index=names, columns=c_odd.values.columns)
    summary = pd.DataFrame(np.nan, index=names, columns=c_odd.summary.columns)
    for s, v in odd:
        values.loc[f"C({s},{v})"] = c_odd.values.loc[f"C({s},{v})"]
        summary.loc[f"C({s},{v})"] = c_odd.summary.loc[f"C({s},{v})"]
    c_tab = ThesisTable("Table 1.6 (C)", values, c_odd.images, c_odd.classes, summary,
                        c_odd.seconds_per_image)
    return {"P": p_tab, "C": c_tab}


def _geometric_table(name: str, desc: Descriptor, size: int, eta: float,
                     variants: list[tuple[str, Callable[[np.ndarray], np.ndarray]]]
                     ) -> ThesisTable:
    moon, foreign = _thesis_images(size)
    entries: list[tuple[str, str, np.ndarray]] = [("moon", "original", moon)]
    for text, fn in variants:
        entries.append(("moon", text, degrade.contrast(fn(moon), eta)))
    for n in ("coins", "camera", "hubble_deep_field", "cell"):
        entries.append((n, f"foreign ({n})", foreign[n]))
    # one degraded foreign image, through the strongest variant
    text, fn = variants[-1]
    entries.append(("coins", f"(coins) {text}", fn(foreign["coins"])))
    labs = _labels(len(entries))
    return _table(name, desc, [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)])


def thesis_combined(*, size: int = 160, eta: float = 1.3) -> ThesisTable:
    """The B(s, v) experiment (thesis §1.5.3, its table lost in the OCR), regenerated.

    The moon under contrast combined with anisotropic scaling, stretching and blur, against
    foreign images; orders :data:`veil.invariants.DEFAULT_COMBINED_ORDERS`, ``n = 1``.

    Parameters
    ----------
    size : int
        Longest side of the images, ``[16, 1024]``.
    eta : float
        Contrast factor of the moon variants, ``(0, 100]``.

    Returns
    -------
    ThesisTable

    Examples
    --------
    >>> thesis_combined(size=48).classes["(b)"]
    'moon'
    """
    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    variants: list[tuple[str, Callable[[np.ndarray], np.ndarray]]] = [
        ("x scaled 1.3", lambda im: degrade.anisotropic_scale(im, 1.3, 1.0)),
        ("y scaled 0.75", lambda im: degrade.anisotropic_scale(im, 1.0, 0.75)),
        ("stretched r = 1.25", lambda im: degrade.stretch(im, 1.25)),
        ("scaled (1.4, 0.8), blurred 7 × 7",
         lambda im: degrade.gaussian_blur(degrade.anisotropic_scale(im, 1.4, 0.8),
                                          _kernel_sigma(7), truncate=3.0)),
    ]
    return _geometric_table("B experiment (§1.5.3)", Descriptor("combined"), size, eta, variants)


def thesis_complex(*, size: int = 160, eta: float = 1.3) -> ThesisTable:
    """The Z(p, q) experiment (thesis §1.5.4, its table lost in the OCR), regenerated.

    The moon under contrast combined with rotation, uniform scaling and blur, against foreign
    images; Z as phases, orders :data:`veil.invariants.DEFAULT_COMPLEX_ORDERS`, ``n = 1``.
    (Relative deviations of phases are taken on the raw angles; the top-1 uses the circular
    distance.)

    Parameters
    ----------
    size : int
        Longest side of the images, ``[16, 1024]``.
    eta : float
        Contrast factor of the moon variants, ``(0, 100]``.

    Returns
    -------
    ThesisTable

    Examples
    --------
    >>> thesis_complex(size=48).values.shape[1]
    10
    """
    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    variants: list[tuple[str, Callable[[np.ndarray], np.ndarray]]] = [
        ("rotated 20°", lambda im: degrade.rotate(im, math.radians(20))),
        ("rotated 75°, scaled 1.2",
         lambda im: degrade.scale(degrade.rotate(im, math.radians(75)), 1.2)),
        ("rotated −130°, scaled 0.8",
         lambda im: degrade.scale(degrade.rotate(im, math.radians(-130)), 0.8)),
        ("rotated 45°, blurred 7 × 7",
         lambda im: degrade.gaussian_blur(degrade.rotate(im, math.radians(45)),
                                          _kernel_sigma(7), truncate=3.0)),
    ]
    return _geometric_table("Z experiment (§1.5.4)", Descriptor("complex"), size, eta, variants)


def k_vs_c_timing(image: Any = None, *, repeats: int = 5) -> Any:
    """Compute time of k and P against Flusser & Suk's C (thesis: 0.047 s for k, 31 s for C).

    Every family is timed on the same image (default: the full-size 512 × 512 moon) at the
    orders of the thesis's k table; C (and E1) only at those with ``s + v`` odd (C vanishes for
    even ones). Times are medians over ``repeats`` calls of one image each, the families taking
    turns so that the load of a shared machine affects them alike.

    Parameters
    ----------
    image : array_like, optional
        2-D gray image.
    repeats : int
        Timed calls per family, ``[1, 1000]``.

    Returns
    -------
    pandas.DataFrame
        Columns ``family``, ``orders``, ``seconds`` (median), ``thesis_seconds`` (0.047 for
        k, 0.515 for P, 31.078 for C; NaN where the thesis gives none).

    Examples
    --------
    >>> df = k_vs_c_timing(np.random.default_rng(0).random((32, 32)), repeats=1)
    >>> df["family"].tolist()
    ['mellin', 'central', 'blur', 'blur_ratio']
    """
    import pandas as pd

    from .invariants import DEFAULT_MELLIN_ORDERS

    repeats = check_int(repeats, "repeats", minimum=1, maximum=1000)
    if image is None:
        image = bundled_images(["moon"], size=None)["moon"]
    img = as_float_image(image, "image", min_ndim=2, max_ndim=2)
    odd = [o for o in DEFAULT_MELLIN_ORDERS if sum(o) % 2 == 1]
    plan = [(Descriptor("mellin"), 0.047), (Descriptor("central", DEFAULT_MELLIN_ORDERS), 0.515),
            (Descriptor("blur", odd), 31.078), (Descriptor("blur_ratio", odd), math.nan)]
    for desc, _ in plan:
        desc.compute(img[None])  # warm-up (imports, caches)
    # round robin, so that a busy moment of the machine hits every family alike
    times: list[list[float]] = [[] for _ in plan]
    for _ in range(repeats):
        for i, (desc, _) in enumerate(plan):
            t0 = time.perf_counter()
            desc.compute(img[None])
            times[i].append(time.perf_counter() - t0)
    rows = [{"family": desc.family, "orders": len(desc.orders or ()),
             "seconds": float(np.median(t)), "thesis_seconds": thesis}
            for (desc, thesis), t in zip(plan, times)]
    return pd.DataFrame.from_records(rows)
