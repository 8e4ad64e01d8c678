"""Fixtures of the veil.batch tests."""

from __future__ import annotations

import pytest
from batch_helpers import make_images


@pytest.fixture(scope="module")
def client():
    """A 2-process Dask cluster (only for the tests that are about Dask itself)."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    cl = distributed.Client(cluster)
    yield cl
    cl.close()
    cluster.close()


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """30 small PNGs in a folder tree."""
    root = tmp_path_factory.mktemp("inputs")
    make_images(root)
    return root
