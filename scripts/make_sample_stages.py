"""Regenerate the sample input stages in sample_stages/.

    python scripts/make_sample_stages.py

Three stages, each in its own folder: a small human-readable root layer (.usda) that
references a binary template layer (templates.usdc) holding the time-sampled meshes.

- flag_field: two cloth flags simulated in Blender, one in a swelling wind and one in a
  veering wind (Y-up, metres, 24 fps), scattered over a ground plane and driven by two force
  arrows.
- meadow: a grass tuft and a flower, Soft Body plants simulated in Blender in the same gusts
  (Z-up, centimetres, 30 fps), scattered over an L-shaped area.
- bird: a flapping bird whose flap speed and amplitude go from gliding to fast flapping
  (Y-up, metres, 24 fps), flying a looping route as a dynamic template.

The flags and plants are read from what Blender's USD exporter wrote,
sample_stages/<stage>/sim/<Template>.usdc, with the wind the solver saw at every frame in
<Template>.wind.json beside it. `scripts/simulate_templates.py` makes those files; it runs
with Blender as a Python module (bpy), which this script does not need. Here the point
samples are turned from Blender's axes and units (Z up, metres) into the stage's, and each
template's feature is keyed from the recorded wind as direction x min(1, strength / norm).
The bird is computed with numpy from a fixed seed. Running the script twice writes the same
point data. Only numpy and pxr (usd-core) are used.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

import motiongraph.usd  # noqa: F401  (registers the motionGraph schema plugin)
from motiongraph.usd.tokens import NS, TEMPLATE_API

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "sample_stages"
FEATURE_KEY_STEP = 10  # key the feature arrow every this many frames (and on the last)
SIMULATE = "scripts/simulate_templates.py"


# ---------------------------------------------------------------------------- mesh helpers


@dataclass
class Clip:
    """One template: an animated mesh and what the schema says about it."""

    name: str
    points: np.ndarray  # (frames, vertices, 3)
    faces: list[np.ndarray]  # arrays of faces, each (F, k) for k-gons, in order
    st: np.ndarray  # (vertices, 2)
    features: np.ndarray  # (frames, 3): the feature arrow at every frame (keyed sparsely)
    color: tuple[float, float, float]
    double_sided: bool = False
    settings: dict = field(default_factory=dict)  # other motionGraph: attributes
    primvars: dict = field(default_factory=dict)  # other constant per-vertex float primvars
    wind: dict | None = None  # the recorded wind, for the layer's customLayerData

    @property
    def frames(self) -> int:
        return self.points.shape[0]


def grid_faces(rows: int, cols: int, start: int = 0, wrap: bool = False) -> np.ndarray:
    """Quads joining consecutive rows of a row-major rows x cols vertex grid.

    Counter-clockwise when rows grow along v and columns along u, so the normal is u x v.
    wrap joins the last column to the first (tubes, rings).
    """
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols if wrap else cols - 1), indexing="ij")
    c1 = (c + 1) % cols
    quads = np.stack([r * cols + c, r * cols + c1, (r + 1) * cols + c1, (r + 1) * cols + c], -1)
    return quads.reshape(-1, 4) + start


def fan_faces(center: int, ring: np.ndarray) -> np.ndarray:
    """Triangles from one vertex to consecutive vertices of a closed ring (caps)."""
    return np.stack([np.full(ring.shape, center), ring, np.roll(ring, -1)], -1)


def face_runs(counts: np.ndarray, indices: np.ndarray) -> list[np.ndarray]:
    """USD face counts and indices as Clip.faces: runs of faces with the same vertex count,
    each (F, k), in the original order."""
    runs, at = [], 0
    starts = np.flatnonzero(np.diff(counts, prepend=-1))
    for begin, end in zip(starts, [*starts[1:], len(counts)], strict=True):
        k, n = int(counts[begin]), end - begin
        runs.append(indices[at : at + k * n].reshape(n, k))
        at += k * n
    return runs


def smoothness(points: np.ndarray) -> tuple[float, float]:
    """Per-frame max vertex acceleration |x[t+1] - 2 x[t] + x[t-1]|: (max, median)."""
    acc = np.linalg.norm(points[2:] - 2 * points[1:-1] + points[:-2], axis=-1).max(axis=1)
    return float(acc.max()), float(np.median(acc))


# ---------------------------------------------------------------------------- Blender clips


@dataclass(frozen=True)
class Units:
    """A stage's up axis, metres per unit and frame rate (time codes per second)."""

    up: str  # "Y" or "Z"
    meters: float
    fps: float


