"""One editing session: STAGE, the edit layer over it and the output composed from the layer.

Every edit goes into the edit layer through usd/arrow_keys.py, the code behind `motiongraph
arrow`, so it is checked by the stage contract and written whole; then the output is
recomposed incrementally, as `compose --watch` does. The recompose runs in a worker process
of its own, which keeps its playback cache from one run to the next, so that this process
never shares a USD layer with a running compose; while it runs, the view keeps the previous
result. USD work in this process (edits, reading the output) holds one lock: the viewer's
callbacks come from several threads.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motiongraph.core.errors import MotionGraphError
from motiongraph.edit.history import LayerHistory
from motiongraph.usd import arrow_keys
from motiongraph.usd.dependencies import reload_layers, watched_files
from motiongraph.usd.path_edits import add_path
from motiongraph.usd.view_data import (
    ArrowView,
    OutputView,
    free_prim_path,
    read_guides,
    read_output_view,
    read_stage_info,
    to_parent_space,
)


def _compose_worker(connection) -> None:
    """The worker process: recompose each (layer, output, frames, seed, command) it is sent.
    For an edit it first sends ("first", the edit's first answer: compose_stage's
    first_answer), then always ("done", the summary line or the error line prefixed with
    'error: ', the names of the instances an edit replayed or None after a fresh compose).
    It keeps its playback cache between runs, and ends on None, on a closed pipe or on
    SIGINT (a compose it interrupts cleans up after itself, as compose does on Ctrl-C)."""
    from motiongraph.compose.cache import PlaybackCache
    from motiongraph.compose.compose_stage import compose_stage

    def interrupt_once(signum, frame) -> None:  # a second SIGINT must not cut the clean-up
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt_once)
    cache = PlaybackCache()
    try:
        while (job := connection.recv()) is not None:
            layer, output, frames, seed, command = job
            try:
                reload_layers(watched_files(layer))  # the editor wrote them since the last run
                result = compose_stage(
                    layer,
                    output,
                    frames=frames,
                    seed=seed,
                    command=command,
                    cache=cache,
                    first_answer=lambda answer: connection.send(("first", answer)),
                )
                fresh = result.redone.startswith("composed afresh")
                replayed = None if fresh else set(result.replayed)
                connection.send(("done", result.summary(output), replayed))
            except MotionGraphError as error:
                connection.send(("done", f"error: {error}", None))
            except Exception as error:  # not the user's: say so, and keep editing
                message = f"error: unexpected {type(error).__name__}: {error}"
                connection.send(("done", message, None))
    except (KeyboardInterrupt, EOFError, OSError):
        return


@dataclass(frozen=True)
class Guides:
    arrows: tuple[ArrowView, ...]
    routes: tuple[np.ndarray, ...]


class EditSession:
    def __init__(
        self,
        stage: str | os.PathLike,
        layer: str | os.PathLike,
        output: str | os.PathLike,
        frames: int | None = None,
        seed: int | None = None,
    ) -> None:
        self.stage, self.layer, self.output = map(os.fspath, (stage, layer, output))
        self._frames, self._seed = frames, seed
        self._usd = threading.RLock()
        with self._usd:
            arrow_keys.ensure_edit_layer(self.stage, self.layer)
            self.info = read_stage_info(self.layer)
        self.history = LayerHistory(self.layer)
        self.view: OutputView | None = None
        self.guides = self._read_guides()
        self.status = "composing ..."
        self.busy = False
        self._wanted = threading.Event()
        self._stopped = threading.Event()
        context = multiprocessing.get_context("spawn")
        self._connection, theirs = context.Pipe()
        self._worker = context.Process(target=_compose_worker, args=(theirs,), daemon=True)
        self._thread = threading.Thread(target=self._recompose_loop, daemon=True)

    # ------------------------------------------------------------------------ recompose

    def start(self) -> None:
        """Compose once (an earlier result at OUT is reused where it still holds), then
        after every edit."""
        self._worker.start()
        self._wanted.set()
        self._thread.start()

    def close(self) -> None:
        """Stop recomposing: a compose under way is interrupted as Ctrl-C interrupts one,
        leaving OUT as it was."""
        self._stopped.set()
        self._wanted.set()
        if self._worker.is_alive():
            os.kill(self._worker.pid, signal.SIGINT)
            self._worker.join(10.0)
            if self._worker.is_alive():
                self._worker.terminate()

    def wait_idle(self, timeout: float) -> bool:
        """For tests and scripts: True once no recompose is asked for or running."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if not self._wanted.is_set() and not self.busy:
                return True
            time.sleep(0.05)
        return False

    def _recompose_loop(self) -> None:
        while True:
            self._wanted.wait()
            if self._stopped.is_set():
                return
            self.busy = True
            self._wanted.clear()  # an edit from here on asks for another run
            began = time.perf_counter()
            try:
                self._connection.send(
                    (
                        self.layer,
                        self.output,
                        self._frames,
                        self._seed,
                        f"motiongraph edit {self.stage}",
                    )
                )
                while (reply := self._connection.recv())[0] == "first":
                    self._show_first_answer(reply[1], began)
                _, summary, replayed = reply
            except (EOFError, OSError):  # the worker ended: stopped, or it died
                if self._stopped.is_set():
                    return
                self.status = "error: the compose process ended; restart motiongraph edit"
                self.busy = False
                return
            seconds = time.perf_counter() - began
            if not summary.startswith("error:"):
                with self._usd:
                    reload_layers(watched_files(self.output))
                    self.view = read_output_view(
                        self.output,
                        None if replayed is None else self.view,
                        frozenset(replayed or ()),
                    )
                    self.guides = self._read_guides()
            self.status = f"{time.strftime('%H:%M:%S')} {summary} ({seconds:.1f} s)"
            self.busy = False

    def _show_first_answer(self, answer: dict, began: float) -> None:
        """The replayed instances' new walks without seam correction, in the view until the
        full result replaces them."""
        view = self.view
        if view is None or not answer:
            return
        instances = []
        for mesh in view.instances:
            if mesh.name in answer:
                first, rough = answer[mesh.name]
                points = mesh.points.copy()
                points[first : first + len(rough)] = rough
                mesh = dataclasses.replace(mesh, points=points)
            instances.append(mesh)
        self.view = dataclasses.replace(view, instances=tuple(instances))
        self.status = (
            f"first answer after {time.perf_counter() - began:.1f} s: {len(answer)} instances' "
            "new walks without seam correction; the full result follows"
        )

    # ------------------------------------------------------------------------ edits

    def times(self) -> np.ndarray:
        if self.view is not None:
            return self.view.start + np.arange(self.view.frames, dtype=np.float64)
        return np.arange(self.info.start, self.info.end + 1.0)

    def _read_guides(self) -> Guides:
        reload_layers([os.path.abspath(self.layer)])
        return Guides(*read_guides(self.layer, self.times()))

    def _edit(self, change: Callable[[], str]) -> str:
        """Run one checked edit of the layer, record it for undo, and recompose. An error
        is the status line and changes nothing."""
        with self._usd:
            reload_layers([os.path.abspath(self.layer)])
            before = self.history.state()
            try:
                what = change()
            except MotionGraphError as error:
                self.status = f"error: {error}"
                return self.status
            self.history.done(before, what)
            self.guides = self._read_guides()
        self.status = what
        self._wanted.set()
        return what

    def new_arrow(self, point, force, time: float, radius: float) -> str:
        """A new force arrow at world `point`, its position and force keyed at `time`."""
        path = self._free_arrow_path()
        return self._edit(
            lambda: arrow_keys.add_arrow(
                self.stage,
                path,
                self.layer,
                time=time,
                position=_vector(to_parent_space(self.layer, path, np.asarray(point), time)),
                force=_vector(force),
                radius=float(radius),
            )
        )

    def key_force(self, path: str, force, time: float) -> str:
        return self._edit(
            lambda: arrow_keys.set_arrow(
                self.stage, path, self.layer, time=time, force=_vector(force)
            )
        )

    def key_position(self, path: str, point, time: float) -> str:
        return self._edit(
            lambda: arrow_keys.set_arrow(
                self.stage,
                path,
                self.layer,
                time=time,
                position=_vector(to_parent_space(self.layer, path, np.asarray(point), time)),
            )
        )

    def set_radius(self, path: str, radius: float) -> str:
        return self._edit(
            lambda: arrow_keys.set_arrow(self.stage, path, self.layer, radius=float(radius))
        )

    def delete_key(self, path: str, time: float) -> str:
        return self._edit(lambda: arrow_keys.remove_arrow(self.stage, path, self.layer, time))

    def delete_arrow(self, path: str) -> str:
        return self._edit(lambda: arrow_keys.remove_arrow(self.stage, path, self.layer))

    def new_path(self, points, template: str, time: float) -> str:
        """A new path along the world polyline `points`, walked by one `template`."""
        path = free_prim_path(self.layer, f"{self.info.path_parent}/Pen")
        return self._edit(
            lambda: add_path(
                self.stage,
                path,
                self.layer,
                [_vector(to_parent_space(self.layer, path, np.asarray(p), time)) for p in points],
                template,
            )
        )

    def undo(self) -> str:
        return self._step(self.history.undo, self.history.can_undo, "undid", "undo")

    def redo(self) -> str:
        return self._step(self.history.redo, self.history.can_redo, "redid", "redo")

    def _step(self, step: Callable[[], str], possible: bool, done: str, name: str) -> str:
        with self._usd:
            if not possible:
                self.status = f"nothing to {name}"
            else:
                self.status = f"{done}: {step()}"
                self.guides = self._read_guides()
                self._wanted.set()
        return self.status

    def _free_arrow_path(self) -> str:
        return free_prim_path(self.layer, f"{self.info.arrow_parent}/Pen")


def _vector(value) -> tuple[float, float, float]:
    # Rounded to a micro-unit: a value read off the screen has no finer meaning, and
    # -3.6e-15 where 0 was meant reads badly in the layer.
    return tuple(round(float(v), 6) + 0.0 for v in np.asarray(value, dtype=np.float64).reshape(3))
