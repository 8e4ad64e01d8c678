"""``veil demo``: the main job on embedded data.

Stage 1 (issue #2): the four thesis descriptors (k, P, B, Z) of scikit-image's ``camera``
image and of contrasted, blurred, translated and rotated copies, with their deviations.
Later stages grow this command into the full report.
"""

from __future__ import annotations

import click

EXAMPLES = """\b
Examples:
  veil demo
  veil demo --size 256
"""


@click.command(epilog=EXAMPLES)
@click.option("--size", default=128, show_default=True, type=click.IntRange(16, 1024),
              help="Side of the test image (pixels) before embedding in a zero canvas.")
def demo(size: int) -> None:
    """Run the main job on data embedded in scikit-image and print the results."""
    from .._demo_table import descriptor_table, format_table

    click.echo("veil demo — invariant descriptors (thesis ch. 1) on scikit-image 'camera', "
               f"{size}x{size} in a {2 * size}x{2 * size} zero canvas")
    click.echo("first column: value on the original; others: (relative deviation), or "
               "(circular distance in rad) for arg Z\n")
    click.echo(format_table(descriptor_table(size=size)))
    click.echo("\nk is not translation invariant (taken about the image origin); k, P, B are "
               "only approximately blur invariant; of the four, only Z is rotation invariant "
               "(see docs/invariants.md).")


def register(group: click.Group) -> None:
    group.add_command(demo)
