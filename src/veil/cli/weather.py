"""``veil simulate weather|glow``, ``veil estimate``, ``veil restore`` (SPEC §4 applications).

Heavy imports (NumPy, SciPy, veil.apsf) happen inside the commands so ``veil --help`` stays
fast. Outputs keep the input's dtype when OUT has the input's format, and are converted when
its suffix asks for another (``in.png`` → ``out.jpg``); nothing is replaced without
``--overwrite``; files are written atomically (:func:`veil.io.write_image`).

Extending ``veil restore`` (for the media developer, from ``cli/media.py``'s ``register``)::

    from . import weather
    weather.restore.params.extend([click.Option(["--medium"]), click.Option(["--depth"])])
    weather.add_restore_handler(my_handler)

``my_handler(image, options)`` receives the input array and the dict of all options; it
returns the restored array, or ``None`` to let the default deconvolution (which needs --T
and --q) run. Handlers run in the order added. ``simulate_group`` is the ``veil simulate``
click group: ``weather.simulate_group.add_command(...)`` adds ``veil simulate medium``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import click

from .._errors import VeilError
from ._common import (
    apply_to_colour,
    check_output,
    emit_table,
    fit_progress,
    output_path,
    read_input,
    write_output,
)

SIM_EXAMPLES = """\b
Examples:
  veil simulate weather clear.png fog.png --T 2 --q 0.875
  veil simulate weather clear.tif haze.tif --T 1 --q 0.75 --pixel-angle 0.004
  veil simulate glow night.png glow.png --T 2 --q 0.9 --threshold 0.95 --gain 3
  veil simulate glow night.png glow.png --T 2 --q 0.9 --light 120,340 --light 80,20,5.0
"""

EST_EXAMPLES = """\b
Examples:
  veil estimate morning.png evening.png
  veil estimate a.tif b.tif --method mellin --format csv
"""

RESTORE_EXAMPLES = """\b
Examples:
  veil restore fog.png clear.png --T 2 --q 0.875
  veil restore fog.png clear.png --T 2 --q 0.875 --method richardson_lucy --iterations 30
"""

#: Functions ``(image, options) -> array | None`` tried by ``veil restore`` before the
#: default deconvolution (see the module docstring).
RESTORE_HANDLERS: list[Callable[[Any, dict[str, Any]], Any]] = []


def add_restore_handler(fn: Callable[[Any, dict[str, Any]], Any]) -> None:
    """Register an extra way of restoring (e.g. ``--medium``) for ``veil restore``."""
    RESTORE_HANDLERS.append(fn)


def _kernel_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    opts = [
        click.option("--T", "T", type=float, required=True, help="Optical thickness (> 0)."),
        click.option("--q", "q", type=float, required=True,
                     help="Forward-scattering parameter in (0, 1)."),
        click.option("--model", default="calibrated", show_default=True,
                     type=click.Choice(["calibrated", "ggd", "thesis", "nn"]),
                     help="APSF kernel model (veil.apsf.kernel)."),
        click.option("--pixel-angle", type=float, default=None,
                     help="Radians per pixel (default: veil.apsf.DEFAULT_PIXEL_ANGLE)."),
        click.option("--pixel-scale", type=float, default=None,
                     help="Pixels per model unit (replaces --pixel-angle)."),
        click.option("--form", default="radial", show_default=True,
                     type=click.Choice(["radial", "separable"])),
        click.option("--overwrite", is_flag=True, help="Replace OUT if it exists."),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


@click.group("simulate", epilog=SIM_EXAMPLES)
def simulate_group() -> None:
    """Render weather (multiple-scattering spread) or night glow on an image."""


simulate = simulate_group


@simulate_group.command("weather", epilog=SIM_EXAMPLES)
@click.argument("src", metavar="IN", type=click.Path(dir_okay=False))
@click.argument("dst", metavar="OUT", type=click.Path(dir_okay=False))
@_kernel_options
def weather_cmd(src: str, dst: str, T: float, q: float, model: str, pixel_angle: float | None,
                pixel_scale: float | None, form: str, overwrite: bool) -> None:
    """Convolve IN with the APSF of (T, q) (direct part + glow) and write OUT."""
    from .. import simulate as sim

    out = output_path(dst)
    check_output(out, overwrite)
    image = read_input(src)
    res = apply_to_colour(image, lambda a: sim.weather(
        a, T, q, model=model, pixel_angle=pixel_angle, pixel_scale=pixel_scale, form=form))
    write_output(out, res, overwrite)


def _parse_light(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise VeilError(f"--light {text!r}: expected ROW,COL or ROW,COL,INTENSITY") from None
    if len(vals) not in (2, 3):
        raise VeilError(f"--light {text!r}: expected ROW,COL or ROW,COL,INTENSITY")
    return vals


@simulate_group.command("glow", epilog=SIM_EXAMPLES)
@click.argument("src", metavar="IN", type=click.Path(dir_okay=False))
@click.argument("dst", metavar="OUT", type=click.Path(dir_okay=False))
@_kernel_options
@click.option("--threshold", type=float, default=0.95, show_default=True,
              help="Lights: pixels at least this fraction of the brightest luminance.")
@click.option("--gain", type=float, default=1.0, show_default=True,
              help="Multiplier of the lights' intensity (saturated sources are brighter).")
@click.option("--light", "lights", multiple=True, metavar="ROW,COL[,I]",
              help="A light position (and intensity); repeatable. Replaces --threshold.")
def glow_cmd(src: str, dst: str, T: float, q: float, model: str, pixel_angle: float | None,
             pixel_scale: float | None, form: str, overwrite: bool, threshold: float,
             gain: float, lights: tuple[str, ...]) -> None:
    """Spread the light of IN's light sources into a glow (night, no ambient light)."""
    import numpy as np

    from .. import simulate as sim

    out = output_path(dst)
    check_output(out, overwrite)
    options: dict[str, Any] = {"threshold": threshold, "gain": gain, "model": model,
               "pixel_angle": pixel_angle, "pixel_scale": pixel_scale, "form": form}
    parsed = [_parse_light(t) for t in lights]
    groups = [np.array(g) for g in ([p for p in parsed if len(p) == 2],
                                    [p for p in parsed if len(p) == 3]) if g]
    image = read_input(src)
    if len(groups) < 2:
        pts = groups[0] if groups else None
        res = apply_to_colour(image, lambda a: sim.glow(a, T, q, lights=pts, **options))
    else:
        res = apply_to_colour(image, lambda a: _glow_mixed(a, T, q, groups, options))
    write_output(out, res, overwrite)


