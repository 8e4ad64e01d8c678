"""The thesis's chapter-1 experiments (Tables 1.1–1.6, B and Z), regenerated on the moon."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import degrade
from .._errors import VeilError
from .._validate import as_float_image, check_int, check_scalar
from ..invariants import DEFAULT_CENTRAL_ORDERS_TABLE_1_5, DEFAULT_MELLIN_ORDERS
from ..matching import Descriptor, match, variance_ratio
from ._measure import describe_or_nan, matching_log_domain
from .degradations import frame_mask
from .images import bundled_images

__all__ = [
    "ThesisTable",
    "k_vs_c_timing",
    "thesis_combined",
    "thesis_complex",
    "thesis_flusser_comparison",
    "thesis_table_1_1",
    "thesis_table_1_4",
    "thesis_table_1_5",
]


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
             else matching_log_domain(feats[:, finite], feats[:, finite]))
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


def _build_table(name: str, desc: Descriptor, entries: list[tuple[str, str, str, np.ndarray]]
           ) -> ThesisTable:
    """entries: (label, class, description, image)."""
    import pandas as pd

    labels = [e[0] for e in entries]
    images = [e[3] for e in entries]
    times = []
    feats = np.empty((len(images), desc.n_features))
    for i, im in enumerate(images):
        t0 = time.perf_counter()
        feats[i] = describe_or_nan([im], desc)[0]
        times.append(time.perf_counter() - t0)
    classes = {e[0]: e[1] for e in entries}
    originals: dict[str, str] = {}
    for lab, c, _, _ in entries:
        originals.setdefault(c, lab)
    values = pd.DataFrame(feats.T, index=list(desc.feature_names), columns=labels)
    summary = _summarize(desc, feats, labels, classes, originals)
    return ThesisTable(name, values, {e[0]: e[2] for e in entries}, classes, summary,
                       float(np.median(times)))


def _letter_labels(n: int) -> list[str]:
    return [f"({chr(ord('a') + i)})" for i in range(n)]


def _common_frame(images: Sequence[np.ndarray], margin: int) -> list[np.ndarray]:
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
    a, b, c, d = _common_frame([moon, fb, fc, fd], margin)

    def blur(im: np.ndarray, k: int) -> np.ndarray:
        return degrade.gaussian_blur(im, _kernel_sigma(k), truncate=3.0, pad=0)

    def noise(im: np.ndarray, grey: float) -> np.ndarray:
        return degrade.add_noise(im, grey / 255.0, seed=rng, where=frame_mask(im))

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
    labs = _letter_labels(len(entries))
    return _build_table("Table 1.1 (k)", Descriptor("mellin"),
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
    labs = _letter_labels(len(entries))
    return _build_table("Table 1.4 (P)", Descriptor("central"),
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
    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    entries = _table_1_5_entries(size, eta)
    labs = _letter_labels(len(entries))
    return _build_table("Table 1.5 (P)", Descriptor("central", DEFAULT_CENTRAL_ORDERS_TABLE_1_5),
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

    size = check_int(size, "size", minimum=16, maximum=1024)
    eta = check_scalar(eta, "eta", low=0.0, high=100.0, low_open=True)
    entries = _table_1_5_entries(size, eta)
    labs = _letter_labels(len(entries))
    rows = [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)]
    p_desc = Descriptor("central", DEFAULT_CENTRAL_ORDERS_TABLE_1_5)
    p_tab = _build_table("Table 1.6 (P)", p_desc, rows)
    odd = [o for o in DEFAULT_CENTRAL_ORDERS_TABLE_1_5 if sum(o) % 2 == 1]
    c_odd = _build_table("Table 1.6 (C)", Descriptor("blur", odd), rows)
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
    labs = _letter_labels(len(entries))
    return _build_table(name, desc, [(lab, cl, ds, im) for lab, (cl, ds, im) in zip(labs, entries)])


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
    turns so that background load affects them alike.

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

    repeats = check_int(repeats, "repeats", minimum=1, maximum=1000)
    if image is None:
        image = bundled_images(["moon"], size=None)["moon"]
    img = as_float_image(image, "image", min_ndim=2, max_ndim=2)
    odd = [o for o in DEFAULT_MELLIN_ORDERS if sum(o) % 2 == 1]
    plan = [(Descriptor("mellin"), 0.047), (Descriptor("central", DEFAULT_MELLIN_ORDERS), 0.515),
            (Descriptor("blur", odd), 31.078), (Descriptor("blur_ratio", odd), math.nan)]
    for desc, _ in plan:
        desc.compute(img[None])  # warm-up (imports, caches)
    # round robin, so that a busy moment hits every family alike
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
