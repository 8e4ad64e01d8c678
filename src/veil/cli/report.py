"""``veil report``: the HTML report of veil's models on your images."""

from __future__ import annotations

import sys
import warnings

import click

EXAMPLES = """\b
Examples:
  veil report --out out/report                 # bundled images (motorcycle with depth)
  veil report photos/ street.jpg --out rep --quick
  veil report photos/ --out rep --overwrite    # replace an earlier report

\b
Open DIR/index.html in any browser (offline, no server). Inputs that cannot be read
are reported one per line; the exit status is non-zero only if none could be read.
"""


def run_report(images: tuple[str, ...] | None, out: str, *, quick: bool, overwrite: bool,
               progress: bool | None = None) -> int:
    """Build the report, print its problems one line each and where it is; return 0."""
    from ..report import ReportWarning, build_report

    if progress is None:
        progress = sys.stderr.isatty()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ReportWarning)
        res = build_report(list(images) if images else None, out, quick=quick,
                           progress=progress, overwrite=overwrite)
    for w in caught:
        if issubclass(w.category, ReportWarning):
            click.echo(f"veil report: warning: {w.message}", err=True)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    n_ok = sum(s.status == "ok" for s in res.sections)
    click.echo(f"report: {res.index}  ({len(res.images)} image(s), {n_ok}/"
               f"{len(res.sections)} sections, {len(res.failed)} input problem(s), "
               f"{res.timings['total']:.1f} s)")
    click.echo(f"open it in a browser: {res.index.resolve().as_uri()}")
    return 0


@click.command(epilog=EXAMPLES)
@click.argument("images", nargs=-1, type=click.Path())
@click.option("--out", "out", default="out/report", show_default=True,
              type=click.Path(file_okay=False),
              help="Folder for index.html, its figures and data.")
@click.option("--quick", is_flag=True, help="Small sizes: a preview in seconds.")
@click.option("--overwrite", is_flag=True, help="Replace an existing report in --out.")
def report(images: tuple[str, ...], out: str, quick: bool, overwrite: bool) -> None:
    """Write an HTML report (figures, tables, data) of veil's models on IMAGES.

    IMAGES are image files or folders of them; without any, the bundled images are used.
    """
    run_report(images or None, out, quick=quick, overwrite=overwrite)


def register(group: click.Group) -> None:
    group.add_command(report)
