"""`motiongraph compose --watch`: recompose after every save of the stage or of anything it
uses, incrementally, until stopped.

The watch list is every layer and asset the stage depends on (UsdUtils finds sublayers,
references, payloads, clips and plain assets such as textures), taken again after each run
so that a newly referenced file is watched too. A change counts once it has settled: the
files look the same on two polls in a row, so an editor that saves in several writes
triggers one run. Before each run the changed layers are reloaded from disk, because USD
keeps layers it has open and would otherwise compose the old contents.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import click

from motiongraph.core.errors import MotionGraphError
from motiongraph.usd.dependencies import reload_layers, watched_files

POLL_SECONDS = 0.3


def _signature(files: list[str]) -> dict[str, tuple[int, int] | None]:
    result = {}
    for path in files:
        try:
            info = os.stat(path)
            result[path] = (info.st_mtime_ns, info.st_size)
        except OSError:
            result[path] = None
    return result


def watch(
    file: str,
    compose: Callable[[], str],
    report: Callable[[str], None],
    stop: Callable[[], bool] = lambda: False,
    poll: float = POLL_SECONDS,
) -> None:
    """Run compose() (which returns a one-line summary) after each settled change of the
    watched files, reporting one line per run; an error is reported and watching goes on.
    Returns when stop() is true; Ctrl-C (KeyboardInterrupt) is the caller's to catch."""
    files = watched_files(file)
    seen = _signature(files)
    pending: dict | None = None
    while not stop():
        time.sleep(poll)
        now = _signature(files)
        if now == seen:
            pending = None
            continue
        if now != pending:  # still being written: wait for it to settle
            pending = now
            continue
        changed = [os.path.basename(p) for p in files if now[p] != seen[p]]
        pending = None
        began = time.perf_counter()
        try:
            reload_layers(files)
            summary = compose()
        except MotionGraphError as error:
            summary = f"error: {error}"
        except Exception as error:  # not the user's: say so, and keep watching
            summary = f"error: unexpected {type(error).__name__}: {error}"
        report(
            f"{time.strftime('%H:%M:%S')} {', '.join(changed)} changed: {summary} "
            f"({time.perf_counter() - began:.1f} s)"
        )
        # What the run read is what it saw when it began: a save made while it ran is a
        # change still to come.
        files = sorted(set(files) | set(watched_files(file)))
        seen = {path: now.get(path, _signature([path])[path]) for path in files}


def watch_session(stage: str, run: Callable[..., str]) -> None:
    """`compose --watch`: run(), then run(False) (never fresh) after every settled change,
    one line each, until Ctrl-C. A broken stage is one error line, and watching goes on."""
    try:
        click.echo(run())
    except MotionGraphError as error:  # a broken stage: say so and wait for a fix
        click.echo(f"motiongraph: error: {error}", err=True)
    click.echo(
        f"watching {len(watched_files(stage))} files used by {stage}; Ctrl-C stops", err=True
    )
    try:
        watch(stage, lambda: run(False), click.echo)
    except KeyboardInterrupt:
        click.echo("stopped watching", err=True)
