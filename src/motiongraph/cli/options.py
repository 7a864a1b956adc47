"""What the commands share: progress on stderr and the options several commands take."""

from __future__ import annotations

import re
import sys

import click

COUNTED = re.compile(r"^(?P<label>.*?)\(?(?P<done>\d+)/(?P<total>\d+)\)?(?P<rest>.*)$")


def progress(quiet: bool, terminal_only: bool = False):
    """Progress on stderr: on a terminal, counted steps ("... 3/16 ...") redraw one bar line;
    elsewhere (logs, CI) every message is a line of its own, or none with terminal_only
    (for commands whose output is their report)."""
    terminal = sys.stderr.isatty()
    if quiet or (terminal_only and not terminal):
        return lambda message: None
    state = {"bar": False}

    def show(message: str) -> None:
        counted = COUNTED.match(message) if terminal else None
        if counted:
            done, total = int(counted["done"]), max(int(counted["total"]), 1)
            filled = round(24 * done / total)
            bar = "#" * filled + "-" * (24 - filled)
            line = f"{counted['label'].rstrip()} [{bar}] {done}/{total}{counted['rest']}"
            click.echo(f"\r\033[K{line}", err=True, nl=done >= total)
            state["bar"] = done < total
            return
        if state["bar"]:
            click.echo("", err=True)
            state["bar"] = False
        click.echo(message, err=True)

    return show


QUIET = click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
OVERWRITE = click.option(
    "--overwrite",
    is_flag=True,
    help="Replace OUTPUT even when it is an existing file this command did not write.",
)
NO_CACHE = click.option(
    "--no-cache",
    is_flag=True,
    help="Neither reuse nor keep analyses in the user's cache ($MOTIONGRAPH_CACHE_DIR, else "
    "$XDG_CACHE_HOME/motiongraph, else ~/.cache/motiongraph), which lets a stage reuse the "
    "analysis of a template another stage already used.",
)
SHOT_PRIM = click.option(
    "--prim",
    metavar="PRIM",
    help="For a shot that references the output: the prim the reference is on (e.g. "
    "/Shot/BG). Its time offset applies.",
)
AS_JSON = click.option("--json", "as_json", is_flag=True, help="Print one JSON document.")


def written(name: str, what: str):
    """The required -o option naming the file a command writes."""
    return click.option(
        "-o", f"--{name}", name, required=True, type=click.Path(dir_okay=False), help=what
    )
