"""Optional dependencies: import them where a feature needs them, with an error that names
the extra to install (``pip install 'veil[batch]'``) instead of a bare ``ImportError``."""

from __future__ import annotations

import importlib
from types import ModuleType

#: The extra that provides each optional top-level package (pyproject.toml's extras).
EXTRAS: dict[str, str] = {
    "dask": "batch",
    "distributed": "batch",
    "zarr": "batch",
    "pyarrow": "batch",
    "pandas": "batch",
    "matplotlib": "report",
    "torch": "torch",
    "cv2": "fast",
    "albumentations": "augment",
}


class MissingDependencyError(ImportError):
    """A feature's optional dependency is not installed; the message names the extra.

    Examples
    --------
    >>> from veil._optional import require
    >>> require("math", "a test").pi > 3
    True
    """


def require(module: str, feature: str) -> ModuleType:
    """Import ``module`` (dotted names allowed) for ``feature`` or raise
    :class:`MissingDependencyError` naming the veil extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        extra = EXTRAS.get(top)
        hint = f"pip install 'veil[{extra}]'" if extra else f"pip install {top}"
        raise MissingDependencyError(
            f"{top} is not installed ({feature} needs it); install it with {hint}"
        ) from exc
