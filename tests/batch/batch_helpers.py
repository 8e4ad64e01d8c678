"""Stand-in jobs and small inputs shared by the tests of veil.batch."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import cloudpickle
import numpy as np
from scipy import ndimage

from veil import batch
from veil.io import write_image

# The stand-in jobs below travel to the worker processes by value (no import of this module
# there, whatever sys.path the workers have).
cloudpickle.register_pickle_by_value(sys.modules[__name__])

N_IMAGES = 30


def blur_job(image, *, sigma=1.0, gain=1.0):
    out = ndimage.gaussian_filter(image.astype(np.float64) / 255.0, sigma) * gain
    return np.clip(np.rint(out * 255.0), 0, 255).astype(np.uint8)


def dying_job(image, *, marker, victim, sigma=1.0):
    """Kill the worker process the first time it meets ``victim`` (once, via a marker)."""
    if image[0, 0] == victim and not os.path.exists(marker):
        try:
            from distributed import get_worker

            get_worker()
        except ValueError:  # not on a worker: never kill the test process
            return blur_job(image, sigma=sigma)
        Path(marker).touch()
        os._exit(1)
    return blur_job(image, sigma=sigma)


def interrupted_job(image, *, marker, after, sigma=1.0):
    """Like Ctrl-C in the middle of a serial run: raise KeyboardInterrupt while a marker exists."""
    if os.path.exists(marker) and image[0, 0] == after:
        raise KeyboardInterrupt
    return blur_job(image, sigma=sigma)


def poison_job(image, *, victim):
    """Kill the worker process every time it meets ``victim`` (a poison image)."""
    if image[0, 0] == victim:
        from distributed import get_worker

        get_worker()  # never kill the test process itself
        os._exit(1)
    return blur_job(image)


def stats_job(images):
    return np.stack([[im.mean(), im.std(), im.max()] for im in images])


batch.register_job("test_blur", blur_job, replace=True)
batch.register_job("test_dying", dying_job, replace=True)
batch.register_job("test_interrupted", interrupted_job, replace=True)
batch.register_job("test_poison", poison_job, replace=True)
batch.register_job("test_stats", stats_job, kind="table", chunk_size=7, as_gray=True,
                   replace=True)


def make_images(root: Path, n: int = N_IMAGES, shape: tuple[int, ...] = (24, 20)) -> list[Path]:
    """``n`` small random PNGs in ``root``, ``a/`` and ``b/c/``; pixel (0, 0) holds the index."""
    rng = np.random.default_rng(42)
    paths = []
    for i in range(n):
        img = rng.integers(0, 256, shape, dtype=np.uint8)
        img[0, 0] = i  # an id the stand-in jobs can see
        sub = root / ("a" if i % 3 == 0 else "b/c" if i % 3 == 1 else "")
        sub.mkdir(parents=True, exist_ok=True)
        paths.append(write_image(sub / f"img{i:02d}.png", img))
    return paths


def manifest_lines(manifest: Path) -> list[dict]:
    """Every image record of a manifest, in order (the header left out)."""
    records = [json.loads(x) for x in manifest.read_text().splitlines() if x.strip()]
    return [r for r in records if "input" in r]


def output_pngs(out: Path) -> list[str]:
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*.png"))


def slow_job(image, *, delay=0.2):
    """Sleep, then copy: a run that is still going when a test interrupts it."""
    import time

    time.sleep(delay)
    return image.copy()


batch.register_job("test_slow", slow_job, replace=True)