def _glow_mixed(image: Any, T: float, q: float, groups: list[Any],
                options: dict[str, Any]) -> Any:
    """Glow of lights given partly as ROW,COL and partly as ROW,COL,I.

    The glow is linear in the lights: on the float image, ``glow(ROW,COL lights) +
    glow(ROW,COL,I lights) − image`` is the glow of all of them (each call replaces its own
    light pixels by their spread and leaves the rest of the image as it is).
    """
    from .. import simulate as sim
    from .._validate import as_float_image, restore_dtype

    unit = as_float_image(image)
    parts = [sim.glow(unit, T, q, lights=pts, **options) for pts in groups]
    return restore_dtype(parts[0] + parts[1] - unit, image)


def _finite_or_none(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


@click.command("estimate", epilog=EST_EXAMPLES)
@click.argument("a", metavar="A", type=click.Path(dir_okay=False))
@click.argument("b", metavar="B", type=click.Path(dir_okay=False))
@click.option("--model", default="calibrated", show_default=True,
              type=click.Choice(["calibrated", "ggd", "thesis", "nn"]))
@click.option("--method", default="fourier", show_default=True,
              type=click.Choice(["fourier", "mellin"]))
@click.option("--pixel-angle", type=float, default=None, help="Radians per pixel.")
@click.option("--pixel-scale", type=float, default=None, help="Pixels per model unit.")
@click.option("--format", "fmt", default="json", show_default=True,
              type=click.Choice(["json", "csv"]))
def estimate_cmd(a: str, b: str, model: str, method: str, pixel_angle: float | None,
                 pixel_scale: float | None, fmt: str) -> None:
    """Estimate (T, q) of both A and B, two registered images of one scene (SPEC §4.2).

    Prints T1, q1, T2, q2, their standard errors, the residual and whether the pair
    determines them (JSON: non-finite numbers as null).
    """
    from .. import estimate

    ga, gb = read_input(a), read_input(b)
    # The fit has no known number of steps: a bar that counts kernel evaluations, on a
    # terminal only (stderr), so scripted runs stay quiet.
    with fit_progress("estimating (kernel evaluations)") as step:
        res = estimate.from_pair(ga[..., :3] if ga.ndim == 3 else ga,
                                 gb[..., :3] if gb.ndim == 3 else gb, model=model,
                                 method=method, pixel_angle=pixel_angle,
                                 pixel_scale=pixel_scale, progress=step)
    row = {"a": a, "b": b, **res.as_dict()}
    if fmt == "json":
        row = {k: _finite_or_none(v) for k, v in row.items()}
    emit_table([row], fmt)


@click.command("restore", epilog=RESTORE_EXAMPLES)
@click.argument("src", metavar="IN", type=click.Path(dir_okay=False))
@click.argument("dst", metavar="OUT", type=click.Path(dir_okay=False))
@click.option("--T", "T", type=float, default=None, help="Optical thickness (> 0).")
@click.option("--q", "q", type=float, default=None, help="Forward-scattering parameter.")
@click.option("--model", default="calibrated", show_default=True,
              type=click.Choice(["calibrated", "ggd", "thesis", "nn"]))
@click.option("--pixel-angle", type=float, default=None, help="Radians per pixel.")
@click.option("--pixel-scale", type=float, default=None, help="Pixels per model unit.")
@click.option("--form", default="radial", show_default=True,
              type=click.Choice(["radial", "separable"]))
@click.option("--method", default="wiener", show_default=True,
              type=click.Choice(["wiener", "richardson_lucy", "tikhonov"]))
@click.option("--balance", type=float, default=None,
              help="Regularization weight (default: automatic from the noise).")
@click.option("--iterations", type=click.IntRange(min=1), default=50, show_default=True,
              help="Richardson-Lucy iterations at most (it stops early at the noise level).")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
def restore(src: str, dst: str, **options: Any) -> None:
    """Restore IN by deconvolving the APSF of (T, q) and write OUT."""
    from .. import restore as rst

    out = output_path(dst)
    check_output(out, options["overwrite"])
    image = read_input(src)
    for handler in RESTORE_HANDLERS:
        res = handler(image, options)
        if res is not None:
            write_output(out, res, options["overwrite"])
            return
    if options["T"] is None or options["q"] is None:
        raise VeilError("veil restore needs --T and --q (the weather of IN); "
                        "`veil estimate` finds them from two images")
    res = apply_to_colour(image, lambda a: rst.unweather(
        a, options["T"], options["q"], model=options["model"],
        pixel_angle=options["pixel_angle"], pixel_scale=options["pixel_scale"],
        form=options["form"], method=options["method"], balance=options["balance"],
        iterations=options["iterations"]))
    write_output(out, res, options["overwrite"])


def register(group: click.Group) -> None:
    group.add_command(simulate_group)
    group.add_command(estimate_cmd)
    group.add_command(restore)
