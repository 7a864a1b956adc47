"""Simulate the cloth and plant templates of the sample stages with Blender.

    python3.11 -m venv /work/bpyenv && /work/bpyenv/bin/pip install bpy==5.0.1 numpy
    /work/bpyenv/bin/python scripts/simulate_templates.py [--only FlagA ...]

Run it with a Python that has Blender as a module (`bpy` from PyPI, Python 3.11), never the
project's own environment: bpy is no dependency of motiongraph or of its tests. Each clip is
built in a factory-empty Blender scene, baked by Blender's own solver under a keyframed Wind
force field, and exported with Blender's USD exporter (`bpy.ops.wm.usd_export`, animation on,
normals off) to sample_stages/<stage>/sim/<clip>.usdc, Blender's coordinates as they are
(Z up, metres, time codes 1..N). Beside each goes <clip>.wind.json: for every frame the wind
the solver saw (`direction`, the unit vector the air moves toward, in that Z-up space;
`strength` and `noise` in Blender Wind-field units; `yaw_deg`) and the solver settings.

- flag_field: FlagA, a banner in a swelling wind, and FlagB, a smaller flag in a veering wind,
  each wind moving between three held states. Cloth pinned along its pole column by a
  vertex group; 24 fps, 288 frames.
- meadow: GrassTuft, seven ribbon blades, and Flower, a stem with two leaves and a head, both
  Soft Body with a `goal` vertex group from 1 at the root to 0.3 at the tip, in the same gusts;
  30 fps, 300 frames.

Each solve starts PREROLL frames before frame 1, under frame 1's wind, so the clips start
mid-motion. `python scripts/make_sample_stages.py` (the project's environment) then turns
these files into the stages' templates.usdc.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "sample_stages"
PREROLL = 48  # frames solved before frame 1, under frame 1's wind
VERBOSE = False  # --verbose: let Blender print its bake progress and depsgraph notes

CLOTH = {  # bpy.types.ClothSettings
    "quality": 5,
    "mass": 0.05,  # kg per vertex
    "air_damping": 1.0,
    "tension_stiffness": 15.0,
    "compression_stiffness": 15.0,
    "shear_stiffness": 15.0,
    "bending_stiffness": 0.5,
}
SOFT_BODY = {  # bpy.types.SoftBodySettings
    "mass": 0.1,
    "use_goal": True,
    "goal_spring": 0.7,
    "goal_friction": 2.0,
    "goal_min": 0.0,
    "goal_max": 1.0,
    "use_edges": True,
    "pull": 0.9,
    "push": 0.9,
    "damping": 1.0,
    "bend": 2.0,
    "use_self_collision": False,
    # The blades are a few centimetres per segment: the default 10 steps per frame diverge.
    "step_min": 200,
    "step_max": 1000,
}


# ---------------------------------------------------------------------------- winds


@dataclass
class WindTrack:
    """Per-frame keys of the Wind field: heading (degrees about +Z, 0 blows toward +X),
    strength and noise, for frames 1..N (index 0 is frame 1)."""

    yaw_deg: np.ndarray
    strength: np.ndarray
    noise: np.ndarray


def held(frames: int, levels: list[float], ramp: float = 1 / 3) -> np.ndarray:
    """Per-frame values that hold each level for an equal share of the clip, easing into the
    next one (smoothstep) over the last `ramp` of each share."""
    x = np.arange(frames) / (frames - 1) * len(levels)
    index = np.minimum(np.floor(x).astype(int), len(levels) - 1)
    t = np.clip((x - index - (1 - ramp)) / ramp, 0, 1)
    t = t * t * (3 - 2 * t)
    values = np.asarray(levels, dtype=np.float64)
    return values[index] + (values[np.minimum(index + 1, len(levels) - 1)] - values[index]) * t


# Three wind states, each held twice, in an order that goes between them in both directions:
# within a state the cloth flaps in a steady wind and comes back near its poses, which gives
# the motion graph transitions, and the swells (or turns) between the states give it a range
# of features to follow the force arrows with.


def swelling_wind(frames: int) -> WindTrack:
    """A banner's wind swelling between a breeze, a moderate and a strong wind (300, 550 and
    850), its heading wobbling by 6 degrees about +X (a wind exactly along the flag's plane
    would leave it lying still: Blender's Wind field pushes across the cloth)."""
    u = np.arange(frames) / (frames - 1)
    return WindTrack(
        yaw_deg=6.0 * np.sin(2 * np.pi * 2 * u + 0.4),
        strength=held(frames, [300.0, 850.0, 550.0, 300.0, 550.0, 850.0]),
        noise=np.full(frames, 0.3),
    )


def veering_wind(frames: int) -> WindTrack:
    """A veering wind: the heading turns between 35, 10 and -25 degrees about +X while the
    strength moves between 450, 600 and 800 on its own order."""
    return WindTrack(
        yaw_deg=held(frames, [10.0, 35.0, -25.0, 10.0, -25.0, 35.0]),
        strength=held(frames, [800.0, 450.0, 600.0, 450.0, 800.0, 600.0]),
        noise=np.full(frames, 0.2),
    )


def gusty_wind(frames: int, fps: float, seed: int) -> WindTrack:
    """Meadow gusts: a calm base with smooth gust pulses at irregular times and a heading
    drifting around +X. No field noise (Blender draws it at random)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    centers = [-0.5]
    while centers[-1] < t[-1] + 1.5:
        centers.append(centers[-1] + rng.uniform(1.0, 2.2))
    centers = np.array(centers)
    heights = rng.uniform(0.2, 0.48, len(centers))
    widths = rng.uniform(0.35, 0.7, len(centers))
    pulses = np.exp(-(((t[:, None] - centers) / widths) ** 2)) @ heights
    strength = 0.1 + 0.03 * np.sin(2 * np.pi * t / 4.0 + rng.uniform(0, 2 * np.pi)) + pulses
    phase = rng.uniform(0, 2 * np.pi)
    yaw = 22.0 * np.sin(2 * np.pi * t / 6.5 + phase) + 8.0 * np.sin(2 * np.pi * t / 2.1)
    return WindTrack(yaw_deg=yaw, strength=np.minimum(strength, 0.62), noise=np.zeros(frames))


# ---------------------------------------------------------------------------- scene set-up


def empty_scene(fps: int, frames: int) -> bpy.types.Scene:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, 1.0
    scene.frame_start, scene.frame_end = 1 - PREROLL, frames
    scene.unit_settings.system, scene.unit_settings.scale_length = "METRIC", 1.0
    scene.gravity = (0.0, 0.0, -9.81)
    return scene


def new_object(scene, name: str, verts, faces, edges=(), uv=None, groups=None):
    """A mesh object from vertex positions, faces (lists of indices), extra loose edges,
    per-vertex UVs and {name: per-vertex weights} vertex groups."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], list(edges), faces)
    mesh.validate()
    if uv is not None:
        layer = mesh.uv_layers.new(name="st")
        loops = np.empty(len(mesh.loops), dtype=np.int64)
        mesh.loops.foreach_get("vertex_index", loops)
        layer.data.foreach_set("uv", np.asarray(uv, dtype=np.float32)[loops].ravel())
    obj = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(obj)
    for group, weights in (groups or {}).items():
        vg = obj.vertex_groups.new(name=group)
        for i, w in enumerate(weights):
            if w > 0:
                vg.add([i], float(w), "REPLACE")
    return obj


def wind_field(scene, track: WindTrack, seed: int):
    """A Wind force field keyed every frame from track (constant before frame 1, so the
    pre-roll runs under frame 1's wind). A Wind field blows along its local +Z; rotating
    it 90 degrees about Y, then `yaw` about Z, makes it blow toward (cos yaw, sin yaw, 0)."""
    bpy.ops.object.effector_add(type="WIND", location=(-3.0, 0.0, 1.0))
    wind = bpy.context.object
    wind.name = "Wind"
    wind.rotation_mode = "XYZ"
    wind.field.shape = "PLANE"
    wind.field.falloff_type = "SPHERE"
    wind.field.falloff_power = 0.0
    wind.field.flow = 0.0
    wind.field.seed = seed
    for frame, (yaw, strength, noise) in enumerate(
        zip(track.yaw_deg, track.strength, track.noise, strict=True), start=1
    ):
        wind.rotation_euler = (0.0, math.pi / 2, math.radians(float(yaw)))
        wind.keyframe_insert("rotation_euler", index=2, frame=frame)
        wind.field.strength = float(strength)
        wind.field.noise = float(noise)
        wind.field.keyframe_insert("strength", frame=frame)
        wind.field.keyframe_insert("noise", frame=frame)
    return wind


def set_cache(cache, frames: int) -> None:
    cache.frame_start, cache.frame_end = 1 - PREROLL, frames


@contextlib.contextmanager
def quiet():
    """Send what Blender's C code prints (a line per baked frame, and a harmless depsgraph
    note about the Wind field's animation and rigid bodies) to /dev/null, unless VERBOSE."""
    if VERBOSE:
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def bake(scene) -> None:
    with bpy.context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
        bpy.ops.ptcache.bake_all(bake=True)


def recorded_wind(scene, wind, frames: int) -> dict:
    """The wind the solver saw at each frame, read back from the evaluated field."""
    out = {"frame": [], "direction": [], "strength": [], "noise": [], "yaw_deg": []}
    for frame in range(1, frames + 1):
        scene.frame_set(frame)
        axis = np.array(wind.matrix_world.col[2][:3], dtype=np.float64)
        axis /= np.linalg.norm(axis)
        out["frame"].append(frame)
        out["direction"].append([round(float(c), 6) + 0.0 for c in axis])
        out["strength"].append(round(float(wind.field.strength), 4))
        out["noise"].append(round(float(wind.field.noise), 4))
        out["yaw_deg"].append(round(math.degrees(math.atan2(axis[1], axis[0])), 4))
    return out


def export(scene, obj, path: Path, frames: int) -> None:
    """Blender's USD exporter on obj alone, frames 1..N."""
    scene.frame_start, scene.frame_end = 1, frames
    scene.frame_set(1)
    for other in scene.objects:
        other.select_set(other == obj)
    bpy.context.view_layer.objects.active = obj
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.usd_export(
        filepath=str(path),
        check_existing=False,
        selected_objects_only=True,
        export_animation=True,
        export_normals=False,
        export_materials=False,
        export_uvmaps=True,
        export_mesh_colors=False,
        export_custom_properties=False,
        author_blender_name=False,
        evaluation_mode="RENDER",
        convert_orientation=False,
        root_prim_path="/root",
    )


def write_wind(path: Path, clip: str, modifier: str, settings: dict, fps: int, wind: dict):
    doc = {
        "clip": clip,
        "simulator": f"Blender {bpy.app.version_string} {modifier}",
        "fps": fps,
        "frames": len(wind["frame"]),
        "sim_settings": {"modifier": modifier, **settings, "preroll_frames": PREROLL},
        "convention": (
            "direction = unit vector the air moves toward, in the exported layer's space "
            "(Z up, metres); strength/noise are Blender Wind-field values; frame N == USD "
            "time code N; the pre-roll frames before frame 1 used frame 1's wind"
        ),
        "wind": wind,
    }
    path.write_text(json.dumps(doc, separators=(",", ":")) + "\n")


# ---------------------------------------------------------------------------- flags


@dataclass
class Flag:
    name: str
    stage: str
    cols: int  # points along the flag (+X)
    rows: int  # points down the pole (Z)
    spacing: float  # metres
    top: float  # height of the top edge on the pole
    wind: WindTrack
    seed: int
    fps: int = 24
    frames: int = 288


def flag_mesh(f: Flag):
    j, i = np.meshgrid(np.arange(f.rows), np.arange(f.cols), indexing="ij")  # row j down
    verts = np.stack(
        [i * f.spacing, np.zeros_like(i, dtype=float), f.top - j * f.spacing], -1
    ).reshape(-1, 3)
    idx = np.arange(f.rows * f.cols).reshape(f.rows, f.cols)
    faces = np.stack([idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:], idx[:-1, :-1]], -1).reshape(
        -1, 4
    )  # counter-clockwise seen from -Y: normals face -Y
    uv = np.stack([i / (f.cols - 1), 1 - j / (f.rows - 1)], -1).reshape(-1, 2)
    pin = (i == 0).astype(float).ravel()
    return verts, faces.tolist(), uv, pin