def axis_change(source_up: str, target_up: str) -> np.ndarray:
    """The rotation (3 x 3, for column vectors) from one up-axis convention to another,
    right-handed, keeping +X: Z-up to Y-up is (x, y, z) -> (x, z, -y)."""
    if source_up == target_up:
        return np.eye(3)
    z_to_y = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    if (source_up, target_up) == ("Z", "Y"):
        return z_to_y
    if (source_up, target_up) == ("Y", "Z"):
        return z_to_y.T
    raise ValueError(f"cannot change up axis {source_up} to {target_up}")


def read_simulated(folder: Path, name: str, units: Units, norm: float, color) -> Clip:
    """A template from Blender's USD export FOLDER/sim/NAME.usdc and the wind recorded in
    FOLDER/sim/NAME.wind.json, in the stage's axes and units.

    The feature at each frame is the recorded wind as direction x min(1, strength / norm),
    the direction turned into the stage's axes (the template has no transform of its own, so
    this is its local space too)."""
    sim = folder / "sim" / f"{name}.usdc"
    notes = folder / "sim" / f"{name}.wind.json"
    if not sim.is_file() or not notes.is_file():
        raise SystemExit(
            f"{sim} or {notes.name} is missing: run {SIMULATE} with a Python that has bpy"
        )
    stage = Usd.Stage.Open(str(sim), load=Usd.Stage.LoadAll)
    meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    if len(meshes) != 1:
        raise SystemExit(f"{sim}: holds {len(meshes)} meshes; one was expected")
    mesh = meshes[0]
    if stage.GetTimeCodesPerSecond() != units.fps:
        raise SystemExit(
            f"{sim}: {stage.GetTimeCodesPerSecond():g} time codes per second, the stage has "
            f"{units.fps:g}"
        )
    attr = mesh.GetPointsAttr()
    # Blender writes sparse samples (a frame equal to the one before may be left out, the
    # value holding), so read the points at every time code of the layer's range.
    end = int(stage.GetEndTimeCode())
    samples = attr.GetTimeSamples()
    if stage.GetStartTimeCode() != 1 or not samples or (samples[0], samples[-1]) != (1, end):
        raise SystemExit(f"{sim}: points must be sampled from time code 1 to its end, {end}")
    times = [float(t) for t in range(1, end + 1)]
    if UsdGeom.Xformable(mesh).TransformMightBeTimeVarying():
        raise SystemExit(f"{sim}: the mesh's transform is animated")
    # Blender writes the object transform on the mesh's parent Xform: usually the identity.
    local = np.array(mesh.ComputeLocalToWorldTransform(Usd.TimeCode(times[0])), dtype=np.float64)
    raw = np.stack([np.asarray(attr.Get(t), dtype=np.float64) for t in times])
    world = raw @ local[:3, :3] + local[3, :3]  # USD matrices act on row vectors
    turn = axis_change(UsdGeom.GetStageUpAxis(stage), units.up)
    scale = UsdGeom.GetStageMetersPerUnit(stage) / units.meters
    points = scale * world @ turn.T + 0.0  # + 0.0 turns -0 into 0

    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    st = vertex_uvs(mesh, indices, points.shape[1])
    primvars = {}
    for primvar in UsdGeom.PrimvarsAPI(mesh).GetPrimvars():
        short = primvar.GetPrimvarName()
        if (
            short not in ("st", "displayColor", "displayOpacity")
            and primvar.GetInterpolation() == UsdGeom.Tokens.vertex
            and primvar.GetTypeName() == Sdf.ValueTypeNames.FloatArray
        ):
            primvars[str(short)] = np.asarray(primvar.ComputeFlattened(), dtype=np.float32)

    record = json.loads(notes.read_text())
    wind = record["wind"]
    if wind["frame"] != list(range(1, len(times) + 1)):
        raise SystemExit(f"{notes}: the wind must be recorded at frames 1..{len(times)}")
    direction = np.asarray(wind["direction"], dtype=np.float64) @ turn.T + 0.0
    strength = np.asarray(wind["strength"], dtype=np.float64)
    features = direction * np.minimum(1.0, strength / norm)[:, None]
    return Clip(
        name=name,
        points=points,
        faces=face_runs(counts, indices),
        st=st,
        features=features,
        color=color,
        double_sided=True,
        settings={"orientation": "alignToFlow"},
        primvars=primvars,
        wind={
            "source": f"sim/{name}.usdc",
            "simulator": record["simulator"],
            "strengthNorm": float(norm),
            "direction": Vt.Vec3fArray.FromNumpy(direction.astype(np.float32)),
            "strength": Vt.FloatArray.FromNumpy(strength.astype(np.float32)),
        },
    )


