"""Missing optional dependencies are named with the extra that installs them."""

from __future__ import annotations

import pytest

from veil._optional import EXTRAS, MissingDependencyError, require


def test_present_module_is_returned() -> None:
    assert require("math", "a test").sqrt(4.0) == 2.0


@pytest.mark.parametrize("module, extra", [("dask.array", "batch"), ("matplotlib", "report"),
                                           ("torch", "torch"), ("cv2", "fast")])
def test_missing_module_names_its_extra(module: str, extra: str,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def fake_import(name: str, *args: object, **kwargs: object) -> object:
        if name.split(".")[0] == module.split(".")[0]:
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    import sys

    for loaded in [m for m in sys.modules if m.split(".")[0] == module.split(".")[0]]:
        monkeypatch.delitem(sys.modules, loaded)
    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingDependencyError, match=rf"veil\[{extra}\]"):
        require(module, "the feature")
    assert EXTRAS[module.split(".")[0]] == extra


def test_unknown_package_gets_a_plain_pip_hint() -> None:
    with pytest.raises(MissingDependencyError, match="pip install no_such_pkg_xyz"):
        require("no_such_pkg_xyz", "the feature")