def simulate_flag(f: Flag, folder: Path) -> tuple[float, float]:
    start = time.perf_counter()
    scene = empty_scene(f.fps, f.frames)
    verts, faces, uv, pin = flag_mesh(f)
    obj = new_object(scene, f.name, verts, faces, uv=uv, groups={"pin": pin})
    mod = obj.modifiers.new("Cloth", "CLOTH")
    for key, value in CLOTH.items():
        setattr(mod.settings, key, value)
    mod.settings.vertex_group_mass = "pin"
    mod.collision_settings.use_collision = False
    mod.collision_settings.use_self_collision = False
    set_cache(mod.point_cache, f.frames)
    wind = wind_field(scene, f.wind, f.seed)
    bake(scene)
    solved = time.perf_counter() - start
    record = recorded_wind(scene, wind, f.frames)
    export(scene, obj, folder / f"{f.name}.usdc", f.frames)
    settings = {**CLOTH, "pin_group": "pin (the pole column, x = 0)", "noise_seed": f.seed}
    settings["grid"] = f"{f.cols}x{f.rows} points, {f.spacing} m apart"
    write_wind(folder / f"{f.name}.wind.json", f.name, "CLOTH", settings, f.fps, record)
    return solved, time.perf_counter() - start


# ---------------------------------------------------------------------------- plants