def vertex_uvs(mesh: UsdGeom.Mesh, indices: np.ndarray, vertices: int) -> np.ndarray:
    """primvars:st as one UV per vertex (Blender writes face-varying UVs; these meshes have
    one UV per vertex)."""
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    values = np.asarray(st.ComputeFlattened(), dtype=np.float64)
    if st.GetInterpolation() in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        return values
    if st.GetInterpolation() != UsdGeom.Tokens.faceVarying or len(values) != len(indices):
        raise SystemExit(f"{st.GetAttr().GetPath()}: expected face-varying UVs")
    uv = np.zeros((vertices, 2))
    uv[indices] = values
    if not np.allclose(uv[indices], values, atol=1e-6):
        raise SystemExit(f"{st.GetAttr().GetPath()}: a vertex has more than one UV")
    return uv


# ---------------------------------------------------------------------------- bird


def make_bird(*, frames: int, fps: float, seed: int) -> Clip:
    """A bird flapping in place, Y up and +Z forward: an ellipsoid body, a tail fan and two
    wings that bend along the span (the outer wing lags and swings further) and twist.

    tau, the speed the flapping implies, goes 0.2 (gliding: slow, shallow strokes) to 1.0
    (fast, deep strokes) and back twice; the phase is the integral of the flap frequency so
    the strokes speed up smoothly.
    """
    rng = np.random.default_rng(seed)
    sub = 10
    t_fine = np.arange((frames - 1) * sub + 1) / (fps * sub)
    u = t_fine / t_fine[-1]
    tau = 0.6 - 0.4 * np.cos(3 * np.pi * u + 0.15 * np.sin(2 * np.pi * u))
    hz = 0.8 + 2.8 * tau
    phase = 2 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (hz[1:] + hz[:-1]))]) / (fps * sub)
    phase, tau = phase[::sub] + rng.uniform(0, 2 * np.pi), tau[::sub]
    amp = np.radians(12 + 38 * tau)
    bob = 0.015 * (amp / amp.max()) * np.cos(phase)

    # Body: rings of an egg shape, nose at +Z, with a cap at each end.
    rings, seg = 10, 12
    theta = np.linspace(0, np.pi, rings + 2)[1:-1]
    psi = 2 * np.pi * np.arange(seg) / seg
    z = 0.2 * np.cos(theta) + 0.02
    r = 0.065 * np.sin(theta) * (1 - 0.25 * np.cos(theta)) + 0.012 * np.exp(
        -(((theta - 0.55) / 0.2) ** 2)
    )
    body = np.stack(
        [
            np.outer(r, np.cos(psi)),
            0.85 * np.outer(r, np.sin(psi)),
            np.repeat(z, seg).reshape(rings, seg),
        ],
        -1,
    ).reshape(-1, 3)
    body = np.concatenate([body, [[0, 0, 0.22], [0, 0, -0.18]]])
    nose, tail_end = rings * seg, rings * seg + 1
    body_faces = [
        grid_faces(rings, seg, 0, wrap=True)[:, ::-1],
        fan_faces(nose, np.arange(seg)),
        fan_faces(tail_end, (np.arange(seg) + (rings - 1) * seg)[::-1]),
    ]
    lift = np.stack([np.zeros(frames), bob, np.zeros(frames)], -1)[:, None]
    parts = [body[None] + lift]
    faces = list(body_faces)
    st = [
        np.stack([np.tile(psi / (2 * np.pi), rings), np.repeat(theta / np.pi, seg)], -1),
        [[0.5, 0.0], [0.5, 1.0]],
    ]

    # Tail: a fan of 3 x 4 vertices behind the body that flicks with the strokes.
    q, w = np.meshgrid(np.linspace(0, 1, 3), np.linspace(-1, 1, 4), indexing="ij")
    tail = np.stack([w * (0.03 + 0.07 * q), 0.01 + 0 * q, -0.14 - 0.14 * q], -1).reshape(-1, 3)
    flick = 0.03 * q.ravel() ** 2 * np.sin(phase + 1.0)[:, None]
    parts.append(tail[None] + lift + np.stack([0 * flick, flick, 0 * flick], -1))
    faces.append(grid_faces(3, 4, len(body)))
    st.append(np.stack([(w.ravel() + 1) / 2, q.ravel()], -1))

    # Wings: span stations k (s in [0, 1]) by chord stations c; right wing at +X.
    stations, chords, span = 9, 5, 0.5
    s = np.linspace(0, 1, stations)
    s_mid = 0.5 * (s[1:] + s[:-1])

    def flap(sv):  # wing angle above horizontal at span position sv, (frames, len(sv))
        return np.radians(5) + amp[:, None] * np.sin(phase[:, None] - 0.5 * sv) * (1 + 0.35 * sv)

    seg_angle = flap(s_mid)
    steps = span / (stations - 1) * np.stack([np.cos(seg_angle), np.sin(seg_angle)], -1)
    spar = np.concatenate([np.zeros((frames, 1, 2)), np.cumsum(steps, 1)], 1)  # (T, S, 2)
    st_angle = flap(s)
    twist = np.radians(15) * s * (amp / amp.max())[:, None] * np.cos(phase[:, None] - 0.5 * s)
    chord = 0.22 * (1 - 0.55 * s)
    lead = 0.06 - 0.08 * s**2
    offset = lead[None, :, None] - np.linspace(0, 1, chords) * chord[None, :, None]  # (1, S, C)
    cz, cy = np.cos(twist)[..., None], np.sin(twist)[..., None]
    along = np.stack(
        [cy * np.sin(st_angle)[..., None], -cy * np.cos(st_angle)[..., None], cz], -1
    )  # the chord direction, turned about the spar by the twist: (T, S, 1, 3)
    hinge = np.array([0.055, 0.025, 0.03])
    spar3 = np.stack([spar[..., 0], spar[..., 1], np.zeros(spar.shape[:2])], -1)
    right = hinge + spar3[:, :, None] + offset[..., None] * along + lift[:, :, None]
    right = right.reshape(frames, -1, 3)
    left = right * [-1.0, 1.0, 1.0]
    start = len(body) + len(tail)
    wing = grid_faces(stations, chords)  # u = chord (towards -Z), v = span
    parts += [right, left]
    faces += [wing[:, ::-1] + start, wing + start + stations * chords]  # normals up at rest
    uv = np.stack([np.tile(np.linspace(0, 1, chords), stations), np.repeat(s, chords)], -1)
    st += [uv, uv]
    heading = np.stack([np.zeros(frames), np.zeros(frames), tau], -1)
    return Clip(
        name="Bird",
        points=np.concatenate(parts, 1),
        faces=faces,
        st=np.concatenate(st),
        features=heading,
        color=(0.45, 0.42, 0.4),
        double_sided=True,
        settings={"motionType": "dynamic", "maxSpeed": 4.0},
    )


