"""`motiongraph arrow add|set|remove`: force arrows edited from a shell."""

from __future__ import annotations

import click

from motiongraph.cli.options import written


@click.group("arrow")
def arrow_group() -> None:
    """Add, key and remove force arrows from a shell. Edits go into LAYER, a layer over
    STAGE that is made when missing; compose LAYER afterwards. STAGE itself is written only
    with --in-place."""


def _arrow_command(name: str, time_help: str, values: bool):
    """An arrow subcommand: STAGE PRIM_PATH -o LAYER [--in-place] [--time T], and for add
    and set, the values to write."""
    options = [
        click.argument("stage", type=click.Path(dir_okay=False)),
        click.argument("prim_path"),
        written(
            "layer",
            "The layer the edits go into: made over STAGE when missing, else it must "
            "sublayer STAGE.",
        ),
        click.option("--in-place", is_flag=True, help="Edit STAGE itself (give -o STAGE)."),
        click.option("--time", type=float, metavar="T", help=time_help),
    ]
    if values:
        vector = {"type": (float, float, float), "metavar": "X Y Z"}
        options += [
            click.option(
                "--position",
                **vector,
                help="The arrow's xformOp:translate, in its parent's space.",
            ),
            click.option(
                "--force",
                **vector,
                help="The flow at the arrow, in world space; its length (the strength) is "
                "at most 1.",
            ),
            click.option(
                "--radius",
                type=float,
                metavar="R",
                help="0: the arrow reaches everywhere; > 0: its weight falls to zero at this "
                "distance. Never keyed: --time does not apply to it.",
            ),
        ]

    def decorate(function):
        for option in reversed(options):
            function = option(function)
        return arrow_group.command(name)(function)

    return decorate


@_arrow_command(
    "add",
    "Key --position and --force at time code T. Without it, they are constant values.",
    values=True,
)
def arrow_add_command(stage: str, prim_path: str, layer: str, in_place: bool, **values) -> None:
    """Define a new MotionGraphForceArrow at PRIM_PATH. Missing parents become Scopes; a
    value not given gets its fallback (position and force (0, 0, 0), radius 0)."""
    from motiongraph.usd.arrow_keys import add_arrow

    click.echo(f"wrote {layer}: {add_arrow(stage, prim_path, layer, in_place=in_place, **values)}")


@_arrow_command(
    "set",
    "Key --position and --force at time code T, keeping their other keys (a constant value "
    "is kept as a key at the stage's start). Without it, they become constant values "
    "(replacing any keys).",
    values=True,
)
def arrow_set_command(stage: str, prim_path: str, layer: str, in_place: bool, **values) -> None:
    """Set the given values of the MotionGraphForceArrow at PRIM_PATH. --position needs an
    arrow whose xformOpOrder is [] or [xformOp:translate]."""
    from motiongraph.usd.arrow_keys import set_arrow

    click.echo(f"wrote {layer}: {set_arrow(stage, prim_path, layer, in_place=in_place, **values)}")


@_arrow_command(
    "remove",
    "Remove the keys at time code T from the arrow's force and position (erasing an "
    "attribute's only key leaves its value, constant). Without it, deactivate the arrow.",
    values=False,
)
def arrow_remove_command(stage: str, prim_path: str, layer: str, in_place: bool, time) -> None:
    """Remove a key of the MotionGraphForceArrow at PRIM_PATH, or the whole arrow (it is
    deactivated in LAYER, so that it no longer counts)."""
    from motiongraph.usd.arrow_keys import remove_arrow

    click.echo(f"wrote {layer}: {remove_arrow(stage, prim_path, layer, time, in_place=in_place)}")
