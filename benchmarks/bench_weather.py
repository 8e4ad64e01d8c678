"""Time veil.simulate.weather and veil.restore.deconvolve on 1080p RGB beside peers.

- ``simulate.weather`` on a 1920×1080 RGB uint8 image with a kernel of radius >= 64 px
  (target <= 150 ms), warm (kernel and its spectrum cached, as for video frames or batches)
  and cold (first call: kernel built, eigenvalues computed); also the default 1 mrad/px glow.
- ``restore.deconvolve`` (Wiener, automatic balance), same image (target <= 300 ms).
- Peers on the same image: albumentations ``RandomFog`` and imagecorruptions ``fog``
  (imagecorruptions needs ``np.float_`` under NumPy 2: patched here, never in the library).

Medians of several runs; the machine is shared, so the spread is printed too. The markdown
table replaces the block between the bench-weather markers of docs/weather.md.

With ``--split-error`` it measures instead the error of the split kernel (near part at full
resolution, far tail on the coarse grid: ``glow_scale="auto"``) against the full-resolution
kernel (``glow_scale=1``) and writes it between the split-error markers of docs/media.md.

Usage::

    python benchmarks/bench_weather.py [--repeats 7] [--split-error]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

np.float_ = np.float64  # type: ignore[attr-defined]  # noqa: NPY201 - imagecorruptions, benchmark only

from veil import _convolution, restore, simulate  # noqa: E402
from veil.simulate import weathering  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "weather.md"
START, END = "<!-- bench-weather:start -->", "<!-- bench-weather:end -->"
MEDIA_DOC = ROOT / "docs" / "media.md"
SPLIT_START, SPLIT_END = "<!-- split-error:start -->", "<!-- split-error:end -->"


def split_error() -> str:
    """The split kernel against the full-resolution one, default pixel angle (60° lens)."""
    from skimage import data, transform

    from veil import _grid, apsf, media

    lines = [SPLIT_START,
             "`simulate.weather` with the default split (`glow_scale=\"auto\"`) against the "
             "full-resolution kernel (`glow_scale=1`), `skimage.data.astronaut` resized, float64 "
             "in [0, 1], default pixel angle (60° lens), calibrated model. Written by "
             "`benchmarks/bench_weather.py --split-error`.", "",
             "| image | coarse factor | T | q | max error | mean error | 99.9 % quantile |",
             "|---|---|---|---|---|---|---|"]
    for shape in ((540, 960), (1080, 1920)):
        img = transform.resize(data.astronaut(), shape, anti_aliasing=True)
        pa = media.default_pixel_angle(shape[1])
        s = _grid.kernel_scale(shape, apsf.GLOW_CONE / pa, apsf.MAX_KERNEL_SIZE)
        for T, q in ((1.0, 0.8), (2.0, 0.875), (4.0, 0.9), (8.0, 0.95)):
            a = simulate.weather(img, T, q, precision="double")
            b = simulate.weather(img, T, q, precision="double", glow_scale=1, max_size=4001)
            d = np.abs(a - b)
            lines.append(f"| {shape[1]}×{shape[0]} | {s} | {T:g} | {q:g} | {d.max():.1e} | "
                         f"{d.mean():.1e} | {np.quantile(d, 0.999):.1e} |")
            print(lines[-1], flush=True)
    lines.append(SPLIT_END)
    block = "\n".join(lines)
    if MEDIA_DOC.exists():
        text = MEDIA_DOC.read_text()
        if SPLIT_START in text and SPLIT_END in text:
            head, rest = text.split(SPLIT_START, 1)
            MEDIA_DOC.write_text(f"{head}{block}{rest.split(SPLIT_END, 1)[1]}")
    return block


def timeit(fn, repeats: int) -> tuple[float, float, float]:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.min(ts)), float(np.max(ts))


def test_image() -> np.ndarray:
    from skimage import data, transform

    img = transform.resize(data.astronaut(), (1080, 1920), anti_aliasing=True)
    return (img * 255).round().astype(np.uint8)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--split-error", action="store_true",
                    help="measure the split kernel's error instead (docs/media.md)")
    args = ap.parse_args(argv)
    if args.split_error:
        print(split_error())
        return 0
    img = test_image()
    rows = []
    T, q = 2.0, 0.875  # fog

    # Radius >= 64 px: 0.005 rad/px puts the 40° glow cone at ~140 px radius.
    for pa in (0.005, 0.001):
        k = simulate.weather_kernel(T, q, pixel_angle=pa)
        weathering._apsf_kernel.cache_clear()
        _convolution._SPECTRUM_CACHE.clear()
        t0 = time.perf_counter()
        simulate.weather(img, T, q, pixel_angle=pa)
        cold = time.perf_counter() - t0
        med, lo, hi = timeit(lambda pa=pa: simulate.weather(img, T, q, pixel_angle=pa),
                             args.repeats)
        rows.append((f"veil simulate.weather, fog T=2, {pa:g} rad/px (kernel "
                     f"{k.shape[0]}×{k.shape[1]}, radius {k.shape[0] // 2})", med, lo, hi,
                     f"cold first call {cold * 1e3:.0f} ms"))

    # The default: a 60° lens (0.00055 rad/px at 1920 px), the glow split into a near part
    # at full resolution and a far tail on the coarse grid.
    _convolution._SPECTRUM_CACHE.clear()
    t0 = time.perf_counter()
    simulate.weather(img, T, q)
    cold = time.perf_counter() - t0
    med, lo, hi = timeit(lambda: simulate.weather(img, T, q), args.repeats)
    rows.append(("veil simulate.weather, fog T=2, default pixel angle (60° lens, "
                 f"{np.radians(60) / 1920:.5f} rad/px; split kernel, near part full "
                 "resolution, tail on the coarse grid)", med, lo, hi,
                 f"cold first call {cold * 1e3:.0f} ms"))

    k = simulate.weather_kernel(T, q, pixel_angle=0.005)
    foggy = simulate.weather(img, T, q, pixel_angle=0.005)
    # deconvolve: the kernel spectrum is cached after the first call, as in weather().
    restore.deconvolve(foggy, k)
    med, lo, hi = timeit(lambda: restore.deconvolve(foggy, k), args.repeats)
    rows.append((f"veil restore.deconvolve, Wiener auto (kernel {k.shape[0]}², same image)",
                 med, lo, hi, ""))
    med, lo, hi = timeit(lambda: simulate.convolve(img, k), args.repeats)
    rows.append(("veil simulate.convolve (float64 output), same kernel", med, lo, hi, ""))

    try:
        import albumentations as A

        fog = A.RandomFog(fog_coef_range=(0.3, 0.3), alpha_coef=0.08, p=1.0)
        fog(image=img)
        med, lo, hi = timeit(lambda: fog(image=img), args.repeats)
        rows.append(("albumentations RandomFog (fog_coef 0.3)", med, lo, hi, "peer"))
    except Exception as exc:  # a peer's API change must not stop the benchmark
        rows.append((f"albumentations RandomFog: failed ({exc})", np.nan, np.nan, np.nan, ""))
    try:
        from imagecorruptions import corrupt

        corrupt(img, corruption_name="fog", severity=3)
        med, lo, hi = timeit(lambda: corrupt(img, corruption_name="fog", severity=3),
                             args.repeats)
        rows.append(("imagecorruptions fog (severity 3)", med, lo, hi, "peer"))
    except Exception as exc:
        rows.append((f"imagecorruptions fog: failed ({exc})", np.nan, np.nan, np.nan, ""))

    load = os.getloadavg()[0]
    lines = [f"1920×1080 RGB uint8 (`skimage.data.astronaut` resized), {args.repeats} runs, "
             f"median [min–max] in ms; shared 2-core machine, load average {load:.1f} at the "
             f"end of the run ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). Warm = "
             "kernel and spectrum cached (repeated frames); the cold first call is noted.",
             "", "| operation | median ms | min–max ms | note |", "|---|---|---|---|"]
    for name, med, lo, hi, note in rows:
        lines.append(f"| {name} | {med * 1e3:.0f} | {lo * 1e3:.0f}–{hi * 1e3:.0f} | {note} |")
    block = "\n".join(lines)
    print(block)
    if DOC.exists():
        text = DOC.read_text()
        if START in text and END in text:
            head, rest = text.split(START, 1)
            tail = rest.split(END, 1)[1]
            DOC.write_text(f"{head}{START}\n{block}\n{END}{tail}")
            print(f"updated {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