# ---------------------------------------------------------------------------- writing USD


def set_stage_metadata(stage: Usd.Stage, units: Units, end: int, doc: str) -> None:
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if units.up == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, units.meters)
    stage.SetTimeCodesPerSecond(units.fps)
    stage.SetFramesPerSecond(units.fps)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(end)
    stage.GetRootLayer().documentation = doc


def write_template(stage: Usd.Stage, path: str, clip: Clip) -> None:
    """One template mesh: constant topology, UVs and other primvars, points at time codes
    1..N, the feature keyed every FEATURE_KEY_STEP frames, and the template settings."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    counts = np.concatenate([np.full(len(f), f.shape[1]) for f in clip.faces]).astype(np.int32)
    indices = np.concatenate([f.ravel() for f in clip.faces]).astype(np.int32)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(clip.double_sided)
    points = clip.points.astype(np.float32)
    lo, hi = points.min(axis=(0, 1)), points.max(axis=(0, 1))
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    points_attr = mesh.CreatePointsAttr()
    for frame, value in enumerate(points, start=1):
        points_attr.Set(Vt.Vec3fArray.FromNumpy(value), Usd.TimeCode(frame))
    primvars = UsdGeom.PrimvarsAPI(mesh)
    st = primvars.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray.FromNumpy(clip.st.astype(np.float32)))
    for name, values in clip.primvars.items():
        primvar = primvars.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        primvar.Set(Vt.FloatArray.FromNumpy(np.asarray(values, dtype=np.float32)))
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([Gf.Vec3f(*clip.color)])

    prim = mesh.GetPrim()
    prim.ApplyAPI(TEMPLATE_API)
    feature = prim.GetAttribute(NS + "feature")
    keys = sorted({*range(0, clip.frames, FEATURE_KEY_STEP), clip.frames - 1})
    for k in keys:
        value = clip.features[k]
        length = np.linalg.norm(value)
        value = value / max(1.0, length / (1 - 1e-6))  # float32 must not round past 1
        feature.Set(Gf.Vec3f(*map(float, value)), Usd.TimeCode(k + 1))
    for name, value in clip.settings.items():
        prim.GetAttribute(NS + name).Set(value)


def write_template_layer(folder: Path, clips: list[Clip], units: Units) -> None:
    """templates.usdc: the templates under /Templates (its default prim). The wind that drove
    each simulated template goes in the layer's customLayerData["windAnnotation"], keyed by
    template: per frame (time code 1..N) its direction in stage space and its strength in
    Blender's Wind-field units."""
    stage = Usd.Stage.CreateNew(str(folder / "templates.usdc"))
    end = max(c.frames for c in clips)
    set_stage_metadata(stage, units, end, "Motion templates: one sample of points per time code.")
    winds = {c.name: c.wind for c in clips if c.wind is not None}
    if winds:
        stage.GetRootLayer().customLayerData = {"windAnnotation": winds}
    scope = UsdGeom.Scope.Define(stage, "/Templates")
    stage.SetDefaultPrim(scope.GetPrim())
    for clip in clips:
        write_template(stage, f"/Templates/{clip.name}", clip)
    stage.GetRootLayer().Save()


