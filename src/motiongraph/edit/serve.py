"""Library call behind `motiongraph edit`: serve the editor until Ctrl-C."""

from __future__ import annotations

import contextlib
import io
import os
import threading
import webbrowser
from collections.abc import Callable

from motiongraph.core.errors import ParameterError
from motiongraph.edit.session import EditSession


def default_files(stage: str) -> tuple[str, str]:
    """The edit layer and the output beside STAGE's name, in the current folder:
    NAME.edits.usda and NAME.edited.usda."""
    name = os.path.splitext(os.path.basename(stage))[0]
    return f"{name}.edits.usda", f"{name}.edited.usda"


def serve(
    stage: str,
    output: str | None = None,
    layer: str | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    open_browser: bool = True,
    frames: int | None = None,
    seed: int | None = None,
    say: Callable[[str], None] = print,
    stopped: threading.Event | None = None,
) -> None:
    """Serve the editor of `stage` until `stopped` is set or Ctrl-C (KeyboardInterrupt,
    which is the caller's to catch once everything is shut down)."""
    try:
        import viser
    except ImportError:
        raise ParameterError(
            "motiongraph edit needs viser, which is not installed: pip install 'motiongraph[edit]'"
        ) from None
    from motiongraph.edit.viewport import Viewport

    default_layer, default_output = default_files(stage)
    layer, output = layer or default_layer, output or default_output
    session = EditSession(stage, layer, output, frames=frames, seed=seed)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner of its own
        server = viser.ViserServer(host=host, port=port, verbose=False)
    stopped = stopped or threading.Event()
    try:
        if server.get_port() != port:  # viser moves on to a free port: say so instead
            raise ParameterError(f"--port {port}: is in use; give a free port")
        viewport = Viewport(session, server)
        session.start()
        url = f"http://{host}:{server.get_port()}/"
        say(f"editing {stage} at {url}: edits go to {layer}, the output to {output}; Ctrl-C stops")
        if open_browser:
            webbrowser.open(url)
        viewport.run_clock(stopped)
    finally:
        session.close()
        server.stop()
