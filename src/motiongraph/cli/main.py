"""The command line: one library call per command. Errors print one line and exit 1."""

from __future__ import annotations

import json
import shlex
import sys
import warnings

import click

from motiongraph import __version__
from motiongraph.cli import interrupts
from motiongraph.cli.arrows import arrow_group
from motiongraph.cli.options import (
    AS_JSON,
    NO_CACHE,
    OVERWRITE,
    QUIET,
    SHOT_PRIM,
    progress,
    written,
)
from motiongraph.core.errors import MotionGraphError, MotionGraphWarning


class _Commands(click.Group):
    """The command group. A Ctrl-C in a command ends as Abort, which _main reports in one
    line (click itself would print a blank line before it); so does an error it caused:
    an extension module whose import or call it interrupted raises one of its own."""

    def invoke(self, ctx: click.Context):
        try:
            interrupts.load_usd()
            return super().invoke(ctx)
        except BaseException as error:
            cause = error
            while cause is not None and not isinstance(cause, KeyboardInterrupt):
                cause = cause.__cause__ or cause.__context__
            if cause is None:
                raise
            raise click.exceptions.Abort from None


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="motiongraph")
def cli() -> None:
    """Background crowds for OpenUSD: analyse motion templates, then compose many
    duplicates that follow the forces and paths authored in the stage."""


@cli.command("analyze")
@click.argument("stage", type=click.Path(dir_okay=False))
@written("output", "The analysis layer to write (.usdc or .usda).")
@OVERWRITE
@NO_CACHE
@QUIET
def analyze_command(stage: str, output: str, overwrite: bool, no_cache: bool, quiet: bool) -> None:
    """Segment each template of STAGE into vertex groups and build one motion graph per
    group; write them as a layer over STAGE that usdview can open."""
    from motiongraph.compose.analyze_stage import analyze_stage

    result = analyze_stage(
        stage,
        output,
        command=_command_line("analyze", stage, output),
        progress=progress(quiet),
        overwrite=overwrite,
        use_cache=not no_cache,
    )
    groups = sum(layer.group_count for layer in result.layers.values())
    templates = f"{len(result.layers)} template{'s' if len(result.layers) != 1 else ''}"
    click.echo(
        f"wrote {output}: {templates}, {groups} vertex groups "
        f"({len(result.reused)} reused) in {result.seconds:.2f} s"
    )


@cli.command("inspect")
@click.argument("stage", type=click.Path(dir_okay=False))
@AS_JSON
def inspect_command(stage: str, as_json: bool) -> None:
    """Describe the templates (vertex groups, motion graphs), arrows, paths and scatters of
    STAGE, an input stage or an analysis layer."""
    from motiongraph.measure.inspect_stage import format_text, inspect_stage

    report = inspect_stage(stage)
    click.echo(json.dumps(report, indent=2) if as_json else format_text(report))


@cli.command("validate")
@click.argument("stage", type=click.Path(dir_okay=False))
@AS_JSON
def validate_command(stage: str, as_json: bool) -> None:
    """Check STAGE against the stage contract without analysing any motion: every problem
    that would stop `motiongraph compose`, one line each, and what OpenUSD's own validators
    find. Exit status 0 when the stage composes, 1 otherwise."""
    from motiongraph.compose.validate import format_text, validate_stage

    result = validate_stage(stage)
    click.echo(json.dumps(result.as_dict(), indent=2) if as_json else format_text(result))
    if not result.valid:
        raise click.exceptions.Exit(1)


