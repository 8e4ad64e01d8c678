"""``veil demo``: the main job on embedded data."""

from __future__ import annotations

import click


@click.command()
def demo() -> None:
    """Run the main job on data embedded in scikit-image and print where the results are."""
    click.echo("veil demo: nothing to show yet")


def register(group: click.Group) -> None:
    group.add_command(demo)
