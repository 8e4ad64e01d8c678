"""The invariance report (SPEC §3): every descriptor family under every degradation."""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._errors import VeilError
from .._validate import check_choice, check_int, check_scalar
from ..matching import FAMILIES, Descriptor, match, variance_ratio
from ._measure import describe_or_nan, matching_log_domain
from .degradations import DEGRADATIONS, DegradationType, DegradeFn
from .images import bundled_images, common_canvas

__all__ = ["invariance_report"]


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
    return matching_log_domain(q, db)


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
        feats = describe_or_nan(originals, d)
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
                qf = describe_or_nan(queries, d)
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
