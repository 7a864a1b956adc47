"""Time `motiongraph edit` on a field of many flags (bench_compose's field): how long a frame
of playback takes to send, and how long an arrow drawn with the pen takes to show.

    python benchmarks/bench_editor.py [--flags 100] [--frames 480] [--edits 3] [--radius R]

It composes the field through an edit session, then prints
- the median time to send one frame of every flag's points to the page (viser, no browser
  connected: what the server spends), and the frame rate that allows;
- for each of --edits pen edits (a new arrow over the field's middle, then keys of its
  force), the time from the edit (the pen's mouse-up) to its first answer in the view (the
  new walks without seam correction) and to the full result, and their medians.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np
import viser
from bench_compose import make_field

from motiongraph.edit.session import EditSession
from motiongraph.edit.viewport import Viewport


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flags", type=int, default=100)
    parser.add_argument("--frames", type=int, default=480)
    parser.add_argument("--edits", type=int, default=3)
    parser.add_argument(
        "--radius",
        type=float,
        help="The new arrow's radius (0: it reaches everywhere). Default: the pen's.",
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        file = make_field(Path(folder), args.flags, args.frames)
        session = EditSession(file, Path(folder) / "edits.usda", Path(folder) / "out.usda")
        began = time.perf_counter()
        session.start()
        session.wait_idle(3600)
        print(f"first compose: {time.perf_counter() - began:.1f} s ({session.status})")
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(port=8765, verbose=False)  # or the next free one
        try:
            viewport = Viewport(session, server)
            viewport.refresh()
            seconds = []
            for frame in range(96):
                viewport.frame = frame
                start = time.perf_counter()
                viewport.refresh()
                seconds.append(time.perf_counter() - start)
            per_frame = float(np.median(seconds))
            print(
                f"playback: {len(session.view.instances)} flags, {1000 * per_frame:.1f} ms to "
                f"send a frame (median of 96): at most {1 / per_frame:.0f} frames a second"
            )
            lo, hi = session.info.ground
            centre = (lo + hi) / 2
            times, firsts = [], []
            for n in range(args.edits):
                shown = session.view
                start = time.perf_counter()
                if n == 0:
                    radius = viewport.new_radius if args.radius is None else args.radius
                    session.new_arrow(centre, [0.0, 0.0, 0.9], 240.0, radius)
                else:
                    session.key_force(
                        "/World/Arrows/Pen1", [0.9 * (-1) ** n, 0.0, 0.3], 120.0 + 60 * n
                    )
                first = None
                while (session.view is shown or session.busy) and "error" not in session.status:
                    if first is None and session.view is not shown:
                        first = time.perf_counter() - start
                    time.sleep(0.005)
                times.append(time.perf_counter() - start)
                firsts.append(times[-1] if first is None else first)
                print(
                    f"edit {n + 1}: the first answer shows after {firsts[-1]:.2f} s, the full "
                    f"result after {times[-1]:.2f} s ({session.status})"
                )
            print(
                f"edit to first answer: median {np.median(firsts):.2f} s; to full result: "
                f"median {np.median(times):.2f} s, of {len(times)} edits"
            )
        finally:
            server.stop()
            session.close()


if __name__ == "__main__":
    main()
