"""Every documented example runs: ``--help`` epilogs, README.md and docs/*.md code blocks.

The runner extracts the examples and executes them in a temporary folder on tiny generated
inputs:

- shell blocks (``sh``, ``console``, and every ``--help`` epilog) are parsed into ``veil``
  invocations (prompts, ``\\`` continuations, comments, ``> file`` redirections and globs
  handled as a shell would) and run in-process; every file an example reads is generated
  from its name (images, depth maps, feature tables, list files, per-image CSVs), the
  files it writes are checked to appear;
- Python blocks are executed with the names they use but do not define bound to small
  inputs (:data:`PY_NAMES`); ``>>>`` blocks of README.md are doctests already collected by
  pytest (``--doctest-glob``), docs' ones run here through :mod:`doctest`.

Images are small, so commands that take ``--pixel-angle`` get a coarse one (0.05 rad) when the
example gives none, ``veil report`` gets ``--quick`` and ``veil demo`` ``--no-report``
(their full report takes minutes; ``make demo`` runs it), ``veil batch`` runs with
``--scheduler serial`` (a local Dask cluster takes ~25 s to start): the example's syntax
and meaning are what is checked, at a size that runs in seconds. Examples that cannot run
here (a cluster address, ``make`` targets that build the environment, ``veil report``
unless ``VEIL_SLOW_EXAMPLES=1``) are skipped with the reason printed (``pytest -rs``).
"""

from __future__ import annotations