def goal_weight(sigma: np.ndarray) -> np.ndarray:
    """1 at the root, 0.3 at the tip."""
    return 1.0 - 0.7 * np.asarray(sigma) ** 1.2


def arched_dirs(levels: int, azimuth: float, lean0: float, lean1: float) -> np.ndarray:
    """Segment directions leaning out from vertical by lean0 at the base to lean1 at the
    tip (radians), in the vertical plane at azimuth."""
    sigma = (np.arange(levels - 1) + 0.5) / (levels - 1)
    lean = lean0 + (lean1 - lean0) * sigma
    return np.stack(
        [np.sin(lean) * np.cos(azimuth), np.sin(lean) * np.sin(azimuth), np.cos(lean)], -1
    )


class Builder:
    """Collects vertices, faces, loose edges, UVs and goal weights of one plant mesh."""

    def __init__(self) -> None:
        self.verts, self.faces, self.edges, self.uv, self.goal = [], [], [], [], []

    @property
    def count(self) -> int:
        return len(self.verts)

    def add(self, verts, uv, goal) -> int:
        start = self.count
        self.verts += [tuple(v) for v in np.asarray(verts, dtype=np.float64)]
        self.uv += [tuple(t) for t in np.asarray(uv, dtype=np.float64)]
        self.goal += list(np.asarray(goal, dtype=np.float64))
        return start

    def ribbon(self, base, dirs, seg_len, azimuth, half_width, crease, goal) -> tuple[int, int]:
        """A thin flat part: a row of three points (left, middle, right) per level and a
        point at the tip; its width is horizontal, across its azimuth. Returns the index of
        the first point and of the tip."""
        levels = len(dirs) + 1
        centers = np.concatenate([[np.zeros(3)], np.cumsum(seg_len[:, None] * dirs, 0)]) + base
        side = np.array([-np.sin(azimuth), np.cos(azimuth), 0.0])
        level_dirs = np.concatenate([dirs[:1], 0.5 * (dirs[1:] + dirs[:-1]), dirs[-1:]])
        normal = np.cross(side, level_dirs)
        rows = []
        for k in range(levels - 1):
            w = half_width[k] * side
            rows += [
                centers[k] - w,
                centers[k] + crease * half_width[k] * normal[k],
                centers[k] + w,
            ]
        rows.append(centers[-1])
        v = np.repeat(np.linspace(0, 1, levels)[:-1], 3)
        uv = np.concatenate([np.stack([np.tile([0.0, 0.5, 1.0], levels - 1), v], -1), [[0.5, 1.0]]])
        weights = np.concatenate([np.repeat(goal[:-1], 3), goal[-1:]])
        start = self.add(rows, uv, weights)
        for k in range(levels - 2):
            a = start + 3 * k
            self.faces += [[a, a + 1, a + 4, a + 3], [a + 1, a + 2, a + 5, a + 4]]
        tip = start + 3 * (levels - 1)
        self.faces += [[tip - 3, tip - 2, tip], [tip - 2, tip - 1, tip]]
        return start, tip


