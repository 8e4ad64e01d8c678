"""Fixtures shared by the restoration tests."""

from __future__ import annotations

import numpy as np
import pytest
from skimage import data, transform


@pytest.fixture(scope="module")
def hazy_scene():
    """(clear, hazy, t): Koschmieder haze, A = 0.85, over a scene whose depth grows upwards
    (rows); the single-image priors' test case."""
    clear = transform.resize(data.astronaut() / 255.0, (96, 96), anti_aliasing=True)
    depth = np.linspace(1.5, 0.2, 96)[:, None] * np.ones((1, 96))
    t = np.exp(-1.0 * depth)[..., None]
    return clear, clear * t + 0.85 * (1.0 - t), t[..., 0]
