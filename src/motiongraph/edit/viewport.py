"""The editor's page, served by viser: the viewport, the timeline and the pen.

viser runs the web client (three.js) it ships in its wheel; this module only tells it what
to show. The instances play the composed output: a clock thread sets every instance mesh's
points for the current time code, and the force arrows and their rings to where they are
then. The pen works by dragging:

- on the ground: a new force arrow where the drag starts, keyed at the current time, its
  force the drag (pen.drawn_force);
- an arrow's tip or base: key its force or its position at the current time;
- the handle on an arrow's ring: set its radius (never keyed).

A click on an arrow selects it, for the panel's Delete key and Delete arrow buttons.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import viser

from motiongraph.edit import pen
from motiongraph.edit.session import EditSession
from motiongraph.usd.scene_geometry import arrow_segments

ARROW_COLOUR = (255, 200, 25)
SELECTED_COLOUR = (255, 90, 40)
ROUTE_COLOUR = (25, 215, 255)
LINE_PIXELS = 3.0


def _srgb(colour) -> tuple[int, int, int]:
    linear = np.clip(np.asarray(colour, dtype=np.float64), 0.0, 1.0)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    return tuple(int(round(255 * c)) for c in srgb)


class Viewport:
    def __init__(self, session: EditSession, server: viser.ViserServer) -> None:
        self.session = session
        self.server = server
        info = session.info
        self.up = pen.up_vector(info.up_axis)
        lo, hi = info.ground if info.ground is not None else (-np.ones(3), np.ones(3))
        diagonal = pen.horizontal_diagonal(lo, hi, self.up)
        self.unit = pen.ARROW_SHARE * diagonal
        self.new_radius = pen.RADIUS_SHARE * diagonal
        self.marker = 0.012 * diagonal  # the radius of a draggable handle
        self.frame = 0
        self.playing = True
        self.selected: str | None = None
        self._lock = threading.RLock()  # the scene handles, between the clock and callbacks
        self._instances: dict[str, viser.MeshHandle] = {}
        self._shown_view = None
        self._arrow_nodes: list = []
        self._shown_guides = None
        self._preview = None
        self._route: list[np.ndarray] | None = None  # the path being drawn
        self._route_node = None
        server.scene.set_up_direction("+z" if info.up_axis == "Z" else "+y")
        self._place_camera(lo, hi)
        self._build_panel()
        self._build_scenery()

    # ------------------------------------------------------------------------ layout

    def _place_camera(self, lo: np.ndarray, hi: np.ndarray) -> None:
        centre = (np.asarray(lo) + np.asarray(hi)) / 2
        size = pen.horizontal_diagonal(lo, hi, self.up)
        front = np.array([0.0, -1.0, 0.0]) if self.up[2] else np.array([0.0, 0.0, 1.0])
        position = centre + size * (0.55 * front + 0.4 * self.up)
        camera = self.server.initial_camera
        camera.position = tuple(position)
        camera.look_at = tuple(centre)
        camera.up = tuple(self.up)

    def _build_panel(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="medium", show_logo=False, show_share_button=False)
        self.status = gui.add_markdown(self.session.status)
        self.play = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        self.play.on_click(lambda _: self._toggle_play())
        self.slider = gui.add_slider("Time code", 0, 1, 1, 0)
        self.slider.on_update(lambda _: self._scrub(self.slider.value))
        self.show_guides = gui.add_checkbox("Show arrows and paths", True)
        self.show_guides.on_update(lambda _: self._refresh_guides(force=True))
        with gui.add_folder("Edit"):
            gui.add_markdown(
                "Drag on the ground: a new arrow, keyed now. Drag an arrow's tip or base: "
                "key its force or position now. Drag the handle on its ring: its radius. "
                "Click an arrow to select it."
            )
            self.selection = gui.add_markdown("No arrow selected.")
            undo = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP)
            undo.on_click(lambda _: self.session.undo())
            redo = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP)
            redo.on_click(lambda _: self.session.redo())
            delete_key = gui.add_button("Delete key at this time")
            delete_key.on_click(lambda _: self._on_selected(self.session.delete_key, True))
            delete_arrow = gui.add_button("Delete arrow")
            delete_arrow.on_click(lambda _: self._on_selected(self.session.delete_arrow, False))
        walkers = self.session.info.walkers
        if walkers:
            with gui.add_folder("Paths"):
                gui.add_markdown(
                    "Draw a path: click points on the ground, then Finish. One instance of "
                    "the template below walks it."
                )
                self.walker = gui.add_dropdown("Template", walkers, walkers[0])
                self.drawing = gui.add_button("Draw a path")
                self.drawing.on_click(lambda _: self._start_path())
                finish = gui.add_button("Finish path")
                finish.on_click(lambda _: self._finish_path())

    def _build_scenery(self) -> None:
        # The ground takes the pen's drags; the stage's other meshes come with the output.
        info = self.session.info
        if info.ground is None:
            return
        lo, hi = info.ground
        # A quad over the stage's box, half as large again, at the box's floor.
        a, b = (0, 1) if self.up[2] else (0, 2)
        centre, half = (lo + hi) / 2, 0.75 * (hi - lo)
        corners = np.tile(lo, (4, 1))
        for k, (sa, sb) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
            corners[k, a] = centre[a] + sa * half[a]
            corners[k, b] = centre[b] + sb * half[b]
        ground = self.server.scene.add_mesh_simple(
            "/pen_surface",
            corners.astype(np.float32),
            np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
            color=(120, 120, 120),
            opacity=0.001,  # seen by the pointer, not by the eye
            side="double",
        )
        ground.on_drag(self._on_ground_drag)
        ground.on_click(self._on_ground_click)
        self._surface_height = float(np.dot(lo, self.up))

    # ------------------------------------------------------------------------ clock

    def run_clock(self, stopped: threading.Event) -> None:
        """Play the output at its own rate until `stopped` is set."""
        tick = time.monotonic()
        while not stopped.is_set():
            view = self.session.view
            rate = view.time_codes_per_second if view is not None else 24.0
            tick += 1.0 / rate
            self.refresh()
            if self.playing and view is not None:
                self.frame = (self.frame + 1) % view.frames
            time.sleep(max(0.0, tick - time.monotonic()))
            tick = max(tick, time.monotonic() - 1.0)  # after a stall, do not race to catch up

    def refresh(self) -> None:
        """Show the current frame of the current view, and the guides at that time."""
        with self._lock:
            view = self.session.view
            if view is not self._shown_view:
                self._show_view(view)
            self._refresh_guides()
            status = _status(self.session)  # (the first compose's error too, with no view)
            if status != self.status.content:  # (a message to the page only on a change)
                self.status.content = status
            if view is None:
                return
            frame = min(self.frame, view.frames - 1)
            with self.server.atomic():
                for mesh in view.instances:
                    self._instances[mesh.name].vertices = mesh.points[frame]
                self._place_arrows(frame)
            if self.slider.value != frame + view.start:
                self.slider.value = frame + view.start

    def _show_view(self, view) -> None:
        scene = self.server.scene
        if view is None:
            return
        names = [mesh.name for mesh in view.instances]
        if list(self._instances) != names or self._shown_view is None:
            for handle in self._instances.values():
                handle.remove()
            self._instances = {
                mesh.name: scene.add_mesh_simple(
                    f"/instances/{mesh.name}",
                    mesh.points[0],
                    mesh.triangles.astype(np.uint32),
                    color=_srgb(mesh.colour),
                    side="double",
                )
                for mesh in view.instances
            }
            for n, mesh in enumerate(view.scenery):
                scene.add_mesh_simple(
                    f"/scenery/{n}",
                    mesh.points[0],
                    mesh.triangles.astype(np.uint32),
                    color=_srgb(mesh.colour),
                    side="double",
                    cast_shadow=False,
                )
        self.slider.min = view.start
        self.slider.max = view.start + view.frames - 1
        self._shown_view = view

    # ------------------------------------------------------------------------ guides

    def _refresh_guides(self, force: bool = False) -> None:
        with self._lock:
            guides = self.session.guides
            if guides is self._shown_guides and not force:
                return
            for node in self._arrow_nodes:
                node.remove()
            self._arrow_nodes = []
            self._shown_guides = guides
            keys = sorted({k for arrow in guides.arrows for k in arrow.keys})
            self.slider.marks = tuple(keys) if keys else None
            if not self.show_guides.value:
                return
            scene = self.server.scene
            for n, route in enumerate(guides.routes):
                self._arrow_nodes.append(
                    scene.add_line_segments(
                        f"/routes/{n}",
                        np.stack([route[:-1], route[1:]], axis=1).astype(np.float32),
                        ROUTE_COLOUR,
                        thickness=LINE_PIXELS,
                        thickness_units="screen",
                    )
                )
            for n, arrow in enumerate(guides.arrows):
                self._add_arrow_nodes(n, arrow)
            self._place_arrows(self.frame)

    def _add_arrow_nodes(self, n: int, arrow) -> None:
        scene = self.server.scene
        colour = SELECTED_COLOUR if arrow.path == self.selected else ARROW_COLOUR
        base = scene.add_icosphere(f"/arrows/{n}/base", self.marker, colour, subdivisions=2)
        tip = scene.add_icosphere(f"/arrows/{n}/tip", 0.7 * self.marker, colour, subdivisions=2)
        handle = scene.add_icosphere(
            f"/arrows/{n}/ring_handle", 0.7 * self.marker, colour, subdivisions=2
        )
        for node, part in ((base, "base"), (tip, "tip"), (handle, "ring")):
            node.on_drag(self._arrow_drag(arrow.path, part))
            node.on_click(self._select(arrow.path))
        self._arrow_nodes += [base, tip, handle]
        self._arrow_nodes.append(
            scene.add_line_segments(
                f"/arrows/{n}/shaft",
                np.zeros((3, 2, 3), np.float32),
                colour,
                thickness=LINE_PIXELS,
                thickness_units="screen",
            )
        )
        self._arrow_nodes.append(
            scene.add_line_segments(
                f"/arrows/{n}/ring",
                np.zeros((pen.RING_SEGMENTS, 2, 3), np.float32),
                colour,
                thickness=0.5 * LINE_PIXELS,
                thickness_units="screen",
            )
        )

    def _place_arrows(self, frame: int) -> None:
        if not self.show_guides.value or not self._arrow_nodes:
            return
        guides = self._shown_guides
        nodes = self._arrow_nodes[len(guides.routes) :]
        for n, arrow in enumerate(guides.arrows):
            base, tip, handle, shaft, ring = nodes[5 * n : 5 * n + 5]
            k = min(frame, len(arrow.positions) - 1)
            origin, force = arrow.positions[k], arrow.forces[k]
            base.position = tuple(origin)
            tip.position = tuple(origin + self.unit * force)
            segments = arrow_segments(origin[None], (self.unit * force)[None], self.up)
            if len(segments):
                shaft.points = segments.astype(np.float32)
            shaft.visible = bool(len(segments))
            ring.visible = handle.visible = arrow.radius > 0
            if arrow.radius > 0:
                ring.points = pen.ring_segments(origin, arrow.radius, self.up).astype(np.float32)
                handle.position = tuple(pen.ring_handle(origin, arrow.radius, self.up))

    # ------------------------------------------------------------------------ the pen

    def _time(self) -> float:
        view = self.session.view
        start = view.start if view is not None else self.session.info.start
        return float(start + self.frame)

    def _ground_point(self, event, height: float) -> np.ndarray | None:
        return pen.on_plane(
            np.asarray(event.client.camera.position),
            np.asarray(event.end_position),
            height,
            self.up,
        )

    def _on_ground_drag(self, event) -> None:
        base = np.asarray(event.start_position, dtype=np.float64)
        height = float(np.dot(base, self.up))
        tip = self._ground_point(event, height)
        if tip is None:
            return
        force = pen.drawn_force(base, tip, self.unit, self.up)
        if event.phase != "end":
            self._show_preview(base, force)
            return
        self._show_preview(base, None)
        if np.linalg.norm(force) > 0:
            self.session.new_arrow(base, force, self._time(), self.new_radius)

    def _show_preview(self, base: np.ndarray, force: np.ndarray | None) -> None:
        with self._lock:
            if self._preview is not None:
                self._preview.remove()
                self._preview = None
            segments = (
                arrow_segments(base[None], (self.unit * force)[None], self.up)
                if force is not None
                else []
            )
            if len(segments):
                self._preview = self.server.scene.add_line_segments(
                    "/pen/preview",
                    segments.astype(np.float32),
                    SELECTED_COLOUR,
                    thickness=LINE_PIXELS,
                    thickness_units="screen",
                )

    def _on_ground_click(self, event) -> None:
        if self._route is None:
            return
        origin = np.asarray(event.ray_origin)
        point = pen.on_plane(origin, origin + event.ray_direction, self._surface_height, self.up)
        if point is None:
            return
        with self._lock:
            self._route.append(point)
            if self._route_node is not None:
                self._route_node.remove()
                self._route_node = None
            if len(self._route) >= 2:
                route = np.array(self._route, dtype=np.float32)
                self._route_node = self.server.scene.add_line_segments(
                    "/pen/route",
                    np.stack([route[:-1], route[1:]], axis=1),
                    SELECTED_COLOUR,
                    thickness=LINE_PIXELS,
                    thickness_units="screen",
                )
        self.session.status = f"path: {len(self._route)} points; Finish path ends it"

    def _start_path(self) -> None:
        self._route = []
        self.session.status = "path: click points on the ground, then Finish path"

    def _finish_path(self) -> None:
        route, self._route = self._route, None
        with self._lock:
            if self._route_node is not None:
                self._route_node.remove()
                self._route_node = None
        if route is None or len(route) < 2:
            self.session.status = "a path needs at least 2 points: Draw a path, then click"
            return
        self.session.new_path(route, self.walker.value, self._time())

    def _arrow_drag(self, path: str, part: str):
        def on_drag(event) -> None:
            if event.phase != "end":
                return
            arrow = next((a for a in self._shown_guides.arrows if a.path == path), None)
            if arrow is None:
                return
            k = min(self.frame, len(arrow.positions) - 1)
            origin = arrow.positions[k]
            point = self._ground_point(event, float(np.dot(origin, self.up)))
            if point is None:
                return
            self.selected = path
            if part == "tip":
                self.session.key_force(
                    path, pen.drawn_force(origin, point, self.unit, self.up), self._time()
                )
            elif part == "base":
                self.session.key_position(path, point, self._time())
            else:
                offset = point - origin
                offset -= np.dot(offset, self.up) * self.up
                self.session.set_radius(path, float(np.linalg.norm(offset)))

        return on_drag

    def _select(self, path: str):
        def on_click(_event) -> None:
            self.selected = path
            self.selection.content = f"Selected: `{path}`"
            self._refresh_guides(force=True)

        return on_click

    def _on_selected(self, action, at_time: bool) -> None:
        if self.selected is None:
            self.session.status = "select an arrow first: click its base or tip"
            return
        if at_time:
            action(self.selected, self._time())
        else:
            action(self.selected)
            self.selected = None
            self.selection.content = "No arrow selected."

    # ------------------------------------------------------------------------ timeline

    def _toggle_play(self) -> None:
        self.playing = not self.playing
        self.play.label = "Pause" if self.playing else "Play"
        self.play.icon = viser.Icon.PLAYER_PAUSE if self.playing else viser.Icon.PLAYER_PLAY

    def _scrub(self, value: float) -> None:
        view = self.session.view
        if view is None:
            return
        frame = int(round(value - view.start))
        if frame != self.frame:
            self.frame = max(0, min(frame, view.frames - 1))


def _status(session: EditSession) -> str:
    working = "**recomposing ...** " if session.busy else ""
    return f"{working}{session.status}"