def new_root(folder: Path, units: Units, end: int, doc: str) -> Usd.Stage:
    """The root layer FOLDER/FOLDER.usda: metadata, /World (the default prim) and /Templates
    referenced from templates.usdc. Its end time code is the scene's length."""
    stage = Usd.Stage.CreateNew(str(folder / f"{folder.name}.usda"))
    set_stage_metadata(stage, units, end, doc)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    stage.DefinePrim("/Templates").GetReferences().AddReference("./templates.usdc", "/Templates")
    return stage


def ground_mesh(stage: Usd.Stage, path: str, quads_2d: np.ndarray, up: str) -> None:
    """A region mesh from (F, 4, 2) horizontal quads, counter-clockwise seen from above."""
    corners, inverse = np.unique(quads_2d.reshape(-1, 2), axis=0, return_inverse=True)
    zero = np.zeros(len(corners))
    if up == "Y":  # horizontal plane X-Z; (x, z) counter-clockwise from +Y is (x, -z)
        points = np.stack([corners[:, 0], zero, 0.0 - corners[:, 1]], -1) + 0.0
    else:
        points = np.stack([corners[:, 0], corners[:, 1], zero], -1)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr([4] * len(quads_2d))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(inverse.ravel().astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = points.min(0), points.max(0)
    mesh.CreateExtentAttr([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))])
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([Gf.Vec3f(0.4, 0.33, 0.22)])


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def force_arrow(
    stage: Usd.Stage, path: str, *, forces: dict, translate, radius: float = 0.0
) -> None:
    """A force arrow with keyed world-space forces; translate is a fixed position or a
    {time: position} dict for a moving arrow."""
    prim = stage.DefinePrim(path, "MotionGraphForceArrow")
    op = UsdGeom.Xformable(prim).AddTranslateOp()
    for t, position in (translate if isinstance(translate, dict) else {None: translate}).items():
        op.Set(Gf.Vec3d(*position), Usd.TimeCode.Default() if t is None else Usd.TimeCode(t))
    force = prim.GetAttribute(NS + "force")
    for t, value in forces.items():
        assert np.linalg.norm(value) <= 1.0, (path, t, value)
        force.Set(Gf.Vec3f(*value), Usd.TimeCode(t))
    prim.GetAttribute(NS + "radius").Set(radius)


