"""Missing optional dependencies are named with the extra that installs them."""

from __future__ import annotations

import sys

import pytest

from veil._optional import EXTRAS, MissingDependencyError, require


def test_present_module_is_returned() -> None:
    assert require("math", "a test").sqrt(4.0) == 2.0


@pytest.mark.parametrize("module, extra", [("dask.array", "batch"), ("matplotlib", "report"),
                                           ("torch", "torch"), ("cv2", "fast")])
def test_missing_module_names_its_extra(module: str, extra: str,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    # a None entry in sys.modules makes the import fail as if the package were absent
    monkeypatch.setitem(sys.modules, module.split(".")[0], None)
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(MissingDependencyError, match=rf"veil\[{extra}\]"):
        require(module, "the feature")
    assert EXTRAS[module.split(".")[0]] == extra


def test_unknown_package_gets_a_plain_pip_hint() -> None:
    with pytest.raises(MissingDependencyError, match="pip install no_such_pkg_xyz"):
        require("no_such_pkg_xyz", "the feature")
