"""Smoke test of an installed wheel (``make smoke``): run by a fresh venv's Python, outside
the source tree, with the wheel and sdist in the folder given as the only argument.

Not collected by pytest (no ``test_`` prefix): it checks the *installed* package.
"""

from __future__ import annotations

import pathlib
import subprocess
import sys
import tarfile
import tempfile

import numpy as np


def main(dist: pathlib.Path) -> None:
    import veil
    from veil import apsf, invariants, restore, simulate

    assert "site-packages" in veil.__file__, f"not the installed wheel: {veil.__file__}"
    assert apsf.calibrated_range()[0][0] > 0             # package data inside the wheel
    from skimage import data

    clear = data.camera()[::8, ::8] / 255.0
    foggy = simulate.weather(clear, T=2.0, q=0.85, pixel_angle=0.05)
    back = restore.unweather(foggy, 2.0, 0.85, pixel_angle=0.05)
    assert np.abs(back - clear).mean() < np.abs(foggy - clear).mean()
    assert np.isfinite(invariants.central_invariant(clear, [(3, 2)])).all()
    with tempfile.TemporaryDirectory() as tmp:
        src, out = pathlib.Path(tmp) / "a.png", pathlib.Path(tmp) / "b.png"
        veil.io.write_image(src, (clear * 255).astype(np.uint8))
        subprocess.run([pathlib.Path(sys.executable).with_name("veil"), "simulate", "weather",
                        str(src), str(out), "--T", "2", "--q", "0.85"], check=True)
        assert out.exists()
    sdist = next(dist.glob("veil-*.tar.gz"))
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    for needed in ("conftest.py", "tests/data/mc_reference.json", "tests/test_golden.py"):
        assert needed in names, f"the sdist lacks {needed}"
    print(f"smoke: veil {veil.__version__} from the wheel, numpy {np.__version__}: ok")


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]).resolve())
