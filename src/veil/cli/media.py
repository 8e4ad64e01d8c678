"""``veil simulate medium`` and ``veil restore --medium`` (SPEC §5).

Registered after :mod:`veil.cli.weather`, whose ``veil simulate`` group and ``veil restore``
command this module extends (through ``weather.simulate_group`` and
``weather.add_restore_handler``). Heavy imports happen inside the commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._errors import VeilError
from ._common import apply_to_colour, check_output, output_path, read_input, write_output

MEDIUM_EXAMPLES = """\b
Examples:
  veil simulate medium street.png fog.png --medium fog --visibility 300 --depth depth.npy
  veil simulate medium moto.png moto_fog.png --medium fog --visibility 10 \\
       --depth moto_depth.png --depth-scale 0.001 --camera 995,995,311,255
  veil simulate medium reef.png reef_ii.png --medium underwater --jerlov II --depth 3
  veil simulate medium window.png misty.png --medium misty_glass --density 1.5
  veil restore fog.png clear.png --medium fog --visibility 10 --depth depth.npy
  veil restore haze.png clear.png --medium haze          # no depth: dark channel prior
  veil restore haze.png clear.png --dark-channel         # He et al. only
"""


def _floats(text: str | None, name: str, n: int | None = None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise VeilError(f"{name} {text!r}: expected comma-separated numbers") from None
    if n is not None and len(vals) != n:
        raise VeilError(f"{name} {text!r}: expected {n} comma-separated numbers")
    return vals


def read_depth(spec: str | None, scale: float = 1.0, *, zero_is_missing: bool = True) -> Any:
    """A depth argument: a number (metres), a ``.npy`` array, or an image file.

    Image files are read raw (no scaling to [0, 1]) and multiplied by ``scale`` metres per
    unit; a value of 0 in an image means "no measurement" (infinitely far) unless
    ``zero_is_missing`` is false. ``.npy`` arrays are taken in metres × ``scale`` as they are
    (inf / NaN = sky).
    """
    import numpy as np

    if spec is None:
        return None
    if not (isinstance(scale, (int, float)) and 0 < scale < float("inf")):
        raise VeilError(f"--depth-scale must be a positive number of metres per unit, "
                        f"got {scale!r}")
    try:
        return float(spec) * scale
    except ValueError:
        pass
    path = Path(spec)
    if not path.is_file():
        raise VeilError(f"--depth {spec}: no such file (give metres, a .npy or an image)")
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise VeilError(f"--depth {spec}: cannot read the array ({exc})") from None
        return np.asarray(arr, dtype=np.float64) * scale
    import imageio.v3 as iio

    try:
        raw = np.asarray(iio.imread(path))
    except Exception as exc:  # imageio raises many types for unreadable files
        raise VeilError(f"--depth {spec}: cannot read the image ({exc})") from None
    if raw.ndim == 3:
        raw = raw[..., 0]
    depth = raw.astype(np.float64) * scale
    if zero_is_missing:
        depth[raw == 0] = np.inf
    return depth


def _medium_from_options(name: str, o: dict[str, Any]) -> Any:
    from .. import media

    overrides: dict[str, Any] = {}
    for key in ("visibility", "wavelength_exponent", "jerlov", "depth_of_view", "density",
                "blur", "epsilon", "scene_depth"):
        if o.get(key) is not None:
            overrides[key] = o[key]
    if o.get("flat_port"):
        overrides["flat_port"] = True
    for key in ("ambient", "illumination"):
        vals = _floats(o.get(key), f"--{key}")
        if vals is not None:
            overrides[key] = vals[0] if len(vals) == 1 else vals
    med = media.preset(name, **overrides)
    if o.get("pixel_angle") is not None:
        med = med.replace(pixel_angle=o["pixel_angle"])
    return med


def _medium_options(fn: Any) -> Any:
    opts = [
        click.option("--medium", "medium_name", default=None, metavar="NAME",
                     help="Preset of veil.media.PRESETS: fog, haze, mist, rain, clear, "
                          "dense_fog, underwater, underwater_<Jerlov type>, misty_glass, lens."),
        click.option("--visibility", type=float, default=None,
                     help="Meteorological range in metres (atmosphere presets)."),
        click.option("--wavelength-exponent", type=float, default=None,
                     help="Angstrom exponent γ of β ∝ λ^-γ (atmosphere)."),
        click.option("--epsilon", type=float, default=None,
                     help="Contrast threshold of the visibility (default 0.02)."),
        click.option("--jerlov", default=None, help="Jerlov water type (underwater presets)."),
        click.option("--depth-of-view", type=float, default=None,
                     help="Distance in metres used when no --depth is given (water)."),
        click.option("--scene-depth", type=float, default=None,
                     help="Depth of the scene below the water surface, metres."),
        click.option("--flat-port", is_flag=True, help="Flat-port magnification (water)."),
        click.option("--density", type=float, default=None,
                     help="Optical thickness of the misty glass."),
        click.option("--blur", type=float, default=None, help="Spread of the lens (T)."),
        click.option("--ambient", default=None, metavar="R,G,B",
                     help="Horizon radiance of the medium alone, in [0, 1] (one value or "
                          "R,G,B)."),
        click.option("--illumination", default=None, metavar="R,G,B",
                     help="Light reaching the scene relative to clear air, in (0, 2] (one "
                          "value or R,G,B); the medium's own light is lit alike: the veil and "
                          "sky show ambient × illumination."),
        click.option("--depth", default=None, metavar="DEPTH",
                     help="Depth in metres: a number, a .npy array or an image file."),
        click.option("--depth-scale", type=float, default=1.0, show_default=True,
                     help="Metres per unit of --depth (e.g. 0.001 for a PNG in mm)."),
        click.option("--camera", default=None, metavar="FX,FY,CX,CY",
                     help="Intrinsics (pixels) for the distance along the ray."),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


@click.command("medium", epilog=MEDIUM_EXAMPLES)
@click.argument("src", metavar="IN", type=click.Path(dir_okay=False))
@click.argument("dst", metavar="OUT", type=click.Path(dir_okay=False))
@_medium_options
@click.option("--layers", type=click.IntRange(min=1), default=8, show_default=True,
              help="Depth layers of the glow.")
@click.option("--pixel-angle", type=float, default=None, help="Radians per pixel.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
def medium_cmd(src: str, dst: str, medium_name: str | None, layers: int,
               overwrite: bool, **options: Any) -> None:
    """Render a participating medium (fog, haze, water, misty glass, lens) with depth."""
    from .. import simulate as sim

    out = output_path(dst)
    check_output(out, overwrite)
    med = _medium_from_options(medium_name or "fog", options)
    depth = read_depth(options.get("depth"), options["depth_scale"])
    camera = _floats(options.get("camera"), "--camera", 4)
    image = read_input(src)
    res = apply_to_colour(image, lambda a: sim.medium(a, med, depth, layers=layers,
                                                      camera=camera))
    write_output(out, res, overwrite)


def _restore_handler(image: Any, options: dict[str, Any]) -> Any:
    """``veil restore`` with ``--medium`` (veil.restore.medium) or ``--dark-channel``."""
    from .. import restore as rst

    if options.get("dark_channel"):
        return apply_to_colour(image, lambda a: rst.dark_channel(a))
    name = options.get("medium_name")
    if name is None:
        if options.get("depth") is not None:
            raise VeilError("--depth needs --medium (its extinction turns depth into "
                            "transmission)")
        return None
    med = _medium_from_options(name, options)
    depth = read_depth(options.get("depth"), options["depth_scale"])
    camera = _floats(options.get("camera"), "--camera", 4)
    kappa: Any = options.get("multiple_scattering") or "auto"
    if kappa != "auto":
        try:
            kappa = float(kappa)
        except ValueError:
            raise VeilError(f"--multiple-scattering must be 'auto' or a number in [0, 2], "
                            f"got {kappa!r}") from None
    return apply_to_colour(image, lambda a: rst.medium(a, med, depth, camera=camera,
                                                       multiple_scattering=kappa).image)


def register(group: click.Group) -> None:
    """Extend ``veil simulate`` and ``veil restore`` (added to ``group`` by ``cli.weather``)."""
    del group  # the commands hang off weather's simulate group and restore command
    from . import weather

    weather.simulate_group.add_command(medium_cmd)
    names = {p.name for p in weather.restore.params}
    # click's decorators store their parameters last-first
    extra = [p for p in reversed(_medium_options(lambda **_: None).__click_params__)
             if p.name not in names]
    extra.append(click.Option(
        ["--multiple-scattering"], default="auto", show_default=True, metavar="auto|K",
        help="With --medium: weight of the multiple-scattering terms (the glow and the veil "
             "surfaces withhold); auto fits it to IN when --depth is given, 1 is veil's "
             "model, 0 single scattering (Koschmieder)."))
    extra.append(click.Option(["--dark-channel"], is_flag=True,
                              help="Dehaze with the dark channel prior (He et al.)."))
    weather.restore.params.extend(extra)
    weather.restore.epilog = (weather.restore.epilog or "") + "\n" + MEDIUM_EXAMPLES
    weather.restore.help = ((weather.restore.help or "") + "\n\nWith --medium: restore "
                            "through a participating medium (veil.restore.medium: ambient, "
                            "transmission from --depth or the dark channel prior, glow "
                            "inverse); --dark-channel: He, Sun & Tang's dehazing.")
    weather.add_restore_handler(_restore_handler)