@cli.command("compose")
@click.argument("stage", type=click.Path(dir_okay=False))
@written(
    "output",
    "The root layer to write: .usda is text (.usdc and .usd write binary crate); chunk "
    "layers go in OUTPUT.motiongraph/.",
)
# --frames and --seed are checked by compose_stage: a bad value is one line and exit 1.
@click.option(
    "--frames",
    type=int,
    help="Output length in frames, 2 to 100000. Default: the MotionGraphScene prim's "
    "motionGraph:frames (when 0 or there is no scene prim, the stage's endTimeCode - "
    "startTimeCode + 1).",
)
@click.option(
    "--seed",
    type=int,
    help="Synthesis seed, 0 to 2147483647. Default: the MotionGraphScene prim's "
    "motionGraph:seed (0 without a scene prim).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Worker processes: templates are planned and chunks written in parallel.",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    help="Plan, play back and write on the Dask cluster whose scheduler is at ADDRESS "
    "(tcp://HOST:8786). Its workers must see STAGE and OUTPUT's folder at the same paths. "
    "Needs pip install 'motiongraph[distributed]'.",
)
@click.option(
    "--fresh",
    is_flag=True,
    help="Compose everything anew, ignoring an earlier result at OUTPUT.",
)
@click.option(
    "--watch",
    is_flag=True,
    help="Keep running: recompose (incrementally) after every save of STAGE or of any "
    "layer or asset it uses, one line per run; Ctrl-C stops.",
)
@click.option(
    "--no-velocities",
    is_flag=True,
    help="Leave out the instances' velocities (authored by default at every frame, in points "
    "per second, for renderers' motion blur): smaller chunks.",
)
@OVERWRITE
@NO_CACHE
@QUIET
def compose_command(
    stage: str,
    output: str,
    frames,
    seed,
    workers: int,
    scheduler,
    fresh: bool,
    watch: bool,
    no_velocities: bool,
    overwrite: bool,
    no_cache: bool,
    quiet: bool,
) -> None:
    """Compose STAGE into a layered output stage in which every duplicate plays its own
    long motion that follows the force arrows and paths authored in STAGE.

    When OUTPUT holds an earlier result of STAGE, only what changed since is re-synthesized
    and rewritten: the frames an arrow edit touched, the instances of an edited template,
    the instances a scatter added."""
    from motiongraph.compose.cache import PlaybackCache
    from motiongraph.compose.compose_stage import compose_stage

    cache = PlaybackCache()  # a --watch recompose replays the poses it knows

    def run(fresh: bool = fresh) -> str:
        result = compose_stage(
            stage,
            output,
            frames=frames,
            seed=seed,
            workers=workers,
            fresh=fresh,
            command=_command_line(
                "compose",
                stage,
                output,
                *(["--no-velocities"] if no_velocities else []),
                frames=frames,
                seed=seed,
            ),
            progress=progress(quiet),
            cache=cache,
            overwrite=overwrite,
            scheduler=scheduler,
            analysis_cache=not no_cache,
            velocities=not no_velocities,
        )
        return result.summary(output)

    if not watch:
        click.echo(run())
        return
    from motiongraph.cli.watch import watch_session

    watch_session(stage, run)


@cli.command("evaluate")
@click.argument("output", type=click.Path(dir_okay=False))
@AS_JSON
@SHOT_PRIM
@QUIET
def evaluate_command(output: str, as_json: bool, prim, quiet: bool) -> None:
    """Measure OUTPUT, a stage made by `motiongraph compose`, per template and overall:
    pops, cracks, constraint error, transitions, coverage, neighbour overlap and
    self-repetition, beside a loop from a random offset and a one-group motion graph."""
    from motiongraph.measure.evaluate import evaluate, format_table, read_output

    shown = progress(quiet, terminal_only=True)
    report = evaluate(output if prim is None else read_output(output, prim), progress=shown)
    click.echo(json.dumps(report, indent=2) if as_json else format_table(report))


@cli.command("preview")
@click.argument("output", type=click.Path(dir_okay=False))
@written(
    "file",
    "The image to write: .png (one frame, or a contact sheet of several) or .gif "
    "(an animation of the frames).",
)
@click.option("--frame", type=int, help="The time code to render (default: the first).")
@click.option(
    "--frames",
    "frame_range",
    metavar="A:B[:STEP]",
    help="Time codes A to B (included) every STEP frames.",
)
@click.option("--camera", metavar="PRIM", help="A Camera prim to look through.")
@click.option(
    "--size", default="960x540", show_default=True, metavar="WxH", help="Pixels per frame."
)
@click.option("--no-guides", is_flag=True, help="Leave out the force arrows and routes.")
@click.option(
    "--no-scenery", is_flag=True, help="Leave out the stage's other meshes (ground, regions)."
)
@SHOT_PRIM
@QUIET
def preview_command(
    output: str,
    file: str,
    frame,
    frame_range,
    camera,
    size: str,
    no_guides: bool,
    no_scenery: bool,
    prim,
    quiet: bool,
) -> None:
    """Render OUTPUT, a stage made by `motiongraph compose`, to an image: its instances
    shaded in their display colours, with the force arrows and path routes on top."""
    from motiongraph.core.errors import ParameterError
    from motiongraph.viz.preview import parse_frames, parse_size, preview

    if frame is not None and frame_range is not None:
        raise ParameterError("give --frame or --frames, not both")
    frames = parse_frames(frame_range) if frame_range is not None else frame
    result = preview(
        output,
        file,
        frames,
        camera=camera,
        size=parse_size(size),
        guides=not no_guides,
        scenery=not no_scenery,
        progress=progress(quiet),
        prim=prim,
    )
    width, height = result["imageSize"]
    what = {
        "frame": "1 frame",
        "contactSheet": "a contact sheet of",
        "animation": "an animation of",
    }
    count = "" if result["kind"] == "frame" else f" {len(result['frames'])} frames"
    click.echo(
        f"wrote {file}: {what[result['kind']]}{count}, {width}x{height}, "
        f"{result['instances']} instances, {result['triangles']} triangles per frame, "
        f"{result['secondsPerFrame']:.2f} s per frame ({result['seconds']['total']:.2f} s)"
    )


