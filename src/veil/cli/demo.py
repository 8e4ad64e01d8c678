"""``veil demo``: the main job on embedded data.

First, the four thesis descriptors (k, P, B, Z) of scikit-image's ``camera``
image and of contrasted, blurred, translated and rotated copies, with their deviations.
Then the HTML report (:func:`veil.report.build_report`) on the bundled
images — the motorcycle with its real depth, astronaut and coffee — into ``out/demo/``.
"""

from __future__ import annotations

import click

EXAMPLES = """\b
Examples:
  veil demo                      # table, then the report in out/demo/index.html
  veil demo --quick              # the same at small sizes, in seconds
  veil demo --out /tmp/veil-demo --size 256

\b
The demo replaces its own earlier report in --out (default out/demo).
"""


@click.command(epilog=EXAMPLES)
@click.option("--size", default=128, show_default=True, type=click.IntRange(16, 1024),
              help="Side of the descriptor-table image (pixels) before embedding in a zero "
                   "canvas.")
@click.option("--out", "out", default="out/demo", show_default=True,
              type=click.Path(file_okay=False), help="Folder of the HTML report.")
@click.option("--quick", is_flag=True, help="Small sizes for the report: a preview in "
                                            "seconds.")
@click.option("--no-report", is_flag=True, help="Print the descriptor table only.")
def demo(size: int, out: str, quick: bool, no_report: bool) -> None:
    """Run the main job on data embedded in scikit-image and print where the results are."""
    from .._demo_table import descriptor_table, format_table
    from .report import run_report

    click.echo("veil demo — invariant descriptors (thesis ch. 1) on scikit-image 'camera', "
               f"{size}x{size} in a {2 * size}x{2 * size} zero canvas")
    click.echo("first column: value on the original; others: (relative deviation), or "
               "(circular distance in rad) for arg Z\n")
    click.echo(format_table(descriptor_table(size=size)))
    click.echo("\nk is not translation invariant (taken about the image origin); k, P, B are "
               "only approximately blur invariant; of the four, only Z is rotation invariant "
               "(see docs/invariants.md).")
    if no_report:
        return
    click.echo("\nveil demo — the report: APSF against the Monte Carlo oracle, media on the "
               "bundled images (the motorcycle with its real depth), restorations beside the "
               "dark channel prior, two-image estimation, the invariance report"
               + (" (quick mode)" if quick else ""))
    run_report(None, out, quick=quick, overwrite=True)


def register(group: click.Group) -> None:
    group.add_command(demo)
