"""Golden outputs of the public API: the same calls give the same results after a refactor.

Every valid call registered by the bad-input sweep (``test_bad_input.BASE_CALLS``: each public
function on small fixed inputs), plus the extra calls below, is replayed and its result reduced
to arrays (nested tuples, dicts and dataclasses flattened; files by SHA-256). The references in
``tests/data/golden/<module>.<function>.npz`` were recorded before the package was split into
subpackages. A deliberate behaviour change regenerates only the entries it changes::

    VEIL_UPDATE_GOLDEN=simulate.weather,apsf.kernel pytest tests/test_golden.py

(``VEIL_UPDATE_GOLDEN=all`` rewrites every entry) and says so in its commit message.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import test_bad_input as sweep
from veil import augment, degrade, io, simulate

GOLDEN_DIR = pathlib.Path(__file__).parent / "data" / "golden"
RTOL, ATOL = 1e-6, 1e-9
_WHOLE = 1024       # arrays up to this size are stored whole
# Results that are not reproducible by design: timings, and noise drawn without a seed.
_UNPINNED_CALLS = {"experiments.k_vs_c_timing", "degrade.add_noise"}
_UNPINNED_FIELDS = ("seconds",)
_RNG = np.random.default_rng(7)
_IMG = _RNG.random((24, 24))
_RGB8 = (_RNG.random((24, 32, 3)) * 255).astype(np.uint8)


def _extra_calls() -> list[tuple[str, str, Callable[..., Any], dict[str, Any]]]:
    """Calls the sweep does not make: transforms applied to images, seeded degradations."""
    out: list[tuple[str, str, Callable[..., Any], dict[str, Any]]] = []
    for name in getattr(augment, "__all__", []):
        cls = getattr(augment, name)
        if isinstance(cls, type) and name[0].isupper() and name not in ("Depth",):
            out.append(("augment", f"{name}.__call__",
                        lambda cls=cls: _apply_transform(cls), {}))
    out.append(("simulate", "weather.rgb8",
                lambda: simulate.weather(_RGB8, T=2.0, q=0.85, pixel_angle=0.05), {}))
    out.append(("degrade", "noise.seeded",
                lambda: degrade.noise(_IMG, 0.05, seed=3), {}))
    out.append(("io", "write_image.png",
                lambda: _file_hash(lambda p: io.write_image(p, _RGB8)), {}))
    return out


def _apply_transform(cls: type) -> Any:
    try:
        t = cls(p=1.0, seed=11)
    except TypeError:
        t = cls(seed=11)
    result = t(image=_RGB8)
    return result["image"] if isinstance(result, dict) else result


def _file_hash(write: Callable[[pathlib.Path], Any]) -> np.ndarray:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "out.png"
        write(path)
        digest = hashlib.sha256(path.read_bytes()).digest()
    return np.frombuffer(digest, dtype=np.uint8).copy()


def _flatten(value: Any, prefix: str, out: dict[str, np.ndarray], depth: int = 0) -> None:
    """Reduce a result to named arrays; objects without data become their type name."""
    if depth > 8 or (callable(value) and not hasattr(value, "shape")):
        out[prefix] = np.frombuffer(hashlib.sha256(
            getattr(value, "__qualname__", type(value).__qualname__).encode()).digest(),
            np.uint8).copy()
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _flatten(getattr(value, f.name), f"{prefix}.{f.name}", out, depth + 1)
    elif isinstance(value, dict):
        for k in sorted(value, key=str):
            _flatten(value[k], f"{prefix}[{k}]", out, depth + 1)
    elif isinstance(value, (tuple, list)) and not (
            value and all(isinstance(v, (int, float, complex, np.number)) for v in value)):
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}[{i}]", out, depth + 1)
    elif isinstance(value, (str, os.PathLike)) and os.path.isfile(value):
        # a written file: its content, not its (temporary) name
        digest = hashlib.sha256(pathlib.Path(value).read_bytes()).digest()
        out[prefix + ":file"] = np.frombuffer(digest, np.uint8).copy()
    elif isinstance(value, (str, bytes)):
        raw = value.encode() if isinstance(value, str) else value
        out[prefix] = np.frombuffer(hashlib.sha256(raw).digest(), np.uint8).copy()
    elif value is None or isinstance(value, (bool, int, float, complex, np.number, np.ndarray,
                                             tuple, list)):
        arr = np.asarray(value)
        if arr.dtype == object:
            _flatten(list(arr.ravel()), prefix, out, depth + 1)
        else:
            _store(arr, prefix, out)
    elif hasattr(value, "columns") and hasattr(value, "to_numpy"):    # pandas DataFrame
        for col in value.columns:
            _flatten(value[col].to_numpy(), f"{prefix}[{col}]", out, depth + 1)
    elif hasattr(value, "to_numpy") and callable(value.to_numpy):     # pandas Series
        _flatten(value.to_numpy(), prefix, out, depth + 1)
    elif hasattr(value, "detach"):                                      # torch tensors
        _store(value.detach().cpu().numpy(), prefix, out)
    else:
        out[prefix] = np.frombuffer(
            hashlib.sha256(type(value).__qualname__.encode()).digest(), np.uint8).copy()


def _store(arr: np.ndarray, prefix: str, out: dict[str, np.ndarray]) -> None:
    """Small arrays whole; large ones by shape, sums and an even subsample (keeps the files
    small while any change of values still shows)."""
    if arr.size <= _WHOLE:
        out[prefix] = arr
        return
    flat = arr.ravel()
    step = -(-flat.size // _WHOLE)
    out[prefix + ":shape"] = np.asarray(arr.shape)
    out[prefix + ":sample"] = flat[::step]
    if arr.dtype.kind in "biuf":
        x = flat.astype(np.float64)
        finite = np.isfinite(x)
        out[prefix + ":sums"] = np.array([x[finite].sum(), np.abs(x[finite]).sum(),
                                          (x[finite] ** 2).sum(), finite.sum()])


def _calls() -> dict[str, list[tuple[str, Callable[..., Any], dict[str, Any]]]]:
    grouped: dict[str, list[tuple[str, Callable[..., Any], dict[str, Any]]]] = {}
    seen: set[str] = set()
    for module, fname, func, base in [*sweep.BASE_CALLS, *_extra_calls()]:
        key = f"{module}.{fname}"
        sig = f"{key}|{_signature(base)}"
        if sig in seen:
            continue
        seen.add(sig)
        entries = grouped.setdefault(key, [])
        entries.append((f"case{len(entries)}", func, base))
    return grouped


def _signature(base: dict[str, Any]) -> str:
    h = hashlib.sha256()
    for k in sorted(base):
        v = base[k]
        h.update(k.encode())
        if isinstance(v, np.ndarray):
            h.update(str(v.dtype).encode() + str(v.shape).encode() + v.tobytes())
        else:
            h.update(repr(v).encode())
    return h.hexdigest()


CALLS = _calls()
_UPDATE = {s.strip() for s in os.environ.get("VEIL_UPDATE_GOLDEN", "").split(",") if s.strip()}


def _outputs(entries: list[tuple[str, Callable[..., Any], dict[str, Any]]]) -> dict[str, Any]:
    out: dict[str, np.ndarray] = {}
    for case, func, base in entries:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                result = func(**base)
            except Exception as exc:  # a documented refusal is an output too
                result = f"raises {type(exc).__name__}"
        _flatten(result, case, out)
    return out


@pytest.mark.parametrize("key", sorted(CALLS))
def test_golden(key: str, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = GOLDEN_DIR / f"{key}.npz"
    monkeypatch.chdir(tmp_path)          # calls that write relative paths write there
    got = _outputs(CALLS[key])
    if "all" in _UPDATE or key in _UPDATE:
        GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **got)
        pytest.skip(f"golden output of {key} rewritten")
    if not path.exists():
        pytest.fail(f"no golden output for {key}: record it with VEIL_UPDATE_GOLDEN={key}")
    with np.load(path) as ref:
        want = {k: ref[k] for k in ref.files}
    assert sorted(got) == sorted(want), f"{key}: result structure changed"
    if key in _UNPINNED_CALLS:
        return
    for name, ref_arr in want.items():
        if any(u in f"{key} {name}" for u in _UNPINNED_FIELDS):
            continue
        arr = got[name]
        assert arr.shape == ref_arr.shape, f"{key} {name}: shape {arr.shape} != {ref_arr.shape}"
        if ref_arr.dtype.kind in "fc" or arr.dtype.kind in "fc":
            np.testing.assert_allclose(arr, ref_arr, rtol=RTOL, atol=ATOL, equal_nan=True,
                                       err_msg=f"{key} {name}")
        else:
            np.testing.assert_array_equal(arr, ref_arr, err_msg=f"{key} {name}")