@cli.command("report")
@click.argument("output", type=click.Path(dir_okay=False))
@written("file", "The HTML page to write (self-contained: images embedded).")
@QUIET
def report_command(output: str, file: str, quiet: bool) -> None:
    """Write one self-contained HTML page about OUTPUT, a stage made by `motiongraph
    compose`: vertex groups, cost matrices, source frames and constraints of a few
    instances, the evaluate table and preview frames."""
    from motiongraph.viz.report import report

    result = report(output, file, progress=progress(quiet, terminal_only=True))
    click.echo(
        f"wrote {file}: {result['templates']} templates, {result['groups']} vertex groups, "
        f"{result['images']} images, {result['bytes'] / 1e6:.1f} MB "
        f"({result['seconds']:.2f} s)"
    )


cli.add_command(arrow_group)


@cli.command("edit")
@click.argument("stage", type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="The output to compose into and show. Default: STAGE's name + .edited.usda, in the "
    "current folder.",
)
@click.option(
    "--layer",
    type=click.Path(dir_okay=False),
    help="The edit layer over STAGE that every edit goes into (made when missing; STAGE is "
    "never written). Default: STAGE's name + .edits.usda, in the current folder.",
)
@click.option(
    "--port",
    type=click.IntRange(1, 65535),
    default=8080,
    show_default=True,
    help="The port to serve the page on; one in use is refused.",
)
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="The address to serve on; 0.0.0.0 serves every machine that can reach this one.",
)
@click.option("--no-browser", is_flag=True, help="Print the page's address; open no browser.")
@click.option("--frames", type=int, help="As for compose.")
@click.option("--seed", type=int, help="As for compose.")
def edit_command(
    stage: str, output, layer, port: int, host: str, no_browser: bool, frames, seed
) -> None:
    """Edit STAGE in the browser: draw force arrows on keyframes with the pen and watch the
    field answer. Every edit goes into LAYER through the same checks as `motiongraph arrow`,
    and the output is recomposed incrementally after each. Ctrl-C stops."""
    from motiongraph.edit.serve import default_files, serve

    try:
        serve(
            stage,
            output=output,
            layer=layer,
            host=host,
            port=port,
            open_browser=not no_browser,
            frames=frames,
            seed=seed,
            say=click.echo,
        )
    except KeyboardInterrupt:
        click.echo(
            f"stopped editing; the edits are in {layer or default_files(stage)[0]}", err=True
        )


@cli.command("plugin-path")
def plugin_path_command() -> None:
    """Print the folder of the motionGraph schema plugin, for PXR_PLUGINPATH_NAME."""
    from motiongraph.usd.plugin import PLUGIN_DIR

    click.echo(str(PLUGIN_DIR))


def _command_line(name: str, stage: str, output: str, *flags: str, **options) -> str:
    """The command as an output records it: what decides the output and nothing else, so
    that -q, --fresh, --watch, --overwrite or --workers leave the same bytes."""
    given = [f"--{key}={value}" for key, value in options.items() if value is not None]
    return shlex.join(["motiongraph", name, stage, "-o", output, *given, *flags])


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status instead of raising. motiongraph's own
    warnings print as one line each on stderr; others as Python shows them."""
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, *args, **kwargs) -> None:
            if issubclass(category, MotionGraphWarning):
                click.echo(f"motiongraph: warning: {message}", err=True)
            else:
                shown(message, category, *args, **kwargs)

        warnings.simplefilter("always", MotionGraphWarning)  # every run of --watch says it
        warnings.showwarning = show
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    try:
        # Without standalone mode, click returns a command's Exit status instead of exiting.
        status = cli.main(args=argv, prog_name="motiongraph", standalone_mode=False)
    except MotionGraphError as error:
        click.echo(f"motiongraph: error: {error}", err=True)
        return 1
    except click.exceptions.Abort:
        after_echo = "\n" if sys.stderr.isatty() else ""  # a terminal echoed "^C"
        click.echo(f"{after_echo}motiongraph: aborted", err=True)
        return 130
    except click.ClickException as error:
        error.show()
        return error.exit_code
    return status if isinstance(status, int) else 0


def run() -> None:
    """Console-script entry point. The first Ctrl-C stops the command (one line, exit status
    130); later ones are ignored, so they cannot interrupt its clean-up or the exit."""
    interrupts.stop_at_first()
    status = main()
    interrupts.ignore()  # done: Python's finalization would restore death by SIGINT
    sys.exit(status)


if __name__ == "__main__":
    run()