def scatter(
    stage: Usd.Stage,
    path: str,
    *,
    region: list[str],
    templates: list[str],
    counts: list[int],
    seed: int,
    scale: tuple[float, float],
) -> None:
    prim = stage.DefinePrim(path, "MotionGraphScatter")
    prim.GetRelationship(NS + "region").SetTargets([Sdf.Path(p) for p in region])
    prim.GetRelationship(NS + "templates").SetTargets([Sdf.Path(p) for p in templates])
    prim.GetAttribute(NS + "counts").Set(Vt.IntArray(list(counts)))
    prim.GetAttribute(NS + "seed").Set(seed)
    prim.GetAttribute(NS + "scaleRange").Set(Gf.Vec2f(*scale))


def scene(stage: Usd.Stage, frames: int, seed: int = 0) -> None:
    prim = stage.DefinePrim("/World/Scene", "MotionGraphScene")
    prim.GetAttribute(NS + "frames").Set(frames)
    prim.GetAttribute(NS + "seed").Set(seed)


def prepare_folder(name: str) -> Path:
    """OUT/NAME with the two layers this script writes there removed (sim/, Blender's
    output, stays)."""
    folder = OUT / name
    folder.mkdir(parents=True, exist_ok=True)
    for layer in ("templates.usdc", f"{name}.usda"):
        (folder / layer).unlink(missing_ok=True)
    return folder


# ---------------------------------------------------------------------------- the stages


def flag_field() -> list[Clip]:
    units, scene_frames = Units("Y", 1.0, 24.0), 480
    folder = prepare_folder("flag_field")
    # Blender Wind-field strength 900 is feature strength 1: FlagA's swelling wind spans
    # 0.28..1, FlagB's veering one 0.33..0.91.
    clips = [
        read_simulated(folder, "FlagA", units, norm=900.0, color=(0.75, 0.12, 0.1)),
        read_simulated(folder, "FlagB", units, norm=900.0, color=(0.1, 0.25, 0.7)),
    ]
    write_template_layer(folder, clips, units)
    doc = "Sample stage: forty flags on a 40 x 40 m field, in a wind set by two force arrows."
    stage = new_root(folder, units, scene_frames, doc)
    field_quads = np.stack([rect(x, z, x + 20, z + 20) for x in (-20, 0) for z in (-20, 0)])
    ground_mesh(stage, "/World/Ground", field_quads, units.up)
    scatter(
        stage,
        "/World/FlagScatter",
        region=["/World/Ground"],
        templates=[f"/Templates/{c.name}" for c in clips],
        counts=[20, 20],
        seed=1,
        scale=(0.9, 1.1),
    )
    # West: reaches everywhere, veering and rising then easing. East: local, and moving.
    force_arrow(
        stage,
        "/World/WindWest",
        forces={1: (0.5, 0, 0.2), 160: (0.95, 0, 0.1), 320: (0.4, 0, -0.3), 480: (0.8, 0, 0.3)},
        translate=(-20.0, 0.0, 0.0),
    )
    force_arrow(
        stage,
        "/World/WindEast",
        forces={1: (0.3, 0, 0.6), 240: (0.6, 0, 0.7), 480: (0.2, 0, 0.9)},
        translate={1: (20.0, 0.0, -12.0), 480: (20.0, 0.0, 12.0)},
        radius=30.0,
    )
    scene(stage, scene_frames)
    stage.GetRootLayer().Save()
    return clips


