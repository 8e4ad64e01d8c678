"""Recognition with invariant descriptors: feature vectors, matching, discrimination (SPEC §3).

A :class:`Descriptor` names an invariant family of :mod:`veil.invariants` and the orders at
which it is evaluated; :func:`describe` turns images into an ``(N, F)`` matrix of real
features; :func:`match` finds, for each query vector, the nearest database vectors; and
:func:`variance_ratio` measures how well a feature separates classes (thesis eqs. 1.34–1.35).

The distance
------------
Ratio invariants span many orders of magnitude and change sign (``P(6,3)`` is 2.06 for the
thesis's moon and −0.66 for Jupiter), so raw Euclidean distances would be dominated by the one
feature with the largest values. :func:`match` therefore compares features in a
**sign-preserving log domain** and **standardizes** them over the database:

1. ``t = sign(x) · log(1 + |x| / s)`` per feature (:func:`signed_log`), with the floor
   ``s = log_floor · median_database(|x|)``. Unlike ``sign(x)·log|x|``, this map is
   continuous and strictly increasing (``−0.5`` and ``2`` cannot collide), logarithmic for
   ``|x| ≫ s`` (ratios compare by their quotient) and linear near zero (no blow-up when a
   ratio crosses zero);
2. ``z = (t − mean) / std`` with the database's mean and standard deviation; a feature that is
   constant over the database (std ≤ 1e-12 of its scale) keeps unit scale instead of
   dividing by zero;
3. phases (the complex family Z, ``Descriptor.periodic``) are compared by the **chord
   distance** ``|e^{iθ} − e^{iφ}| = 2 |sin((θ − φ)/2)|`` — a monotone function of the circular
   difference — divided by the database's circular standard deviation ``sqrt(−2 ln R)``
   (``R`` the mean resultant length);
4. the distance is Euclidean over the standardized features; the nearest neighbours are found
   with one matrix product per block of queries (``‖a − b‖² = ‖a‖² + ‖b‖² − 2 a·b``), and the
   returned distances are recomputed directly for the selected neighbours (no cancellation
   error).

Warnings
--------
Standardization makes distances depend on the database: adding images changes them (not the
nearest neighbour of an exact duplicate). Features with a heavy tail across the database
(one image with a huge ratio) still weigh more after the log map than after a rank transform.

References
----------
.. [1] The thesis, chapter 1, §1.5 (experiments, eqs. 1.34–1.35).
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._errors import VeilError
from ._validate import (
    as_float_image,
    check_bool,
    check_choice,
    check_int,
    check_orders,
    check_scalar,
)

__all__ = [
    "FAMILIES",
    "Descriptor",
    "describe",
    "match",
    "signed_log",
    "standardize",
    "variance_ratio",
]

#: Family name → (function name in :mod:`veil.invariants`, symbol, takes ``n``).
FAMILIES: dict[str, tuple[str, str, bool]] = {
    "mellin": ("mellin_invariant", "k", False),
    "central": ("central_invariant", "P", False),
    "combined": ("combined_invariant", "B", True),
    "complex": ("complex_invariant", "Z", True),
    "hu": ("hu_invariants", "hu", False),
    "blur": ("blur_invariants", "C", False),
    "blur_ratio": ("blur_ratio_invariant", "E1", False),
    "blur_combined": ("blur_combined_invariant", "E1B", True),
}

_BLUR_FAMILIES = ("blur", "blur_ratio", "blur_combined")
# Cap on the pixels handed to one invariant call (bounds the memory of a batch).
_BATCH_PIXELS = 8_000_000


def _invariants() -> Any:
    from . import invariants

    return invariants


@dataclass(frozen=True)
class Descriptor:
    """An invariant family evaluated at a list of orders: one feature per order.

    Parameters
    ----------
    family : str
        ``"mellin"`` (k, Definition 1), ``"central"`` (P, Definition 2), ``"combined"``
        (B, Definition 3), ``"complex"`` (Z, Definition 4, used as its phase), ``"hu"`` (Hu's
        seven invariants), ``"blur"`` (Flusser–Suk C(p, q), normalized), ``"blur_ratio"``
        (E1: ``C(p,q)/C(q,p)``) or ``"blur_combined"``
        (E1: ``[C(p,q)/C(q,p)]·[C(q+n,p+n)/C(p+n,q+n)]``).
    orders : sequence of (s, v) pairs, optional
        Orders; default: the default of the :mod:`veil.invariants` function (the thesis's
        table orders, SPEC §3). Not accepted for ``"hu"``. The blur families need ``s + v``
        odd (C vanishes for even orders); ratio families need ``s ≠ v`` (the ratio would be 1).
    n : int
        Shift of the combined constructions (``"combined"``, ``"complex"``,
        ``"blur_combined"``), ``n ≥ 1``.

    Attributes
    ----------
    periodic : bool
        True when the features are angles (the Z phases): compared on the circle.
    feature_names : tuple of str
        One name per feature, e.g. ``"P(6,3)"``.

    Raises
    ------
    VeilError
        Unknown family, bad orders, or ``n`` out of range.

    Examples
    --------
    >>> Descriptor("central", [(6, 3), (4, 3)]).feature_names
    ('P(6,3)', 'P(4,3)')
    >>> Descriptor("complex", [(3, 1)], n=2).periodic
    True
    """

    family: str
    orders: Sequence[Sequence[float]] | None = None
    n: int = 1

    def __post_init__(self) -> None:
        check_choice(self.family, "family", FAMILIES)
        n = check_int(self.n, "n", minimum=1, maximum=64)
        object.__setattr__(self, "n", n)
        if self.family == "hu":
            if self.orders is not None:
                raise VeilError("the 'hu' family has fixed invariants; orders must be None")
            return
        orders = self.orders
        if orders is None:
            fn = getattr(_invariants(), FAMILIES[self.family][0])
            default = inspect.signature(fn).parameters["orders"].default
            if default is inspect.Parameter.empty:
                raise VeilError(f"veil.invariants.{fn.__name__} has no default orders; "
                                "give orders")
            orders = default
        integer = self.family != "mellin"
        pairs = check_orders(orders, "orders", integer=integer, minimum=0)
        for s, v in pairs:
            if s == v:
                raise VeilError(f"orders ({s}, {v}): s == v gives the constant 1 for a ratio "
                                "invariant; use s != v")
            if self.family != "mellin" and s + v == 1:
                raise VeilError(f"orders ({s}, {v}): first-order central moments vanish at "
                                "the centroid (μ10 = μ01 = 0), so this feature is undefined")
            if self.family in _BLUR_FAMILIES and (s + v) % 2 == 0:
                raise VeilError(f"orders ({s}, {v}): the {self.family!r} family needs s + v "
                                "odd (Flusser's C(p, q) is identically 0 for p + q even)")
        if self.family == "mellin":
            pairs = [(int(s) if float(s).is_integer() else s,
                      int(v) if float(v).is_integer() else v) for s, v in pairs]
        object.__setattr__(self, "orders", tuple(pairs))

    @property
    def periodic(self) -> bool:
        return self.family == "complex"

    @property
    def n_features(self) -> int:
        return 7 if self.orders is None else len(self.orders)

    @property
    def feature_names(self) -> tuple[str, ...]:
        if self.orders is None:
            return tuple(f"hu{i}" for i in range(1, 8))
        sym = FAMILIES[self.family][1]
        suffix = f";n={self.n}" if FAMILIES[self.family][2] and self.n != 1 else ""
        return tuple(f"{sym}({s:g},{v:g}{suffix})" for s, v in self.orders)

    def compute(self, batch: np.ndarray) -> np.ndarray:
        """Features of a batch ``(N, H, W)`` of same-sized images → ``(N, F)``."""
        fn = getattr(_invariants(), FAMILIES[self.family][0])
        kwargs: dict[str, Any] = {}
        if self.orders is not None:
            kwargs["orders"] = [tuple(o) for o in self.orders]
        if FAMILIES[self.family][2]:
            kwargs["n"] = self.n
        if self.family == "complex":
            kwargs["phase"] = True
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = np.asarray(fn(batch, **kwargs))
        return out.reshape(batch.shape[0], -1).astype(np.float64, copy=False)


def _as_descriptor(descriptor: Any) -> Descriptor:
    if isinstance(descriptor, Descriptor):
        return descriptor
    if isinstance(descriptor, str):
        return Descriptor(descriptor)
    raise VeilError(f"descriptor must be a Descriptor or a family name, got {descriptor!r}")


def _image_list(images: Any) -> list[np.ndarray]:
    if isinstance(images, np.ndarray) or (
            not isinstance(images, Sequence) or isinstance(images, (str, bytes))):
        arr = as_float_image(images, "images", min_ndim=2, max_ndim=3)
        return [arr] if arr.ndim == 2 else list(arr)
    if len(images) == 0:
        raise VeilError("images is empty; give at least one image")
    return [as_float_image(im, f"images[{i}]", min_ndim=2, max_ndim=2)
            for i, im in enumerate(images)]


def describe(images: Any, descriptor: Descriptor | str = "central") -> np.ndarray:
    """Feature vectors of images: one row per image, one column per order.

    Parameters
    ----------
    images : array_like or sequence of array_like
        A ``(H, W)`` image, an ``(N, H, W)`` batch, or a list of 2-D gray images of any sizes
        (same-sized ones are computed together in one batched moment product). Convert colour
        images first (:func:`veil.io.to_gray`).
    descriptor : Descriptor or str
        What to compute; a family name means its default orders.

    Returns
    -------
    ndarray
        float64 ``(N, F)``; Z as phases in radians ``(−π, π]``.

    Raises
    ------
    VeilError
        Bad images, an image without mass, or a feature that is not finite (a ratio whose
        denominator vanishes, e.g. ``P(s, v)`` for an image symmetric about an axis with ``v``
        odd). The message names the image and the feature.

    Examples
    --------
    >>> img = np.zeros((16, 16)); img[3:9, 4:13] = 1.0; img[3, 4] = 3.0
    >>> f = describe([img, 2.0 * img], Descriptor("central", [(3, 2), (2, 1)]))
    >>> f.shape, bool(np.allclose(f[0], f[1]))
    ((2, 2), True)
    """
    desc = _as_descriptor(descriptor)
    ims = _image_list(images)
    out = np.empty((len(ims), desc.n_features))
    groups: dict[tuple[int, int], list[int]] = {}
    for i, im in enumerate(ims):
        groups.setdefault(im.shape, []).append(i)
    for shape, idx in groups.items():
        step = max(1, _BATCH_PIXELS // (shape[0] * shape[1]))
        for k in range(0, len(idx), step):
            chunk = idx[k:k + step]
            feats = desc.compute(np.stack([ims[i] for i in chunk]))
            if feats.shape[1] != desc.n_features:
                raise VeilError(f"{desc.family} returned {feats.shape[1]} features, expected "
                                f"{desc.n_features}")
            out[chunk] = feats
    bad = ~np.isfinite(out)
    if bad.any():
        i, j = (int(a[0]) for a in np.nonzero(bad))
        if np.isinf(out[i, j]):  # only the intensity-dependent families can overflow
            raise VeilError(f"image {i}: feature {desc.feature_names[j]} overflows float64 "
                            f"({out[i, j]!r}): {desc.family} depends on the intensity scale; "
                            "rescale the image (e.g. to [0, 1]) or use a contrast-invariant "
                            "family")
        raise VeilError(f"image {i}: feature {desc.feature_names[j]} is {out[i, j]!r} (its "
                        "denominator vanishes, e.g. by a symmetry of the image); choose other "
                        "orders or another family")
    return out


# --------------------------------------------------------------------------------------------
# the distance
# --------------------------------------------------------------------------------------------
def signed_log(x: Any, floor: Any = 1.0) -> np.ndarray:
    """Sign-preserving log map ``sign(x) · log(1 + |x| / floor)`` (SPEC §3).

    Parameters
    ----------
    x : array_like
        Values (any sign).
    floor : float or array_like
        Positive scale below which the map is linear (broadcast against ``x``).

    Returns
    -------
    ndarray
        Same shape as ``x``; odd, continuous and strictly increasing.

    Raises
    ------
    VeilError
        A non-positive or non-finite floor.

    Examples
    --------
    >>> signed_log([-1e3, -1.0, 0.0, 1.0, 1e3], 1.0).round(3)
    array([-6.909, -0.693,  0.   ,  0.693,  6.909])
    """
    x = _real_array(x, "x")
    s = _real_array(floor, "floor")
    if np.any(s <= 0):
        raise VeilError("floor must be positive and finite")
    return np.sign(x) * np.log1p(np.abs(x) / s)


def _real_array(x: Any, name: str) -> np.ndarray:
    if isinstance(x, (str, bytes)) or x is None:
        raise VeilError(f"{name} must be real numbers, got {x!r}")
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise VeilError(f"{name} contains NaN or Inf; only finite values are accepted")
    return arr


def _check_features(x: Any, name: str, n_cols: int | None = None) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise VeilError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise VeilError(f"{name} must be a non-empty (N, F) array of feature vectors, got "
                        f"shape {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise VeilError(f"{name} contains non-finite values; features must be finite")
    if n_cols is not None and arr.shape[1] != n_cols:
        raise VeilError(f"{name} has {arr.shape[1]} features per row but the database has "
                        f"{n_cols}; describe both with the same descriptor")
    return arr


def _periodic_mask(periodic: Any, n: int) -> np.ndarray:
    if isinstance(periodic, (bool, np.bool_)):
        return np.full(n, bool(periodic))
    mask = np.asarray(periodic, dtype=bool)
    if mask.shape != (n,):
        raise VeilError(f"periodic must be a bool or {n} bools (one per feature), got shape "
                        f"{mask.shape}")
    return mask


def standardize(query: Any, database: Any, *, periodic: Any = False, log: bool = True,
                log_floor: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """Embed features where Euclidean distance is the matching distance (module docstring).

    Parameters
    ----------
    query, database : array_like
        ``(Nq, F)`` and ``(Nd, F)`` raw features (a single vector is one row).
    periodic : bool or sequence of bool
        Which features are angles (radians); they become two columns (cos, sin).
    log : bool
        Apply :func:`signed_log` to the non-periodic features first.
    log_floor : float
        Floor of the log map relative to the database's median ``|x|`` per feature,
        ``(0, 1e6]``.

    Returns
    -------
    (ndarray, ndarray)
        The standardized query and database, ``(Nq, F')`` and ``(Nd, F')``.

    Raises
    ------
    VeilError
        Bad shapes, non-finite values, bad options.

    Examples
    --------
    >>> q, d = standardize([[2.0]], [[1.0], [3.0]], log=False)
    >>> q.ravel(), d.ravel()
    (array([0.]), array([-1.,  1.]))
    """
    db = _check_features(database, "database")
    q = _check_features(query, "query", db.shape[1])
    mask = _periodic_mask(periodic, db.shape[1])
    log_floor = check_scalar(log_floor, "log_floor", low=0.0, high=1e6, low_open=True)
    log = check_bool(log, "log")
    qs, ds = [], []
    lin = ~mask
    if lin.any():
        a, b = q[:, lin], db[:, lin]
        if log:
            med = np.median(np.abs(b), axis=0)
            big = np.max(np.abs(b), axis=0)
            floor = log_floor * np.where(med > 0, med, np.where(big > 0, big, 1.0))
            a, b = signed_log(a, floor), signed_log(b, floor)
        mean = b.mean(axis=0)
        std = b.std(axis=0)
        scale = np.maximum(np.abs(mean), 1.0)
        std = np.where(std > 1e-12 * scale, std, 1.0)
        qs.append((a - mean) / std)
        ds.append((b - mean) / std)
    if mask.any():
        a, b = q[:, mask], db[:, mask]
        r = np.abs(np.exp(1j * b).mean(axis=0))
        spread = np.sqrt(-2.0 * np.log(np.clip(r, 1e-300, 1.0)))
        spread = np.where(spread > 1e-12, spread, 1.0)
        for arr, dest in ((a, qs), (b, ds)):
            dest.append(np.concatenate([np.cos(arr) / spread, np.sin(arr) / spread], axis=1))
    return np.concatenate(qs, axis=1), np.concatenate(ds, axis=1)


def match(query: Any, database: Any, k: int = 1, *, descriptor: Descriptor | None = None,
          periodic: Any = None, log: bool | None = None, log_floor: float = 1e-2,
          block: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nearest database vectors of each query vector (SPEC §3).

    Parameters
    ----------
    query : array_like
        ``(Nq, F)`` features of the queries (or one ``(F,)`` vector).
    database : array_like
        ``(Nd, F)`` features of the database.
    k : int
        Neighbours per query, ``1 ≤ k ≤ Nd``.
    descriptor : Descriptor, optional
        The descriptor that made the features: sets ``periodic`` (Z phases) and ``log``.
    periodic : bool or sequence of bool, optional
        Angle features (default: from ``descriptor``, else none).
    log : bool, optional
        Use the sign-preserving log map (default True, except for angles).
    log_floor : float
        Relative floor of the log map (see :func:`standardize`).
    block : int, optional
        Queries per matrix product (default: sized to keep the distance block near 32 MB).

    Returns
    -------
    indices : ndarray
        int64 ``(Nq, k)``: database rows, nearest first (ties: lower index first).
    distances : ndarray
        float64 ``(Nq, k)``: standardized Euclidean distances.

    Raises
    ------
    VeilError
        Bad shapes, non-finite features, ``k`` out of range.

    Examples
    --------
    >>> db = np.array([[1.0, 10.0], [2.0, -5.0], [4.0, 0.5]])
    >>> idx, dist = match(db[[2, 0]] * 1.001, db)
    >>> idx.ravel()
    array([2, 0])
    """
    db = _check_features(database, "database")
    q = _check_features(query, "query", db.shape[1])
    k = check_int(k, "k", minimum=1, maximum=db.shape[0])
    if periodic is None:
        periodic = descriptor.periodic if descriptor is not None else False
    if log is None:
        log = True
    qz, dz = standardize(q, db, periodic=periodic, log=log, log_floor=log_floor)
    nq, nd = qz.shape[0], dz.shape[0]
    if block is None:
        block = max(1, 4_000_000 // nd)
    block = check_int(block, "block", minimum=1)
    dnorm = np.einsum("ij,ij->i", dz, dz)
    idx_out = np.empty((nq, k), dtype=np.int64)
    dist_out = np.empty((nq, k))
    for start in range(0, nq, block):
        a = qz[start:start + block]
        # ‖a − b‖² − ‖a‖² (constant per row, not needed to rank), in place
        d2 = a @ dz.T
        d2 *= -2.0
        d2 += dnorm[None, :]
        # the expansion loses ~1e-12 of ‖a‖² + ‖b‖² to cancellation: every candidate within
        # that tolerance of the k-th best is re-ranked with exact distances below
        tol = 1e-9 * (np.einsum("ij,ij->i", a, a) + dnorm.max()) + 1e-300
        if k == 1:
            best = d2.argmin(axis=1)
            thr = d2[np.arange(a.shape[0]), best] + tol
        else:
            thr = np.partition(d2, k - 1, axis=1)[:, k - 1] + tol
        close = d2 <= thr[:, None]
        if k == 1:  # most rows have one candidate: scan only the others
            many = np.flatnonzero(np.count_nonzero(close, axis=1) > 1)
            one = np.setdiff1d(np.arange(a.shape[0]), many, assume_unique=True)
            r_m, cols_m = np.nonzero(close[many])
            rows = np.concatenate([one, many[r_m]])
            cols = np.concatenate([best[one], cols_m])
        else:
            rows, cols = np.nonzero(close)
        diff = a[rows] - dz[cols]
        exact = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        order = np.lexsort((cols, exact, rows))  # by row, then distance, then index
        rows, cols, exact = rows[order], cols[order], exact[order]
        first = np.searchsorted(rows, np.arange(a.shape[0]))
        take = first[:, None] + np.arange(k)[None, :]
        idx_out[start:start + block] = cols[take]
        dist_out[start:start + block] = exact[take]
    return idx_out, dist_out


# --------------------------------------------------------------------------------------------
# discrimination
# --------------------------------------------------------------------------------------------
def variance_ratio(features: Any, labels: Any) -> np.ndarray | float:
    """Between-class over within-class variance per feature (thesis eqs. 1.34–1.35).

    With N samples in K classes, class means ``μ_i``, overall mean ``μ`` and class sizes
    ``n_i``: ``Var_b = 1/(K−1) Σ_i n_i (μ_i − μ)²``, ``Var_w = 1/(N−K) Σ_i Σ_j (x_ij − μ_i)²``;
    the result is ``Var_b / Var_w`` (an ANOVA F statistic). Large values: the feature
    separates the classes well relative to its spread within a class.

    Parameters
    ----------
    features : array_like
        ``(N,)`` or ``(N, F)`` real values.
    labels : array_like
        ``(N,)`` class labels (any hashable values), at least 2 classes and ``N > K``.

    Returns
    -------
    float or ndarray
        ``(F,)`` ratios (a float for 1-D ``features``); ``inf`` where the within-class
        variance is 0 but the between-class one is not.

    Raises
    ------
    VeilError
        Mismatched lengths, fewer than 2 classes, no sample beyond one per class, non-finite
        values, or a feature constant over all samples (0 / 0).

    Warnings
    --------
    The ratio is not scale-free across features of different transforms: compare families on
    the same transform (e.g. all after :func:`signed_log`). It is also dominated by the worst
    class; a single mismatched class can hide behind a large ratio of the others.

    Examples
    --------
    >>> variance_ratio([1.0, 2.0, 3.0, 7.0, 8.0, 9.0], [0, 0, 0, 1, 1, 1])
    54.0
    """
    x = np.asarray(features)
    if x.dtype.kind not in "biuf":
        raise VeilError(f"features must be real numbers, got dtype {x.dtype}")
    x = x.astype(np.float64)
    one = x.ndim == 1
    if one:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise VeilError(f"features must be (N,) or (N, F), got shape {np.shape(features)}")
    if not np.all(np.isfinite(x)):
        raise VeilError("features contains non-finite values")
    lab = np.asarray(labels)
    if lab.ndim != 1 or lab.shape[0] != x.shape[0]:
        raise VeilError(f"labels must be 1-D with one label per sample ({x.shape[0]}), got "
                        f"shape {lab.shape}")
    _, inv, counts = np.unique(lab, return_inverse=True, return_counts=True)
    n, kk = x.shape[0], counts.size
    if kk < 2:
        raise VeilError("labels must name at least 2 classes")
    if n <= kk:
        raise VeilError(f"{n} samples in {kk} classes: the within-class variance needs more "
                        "samples than classes (N > K)")
    sums = np.zeros((kk, x.shape[1]))
    np.add.at(sums, inv, x)
    means = sums / counts[:, None]
    mu = x.mean(axis=0)
    var_b = (counts[:, None] * (means - mu) ** 2).sum(axis=0) / (kk - 1)
    var_w = ((x - means[inv]) ** 2).sum(axis=0) / (n - kk)
    if np.any((var_w == 0) & (var_b == 0)):
        j = int(np.flatnonzero((var_w == 0) & (var_b == 0))[0])
        raise VeilError(f"feature {j} is constant over all samples: the variance ratio is "
                        "0 / 0")
    with np.errstate(divide="ignore"):
        ratio = np.where(var_w > 0, var_b / np.where(var_w > 0, var_w, 1.0), np.inf)
    return float(ratio[0]) if one else ratio