def grass_tuft() -> Builder:
    """Seven blades 25 to 42 cm tall from a ring 2.5 cm across, arching outward."""
    rng = np.random.default_rng(22)
    blades, levels = 7, 11
    azimuths = np.linspace(0, 2 * np.pi, blades, endpoint=False) + rng.uniform(-0.3, 0.3, blades)
    heights = rng.uniform(0.25, 0.42, blades)
    sigma = np.linspace(0, 1, levels)
    b = Builder()
    for k in range(blades):
        base = 0.025 * np.array([np.cos(azimuths[k]), np.sin(azimuths[k]), 0.0])
        dirs = arched_dirs(levels, azimuths[k], rng.uniform(0.1, 0.3), rng.uniform(0.5, 0.9))
        half = 0.006 * (1 - 0.85 * sigma**1.5)
        b.ribbon(
            base,
            dirs,
            np.full(levels - 1, heights[k] / (levels - 1)),
            azimuths[k],
            half,
            0.25,
            goal_weight(sigma),
        )
    return b


def flower() -> Builder:
    """A stem (a thin five-sided tube, 55 cm), two leaves tied to it by loose edges and a
    head of ten petals on its tip, one soft body."""
    b = Builder()
    stem_levels, ring = 14, 5
    sigma = np.linspace(0, 1, stem_levels)
    dirs = arched_dirs(stem_levels, 0.4, 0.02, 0.18)
    centers = np.concatenate([[np.zeros(3)], np.cumsum(0.55 / (stem_levels - 1) * dirs, 0)])
    angle = 2 * np.pi * np.arange(ring) / ring
    radius = 0.0045 - 0.002 * sigma
    tube = [
        centers[k] + radius[k] * np.stack([np.cos(angle), np.sin(angle), 0 * angle], -1)
        for k in range(stem_levels)
    ]
    u, v = np.meshgrid(np.arange(ring) / ring, sigma)
    b.add(
        np.concatenate(tube),
        np.stack([u.ravel(), v.ravel()], -1),
        np.repeat(goal_weight(sigma), ring),
    )
    for k in range(stem_levels - 1):
        for r in range(ring):
            a, c = k * ring + r, k * ring + (r + 1) % ring
            b.faces.append([a, c, c + ring, a + ring])

    # Leaves: (stem level they grow from, azimuth).
    leaf_levels = 8
    lsig = np.linspace(0, 1, leaf_levels)
    for at, az in ((3, 2.0), (5, -1.3)):
        ldirs = arched_dirs(leaf_levels, az, 0.9, 1.9)
        half = 0.014 * np.sin(np.pi * np.clip(lsig, 0.08, 1)) ** 0.7 + 0.001
        weight = goal_weight(sigma[at] + (1 - sigma[at]) * lsig)
        start, _ = b.ribbon(
            centers[at],
            ldirs,
            np.full(leaf_levels - 1, 0.18 / (leaf_levels - 1)),
            az,
            half,
            0.2,
            weight,
        )
        for j in range(3):  # tie the leaf's root row to the stem ring around it
            for r in range(ring):
                b.edges.append((start + j, at * ring + r))

    # Head: a centre, an inner ring and a petal ring whose radius alternates (petal tips).
    petals = 10
    a_in = 2 * np.pi * np.arange(petals) / petals
    a_out = 2 * np.pi * np.arange(2 * petals) / (2 * petals)
    r_out = np.where(np.arange(2 * petals) % 2 == 0, 0.055, 0.038)
    disc = np.concatenate(
        [
            [[0.0, 0.0, 0.008]],
            np.stack([0.014 * np.cos(a_in), 0.014 * np.sin(a_in), np.full(petals, 0.006)], -1),
            np.stack([r_out * np.cos(a_out), r_out * np.sin(a_out), 0.003 + 0.04 * r_out], -1),
        ]
    )
    start = b.add(disc + centers[-1], disc[:, :2] / 0.11 + 0.5, np.full(len(disc), 0.3))
    inner = np.arange(petals) + start + 1
    outer = np.arange(2 * petals) + start + 1 + petals
    flank = np.roll(outer[1::2], 1)
    for i in range(petals):
        b.faces.append([start, inner[i], inner[(i + 1) % petals]])
        b.faces.append([inner[i], flank[i], outer[2 * i], outer[2 * i + 1]])
        b.faces.append([inner[i], outer[2 * i + 1], inner[(i + 1) % petals]])
    top = (stem_levels - 1) * ring
    for r in range(ring):  # tie the head's centre and inner ring to the stem's top ring
        b.edges.append((start, top + r))
        for i in range(petals):
            b.edges.append((int(inner[i]), top + r))
    return b