def meadow() -> list[Clip]:
    units, scene_frames = Units("Z", 0.01, 30.0), 300
    folder = prepare_folder("meadow")
    # Both plants felt the same gusts; Wind-field strength 0.6 is feature strength 1, so the
    # features span 0.16..0.99.
    clips = [
        read_simulated(folder, "GrassTuft", units, norm=0.6, color=(0.28, 0.55, 0.18)),
        read_simulated(folder, "Flower", units, norm=0.6, color=(0.35, 0.6, 0.2)),
    ]
    write_template_layer(folder, clips, units)
    doc = "Sample stage: grass tufts and flowers (centimetres) over an L-shaped meadow in gusts."
    stage = new_root(folder, units, scene_frames, doc)
    region = np.stack([rect(0, 0, 400, 400), rect(400, 0, 1000, 400), rect(0, 400, 400, 1000)])
    ground_mesh(stage, "/World/Ground", region, units.up)
    scatter(
        stage,
        "/World/PlantScatter",
        region=["/World/Ground"],
        templates=[f"/Templates/{c.name}" for c in clips],
        counts=[40, 15],
        seed=3,
        scale=(0.8, 1.2),
    )
    force_arrow(
        stage,
        "/World/BreezeWest",
        forces={1: (0.4, 0.1, 0), 100: (0.9, 0.3, 0), 200: (0.5, -0.2, 0), 300: (0.7, 0.1, 0)},
        translate=(-100.0, 200.0, 0.0),
    )
    force_arrow(
        stage,
        "/World/GustNorth",
        forces={1: (0.2, -0.6, 0), 150: (0.5, -0.8, 0), 300: (0.1, -0.4, 0)},
        translate={1: (100.0, 1100.0, 0.0), 300: (800.0, 700.0, 0.0)},
        radius=500.0,
    )
    scene(stage, scene_frames)
    stage.GetRootLayer().Save()
    return clips


def bird() -> list[Clip]:
    units, scene_frames = Units("Y", 1.0, 24.0), 360
    clips = [make_bird(frames=192, fps=units.fps, seed=31)]
    folder = prepare_folder("bird")
    write_template_layer(folder, clips, units)
    doc = "Sample stage: five birds flying a looping route at changing speed."
    stage = new_root(folder, units, scene_frames, doc)
    # Route: a wavy loop 3 m up, counter-clockwise seen from above, closed by repeating its
    # first point.
    angle = np.linspace(0, 2 * np.pi, 65)
    radius = 12.0 * (1 + 0.2 * np.sin(2 * angle))
    route = np.stack(
        [radius * np.cos(angle), np.full_like(angle, 3.0), -radius * np.sin(angle)], -1
    )
    route = np.round(route, 4) + 0.0  # readable text; + 0.0 turns -0 into 0
    route[-1] = route[0]
    curves = UsdGeom.BasisCurves.Define(stage, "/World/Route")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateCurveVertexCountsAttr([len(route)])
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(route.astype(np.float32)))
    curves.CreateWidthsAttr([0.05])
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    flight = stage.DefinePrim("/World/Flight", "MotionGraphPath")
    flight.GetRelationship(NS + "curve").SetTargets([curves.GetPath()])
    flight.GetRelationship(NS + "template").SetTargets([Sdf.Path("/Templates/Bird")])
    flight.GetAttribute(NS + "count").Set(5)
    flight.GetAttribute(NS + "loop").Set(True)
    speed = flight.GetAttribute(NS + "speed")
    for t, value in ((1, 0.4), (180, 0.9), (360, 0.5)):
        speed.Set(value, Usd.TimeCode(t))
    scene(stage, scene_frames)
    stage.GetRootLayer().Save()
    return clips


def main() -> int:
    OUT.mkdir(exist_ok=True)
    for name, build in (("flag_field", flag_field), ("meadow", meadow), ("bird", bird)):
        for clip in build():
            peak, median = smoothness(clip.points)
            strength = np.linalg.norm(clip.features, axis=1)
            print(
                f"{name}/{clip.name}: {clip.frames} frames, {clip.points.shape[1]} vertices, "
                f"acceleration max/median {peak / median:.2f}, "
                f"feature strength {strength.min():.2f}..{strength.max():.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