import contextlib
import doctest
import glob
import io
import os
import re
import shlex
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```", re.S | re.M)
PATH_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp", ".npy", ".csv",
                 ".txt", ".zarr", ".json", ".parquet")
COARSE = "0.05"
SIDE = 48

#: Examples known to fail: (document or ``veil CMD --help``, a line of the example) → the
#: failure. Each is a strict xfail, so a fix shows up. Empty now: the batch --out sequence
#: and augment.md's ``vt.from_media`` batch example were fixed.
KNOWN_BROKEN: dict[tuple[str, str], str] = {}


def known_broken(example: Example) -> str | None:
    source = example.where.rsplit(":", 1)[0] if ".md:" in example.where else example.where
    for (where, snippet), reason in KNOWN_BROKEN.items():
        if where == source and snippet in example.text:
            return reason
    return None

#: Commands too slow for the suite (``veil report --quick``: 60-110 s a call on 2 shared
#: cores); run with ``VEIL_SLOW_EXAMPLES=1``.
SLOW_COMMANDS = ("report",)


@dataclass(frozen=True)
class Example:
    """One runnable example: where it comes from, its kind and its text."""

    where: str
    kind: str          # "shell", "python" or "doctest"
    text: str


def markdown_examples() -> list[Example]:
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for number, match in enumerate(FENCE.finditer(text), start=1):
            lang, body = match.group(1).lower(), match.group(2)
            line = text[:match.start()].count("\n") + 1
            where = f"{doc.relative_to(ROOT)}:{line}"
            if body.lstrip().startswith(">>>"):
                kind = "doctest"
            elif lang in ("python", "py"):
                kind = "python"
            elif lang in ("sh", "bash", "console", "shell") or (
                    not lang and re.search(r"^\s*(\$ )?veil ", body, re.M)):
                kind = "shell"
            else:
                continue          # diagrams, output listings
            del number
            out.append(Example(where, kind, body))
    return out


def help_examples() -> list[Example]:
    import click

    from veil.cli import cli

    out = []

    def walk(command: click.Command, path: list[str]) -> None:
        epilog = command.epilog or ""
        if "Examples:" in epilog:
            lines = []
            for raw in epilog.split("Examples:", 1)[1].splitlines():
                if raw.strip() in ("\b", "") and lines and not lines[-1].endswith("\\"):
                    break
                if raw.strip().startswith("veil ") or (lines and lines[-1].endswith("\\")):
                    lines.append(raw.strip())
            out.append(Example(" ".join(["veil", *path, "--help"]), "shell", "\n".join(lines)))
        if isinstance(command, click.Group):
            for name, sub in sorted(command.commands.items()):
                walk(sub, [*path, name])

    walk(cli, [])
    return out


ALL = help_examples() + markdown_examples()


# --------------------------------------------------------------------------------------------
# generated inputs
# --------------------------------------------------------------------------------------------

def _seed(name: str) -> int:
    return zlib.crc32(name.encode())


def _scene(side: int = SIDE) -> np.ndarray:
    """A smooth RGB test scene with edges (the same for every file)."""
    yy, xx = np.mgrid[0:side, 0:side] / side
    scene = np.stack([0.5 + 0.4 * np.sin(6 * xx), 0.5 + 0.4 * np.cos(5 * yy), xx * yy], -1)
    scene[side // 4:side // 2, side // 4:side // 2] = 0.9
    return scene


def make_image(path: Path, side: int = SIDE) -> None:
    """An input image for ``path``: a blurred version of one scene (pairs are registered)."""
    from scipy import ndimage

    from veil import io as vio

    path.parent.mkdir(parents=True, exist_ok=True)
    name = path.name.lower()
    scene = _scene(side)
    if "night" in name:
        scene = np.full_like(scene, 0.05)
        scene[10, 12] = scene[30, 34] = 1.0
    elif "depth" in name:
        depth_mm = np.linspace(2000, 50000, side * side).reshape(side, side).astype(np.uint16)
        vio.write_image(path, depth_mm if path.suffix != ".npy" else depth_mm / 1000.0)
        return
    sigma = 0.5 + (_seed(name) % 5) * 0.4
    blurred = ndimage.gaussian_filter(scene, (sigma, sigma, 0))
    image = (np.clip(blurred, 0, 1) * 255).astype(np.uint8)
    if path.suffix.lower() == ".npy":
        np.save(path, image / 255.0)
    else:
        vio.write_image(path, image)


def make_folder(path: Path) -> None:
    for name in ("a.png", "b.png", "c.png", "d.png", "e.png", "f.png", "sub/g.png"):
        make_image(path / name)


def make_input(token: str, option: str | None, cwd: Path, batch_inputs: list[str],
               side: int = SIDE) -> None:
    """Create the file or folder an example reads, from its name and option."""
    path = cwd / token
    if any(ch in token for ch in "*?["):
        base = token.split("*")[0].split("?")[0].split("[")[0]
        suffix = Path(token).suffix or ".png"
        for name in ("a", "sub/b") if "**" in token else ("a", "b"):
            make_image(cwd / base / f"{name}{suffix}")
        return
    if path.exists():
        return
    suffix = path.suffix.lower()
    if token.endswith("/") or (suffix == "" and option in ("--db", None)):
        make_folder(path)
    elif suffix == ".txt":
        images = [cwd / "listed" / n for n in ("a.png", "b.png")]
        for image in images:
            make_image(image)
        path.write_text("".join(f"{p}\n" for p in images))
    elif suffix == ".csv" and option == "--params":
        rows = []
        for src in batch_inputs:
            folder = cwd / src
            if folder.is_dir():
                rows += [str(p.relative_to(folder)) for p in sorted(folder.rglob("*.png"))]
        path.write_text("path,visibility\n" + "".join(f"{r},40\n" for r in rows))
    elif suffix == ".csv":
        from veil.cli import main

        make_folder(cwd / "_db")
        assert main(["describe", str(cwd / "_db"), "--format", "csv", "-q",
                     "--output", str(path)]) == 0
    elif suffix == ".zarr":
        zarr = pytest.importorskip("zarr", reason="a .zarr input needs zarr (veil[batch])")
        zarr.save(str(path), _scene()[..., 0])
    else:
        make_image(path, side)


# --------------------------------------------------------------------------------------------
# shell examples
# --------------------------------------------------------------------------------------------

@dataclass
class Command:
    argv: list[str]
    line: str
    stdout_to: str | None = None
    skip: str | None = None


def shell_commands(text: str) -> list[Command]:
    """Split a shell block into commands: prompts, continuations, comments, redirections."""
    joined, pending = [], ""
    for raw in text.splitlines():
        line = pending + raw.strip()
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        pending = ""
        joined.append(line)
    out = []
    for line in joined:
        line = re.sub(r"^[\w.-]*\$\s+", "", line)       # "$ ", "worker$ "
        if not line or line.startswith("#"):
            continue
        tokens = shlex.split(line, comments=True)
        if not tokens:
            continue
        stdout_to = None
        if ">" in tokens:
            at = tokens.index(">")
            stdout_to, tokens = tokens[at + 1], tokens[:at]
        words = [t for t in tokens if not re.match(r"^[A-Z_]+=", t)]   # VAR=value prefixes
        program = Path(words[0]).name if words else ""
        cmd = Command(tokens[1:], line, stdout_to)
        if program == "make":
            cmd.skip = f"`{line}`: a make target (builds the environment, runs the suite)"
        elif program == "dask" or any("tcp://" in t for t in tokens):
            cmd.skip = f"`{line}`: needs a Dask cluster (scheduler address)"
        elif program != "veil" or len(words) != len(tokens):
            cmd.skip = f"`{line}`: not a veil command"
        out.append(cmd)
    return out


OUTPUT_OPTIONS = ("--out", "-o", "--output")
#: Subcommands whose second positional argument is an output file.
WRITES_SECOND = (("simulate",), ("restore",))


def _looks_like_path(token: str) -> bool:
    return (not token.startswith("-") and ("/" in token or any(c in token for c in "*?[")
            or Path(token).suffix.lower() in PATH_SUFFIXES))


def image_side(commands: list[Command]) -> int:
    """Images large enough for the positions the examples name (``--light ROW,COL``)."""
    coords = [float(v) for cmd in commands for at, t in enumerate(cmd.argv[:-1])
              if t == "--light" for v in cmd.argv[at + 1].split(",")[:2]]
    return max([SIDE, *[int(c) + 8 for c in coords]])


def prepare(cmd: Command, cwd: Path, side: int = SIDE) -> tuple[list[str], list[Path]]:
    """Generate the inputs of ``cmd``; return the argv to run and the outputs it writes."""
    import click

    from veil.cli import _invoked_command

    argv = list(cmd.argv)
    command = _invoked_command(argv)
    takes_value = {opt for p in command.params if isinstance(p, click.Option)
                   and not p.is_flag for opt in p.opts}
    positional, outputs, inputs = [], [], []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token in takes_value and i + 1 < len(argv):
            value = argv[i + 1]
            if token in OUTPUT_OPTIONS:
                outputs.append(value)
            elif _looks_like_path(value):
                inputs.append((value, token))
            i += 2
            continue
        if not token.startswith("-"):
            positional.append(token)
        i += 1
    words = [t for t in positional if not _looks_like_path(t)]
    paths = [t for t in positional if _looks_like_path(t)]
    if words and words[0] in ("simulate", "restore") and "batch" not in words and len(paths) > 1:
        outputs.append(paths[1])
        paths = paths[:1] + paths[2:]
    inputs += [(p, None) for p in paths]
    if cmd.stdout_to:
        outputs.append(cmd.stdout_to)
    batch_inputs = [p for p, opt in inputs if opt is None]
    for token, option in sorted(inputs, key=lambda item: item[1] == "--params"):
        make_input(token, option, cwd, batch_inputs, side)
    for out in outputs:                        # one-liners: a file from an earlier line goes
        target = cwd / out
        if target.is_file():
            target.unlink()
    expanded = []
    for token in argv:                          # unquoted globs are expanded, as by a shell
        if any(c in token for c in "*?[") and f"'{token}'" not in cmd.line \
                and f'"{token}"' not in cmd.line:
            expanded += sorted(glob.glob(token, root_dir=cwd)) or [token]
        else:
            expanded.append(token)
    names = {p.name for p in command.params}
    given = set(expanded)
    if "pixel_angle" in names and not given & {"--pixel-angle", "--pixel-scale"}:
        expanded += ["--pixel-angle", COARSE]
    if "no_report" in names and "--no-report" not in given:
        expanded.append("--no-report")          # veil demo: its report takes minutes
    elif "quick" in names and "--quick" not in given:
        expanded.append("--quick")
    if "batch" in expanded[:1]:
        if "pixel_angle=" not in " ".join(expanded) and expanded[1:2] != ["describe"]:
            expanded += ["--param", f"pixel_angle={COARSE}"]
        if "--scheduler" not in given:     # a local cluster takes ~25 s to start here
            expanded += ["--scheduler", "serial"]
    return expanded, [cwd / o for o in outputs]


def run_shell(example: Example, cwd: Path, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    from veil.cli import main

    monkeypatch.chdir(cwd)
    skipped = []
    commands = shell_commands(example.text)
    assert commands, f"{example.where}: no command found in\n{example.text}"
    side = image_side(commands)
    slow_ok = os.environ.get("VEIL_SLOW_EXAMPLES") == "1"
    for cmd in commands:
        if not cmd.skip and cmd.argv[:1] and cmd.argv[0] in SLOW_COMMANDS and not slow_ok:
            cmd.skip = f"`{cmd.line}`: slow (a minute or more); set VEIL_SLOW_EXAMPLES=1"
        if cmd.skip:
            skipped.append(cmd.skip)
            continue
        argv, outputs = prepare(cmd, cwd, side)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
        if cmd.stdout_to:
            (cwd / cmd.stdout_to).write_text(out.getvalue())
        assert code == 0, (f"{example.where}: `{cmd.line}` exited {code}\n"
                           f"ran: veil {' '.join(argv)}\n{err.getvalue().strip()}")
        for target in outputs:
            assert target.exists(), f"{example.where}: `{cmd.line}` did not write {target}"
    return skipped


# --------------------------------------------------------------------------------------------
# Python examples
# --------------------------------------------------------------------------------------------

def _torch_names() -> dict[str, Any]:
    torch = pytest.importorskip("torch", reason="the example needs torch (veil[torch])")
    gen = torch.Generator().manual_seed(0)
    images = torch.rand(2, 3, 32, 32, generator=gen)
    return {"images": images, "img": images[0], "target": {"boxes": torch.zeros(0, 4)},
            "m": torch.zeros(32, 32), "d": torch.full((32, 32), 20.0), "B": 2,
            "depth": torch.full((2, 32, 32), 20.0), "observed": images.clone()}


def _array_names() -> dict[str, Any]:
    rng = np.random.default_rng(0)
    image = (rng.random((520, 520, 3)) * 255).astype(np.uint8)
    return {"image": image, "mask": np.zeros((520, 520), np.uint8),
            "boxes": [(10, 10, 200, 200)], "labels": [1],
            "depth_m": np.linspace(5, 80, 520 * 520).reshape(520, 520),
            "my_local_filter": lambda block: block}


#: Names the Python examples use without defining them, and where their values come from.
PY_NAMES = {"images", "img", "target", "m", "d", "B", "depth", "observed", "image", "mask",
            "boxes", "labels", "depth_m", "my_local_filter", "veil"}


def _free_names(source: str) -> set[str]:
    import ast
    import builtins

    tree = ast.parse(source)
    bound = set(dir(builtins))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            bound |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            bound.add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.arg)):
            bound.add(node.name if isinstance(node, ast.FunctionDef) else node.arg)
    used = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx,
                                                                                 ast.Load)}
    return used - bound


def _path_literals(source: str) -> Iterator[tuple[str, bool]]:
    """String literals that name files: (literal, whether some call writes it)."""
    import ast

    tree = ast.parse(source)
    written = set()
    first = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            consts = [a.value for a in node.args if isinstance(a, ast.Constant)
                      and isinstance(a.value, str) and _looks_like_path(a.value)]
            if consts:             # veil's convention: the source first, then the output
                first.append(consts[0])
                written.update(consts[1:2])
    for literal in first:
        if _looks_like_path(literal):
            yield literal, literal in written


def _earlier_imports(example: Example) -> str:
    """The import lines of the Python blocks above ``example`` in its document.

    A doc's blocks read as one session: a later block may use what an earlier one imported.
    """
    doc = example.where.rsplit(":", 1)[0]
    lines = []
    for other in ALL:
        if other == example:
            break
        if other.kind == "python" and other.where.rsplit(":", 1)[0] == doc:
            lines += [ln for ln in other.text.splitlines()
                      if re.match(r"^(import|from) \w", ln)]
    return "\n".join(lines)


def run_python(example: Example, cwd: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import veil

    monkeypatch.chdir(cwd)
    prelude = _earlier_imports(example)
    example = Example(example.where, example.kind, prelude + "\n" + example.text)
    free = _free_names(example.text)
    unknown = free - PY_NAMES
    assert not unknown, (f"{example.where}: the example uses {sorted(unknown)} without "
                         "defining them; add them to PY_NAMES in tests/test_examples.py")
    namespace: dict[str, Any] = {"__name__": "__example__", "veil": veil}
    if free & {"images", "img", "target", "m", "d", "B", "depth", "observed"}:
        namespace.update(_torch_names())
    namespace.update({k: v for k, v in _array_names().items() if k in free})
    for literal, written in _path_literals(example.text):
        if not written:
            make_input(literal, None, cwd, [])
    for module in re.findall(r"^\s*import (\w+)|^\s*from (\w+)", example.text, re.M):
        name = module[0] or module[1]
        if name in ("albumentations", "torch", "kornia", "torchvision", "dask", "zarr"):
            pytest.importorskip(name, reason=f"the example needs {name}")
    exec(compile(example.text, example.where, "exec"), namespace)


def run_doctest(example: Example, cwd: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if example.where.startswith("README.md"):
        pytest.skip(f"{example.where}: README.md's doctests run through pytest's "
                    "--doctest-glob")
    monkeypatch.chdir(cwd)
    parser = doctest.DocTestParser()
    test = parser.get_doctest(example.text, {}, example.where, example.where, 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = io.StringIO()
    runner.run(test, out=report.write)
    assert runner.failures == 0, report.getvalue()


@pytest.mark.parametrize(
    "example",
    [pytest.param(e, id=e.where, marks=[pytest.mark.xfail(strict=True,
                                                           reason=known_broken(e) or "")]
                  if known_broken(e) else []) for e in ALL])
def test_example_runs(example: Example, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                      capsys: pytest.CaptureFixture[str]) -> None:
    if example.kind == "shell":
        skipped = run_shell(example, tmp_path, monkeypatch)
        if len(skipped) == len(shell_commands(example.text)):
            pytest.skip(f"{example.where}: " + "; ".join(skipped))
        if skipped:
            with capsys.disabled():
                for reason in skipped:
                    print(f"\n[skipped in {example.where}] {reason}")
    elif example.kind == "python":
        run_python(example, tmp_path, monkeypatch)
    else:
        run_doctest(example, tmp_path, monkeypatch)


def test_examples_found() -> None:
    """The extraction finds the documented examples (a silent zero would test nothing)."""
    assert sum(e.kind == "shell" for e in ALL) >= 10
    assert sum(e.where.endswith("--help") for e in ALL) >= 8
    assert any(e.kind == "python" for e in ALL)