@dataclass
class Plant:
    name: str
    stage: str
    build: object  # () -> Builder
    wind: WindTrack
    seed: int
    fps: int = 30
    frames: int = 300


def simulate_plant(p: Plant, folder: Path) -> tuple[float, float]:
    start = time.perf_counter()
    scene = empty_scene(p.fps, p.frames)
    b = p.build()
    obj = new_object(scene, p.name, b.verts, b.faces, b.edges, uv=b.uv, groups={"goal": b.goal})
    mod = obj.modifiers.new("Softbody", "SOFT_BODY")
    sb = obj.soft_body
    for key, value in SOFT_BODY.items():
        setattr(sb, key, value)
    sb.vertex_group_goal = "goal"
    set_cache(mod.point_cache, p.frames)
    wind = wind_field(scene, p.wind, p.seed)
    bake(scene)
    solved = time.perf_counter() - start
    record = recorded_wind(scene, wind, p.frames)
    export(scene, obj, folder / f"{p.name}.usdc", p.frames)
    settings = {**SOFT_BODY, "goal_group": "goal (1 at the root .. 0.3 at the tip)"}
    settings["points"] = len(b.verts)
    write_wind(folder / f"{p.name}.wind.json", p.name, "SOFT_BODY", settings, p.fps, record)
    return solved, time.perf_counter() - start


# ---------------------------------------------------------------------------- main


def clips() -> list:
    gusts = gusty_wind(300, 30.0, seed=21)  # both plants feel the same gusts
    return [
        Flag(
            "FlagA",
            "flag_field",
            cols=29,
            rows=13,
            spacing=0.0625,
            top=2.4,
            wind=swelling_wind(288),
            seed=11,
        ),
        Flag(
            "FlagB",
            "flag_field",
            cols=21,
            rows=13,
            spacing=0.06,
            top=2.1,
            wind=veering_wind(288),
            seed=12,
        ),
        Plant("GrassTuft", "meadow", grass_tuft, gusts, seed=21),
        Plant("Flower", "meadow", flower, gusts, seed=21),
    ]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", help="clip names to simulate (default: all)")
    parser.add_argument("--out", type=Path, default=OUT, help="the sample_stages folder")
    parser.add_argument("--verbose", action="store_true", help="show Blender's own output")
    args = parser.parse_args(argv)
    global VERBOSE
    VERBOSE = args.verbose
    print(f"Blender {bpy.app.version_string}")
    began = time.perf_counter()
    for clip in clips():
        if args.only and clip.name not in args.only:
            continue
        folder = args.out / clip.stage / "sim"
        with quiet():
            solve, total = (simulate_flag if isinstance(clip, Flag) else simulate_plant)(
                clip, folder
            )
        print(f"{clip.name}: solved in {solve:.1f} s, {total:.1f} s in all -> {folder}")
    print(f"all done in {time.perf_counter() - began:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
