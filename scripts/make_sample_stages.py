"""Regenerate the sample input stages in sample_stages/.

    python scripts/make_sample_stages.py

Three stages, each in its own folder: a small human-readable root layer (.usda) that
references a binary template layer (templates.usdc) holding the time-sampled meshes.

- flag_field: two flags from a mass-spring cloth simulation under a swinging, gusting wind
  (Y-up, metres, 24 fps), scattered over a ground plane and driven by two force arrows.
- meadow: a grass tuft and a flower swaying under gusts, each blade, leaf and stem a chain
  bent by a damped spring (Z-up, centimetres, 30 fps), scattered over an L-shaped area.
- bird: a flapping bird whose flap speed and amplitude go from gliding to fast flapping
  (Y-up, metres, 24 fps), flying a looping route as a dynamic template.

Everything is computed with numpy from fixed seeds (no global random state), so running the
script twice writes the same point data. Only numpy and pxr (usd-core) are used.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from scipy.ndimage import gaussian_filter1d

import motiongraph  # noqa: F401  (registers the motionGraph schema plugin)

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "sample_stages"
TEMPLATE_API = "MotionGraphTemplateAPI"
NS = "motionGraph:"
FEATURE_KEY_STEP = 10  # key the feature arrow every this many frames (and on the last)


# ---------------------------------------------------------------------------- mesh helpers


@dataclass
class Clip:
    """One template: an animated mesh and what the schema says about it."""

    name: str
    points: np.ndarray  # (frames, vertices, 3)
    faces: list[np.ndarray]  # arrays of faces, each (F, k) for k-gons
    st: np.ndarray  # (vertices, 2)
    features: np.ndarray  # (frames, 3): the feature arrow at every frame (keyed sparsely)
    color: tuple[float, float, float]
    normals: np.ndarray | None = None  # (frames, vertices, 3), written when given
    double_sided: bool = False
    settings: dict = field(default_factory=dict)  # other motionGraph: attributes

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


def quad_normals(points: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of a quad mesh, for (..., V, 3) points."""
    p = points[..., quads, :]  # (..., F, 4, 3)
    face = np.cross(p[..., 2, :] - p[..., 0, :], p[..., 3, :] - p[..., 1, :])
    vertices = points.shape[-2]
    incidence = np.zeros((vertices, len(quads)))
    np.put_along_axis(incidence.T, quads, 1.0, axis=1)
    normals = np.einsum("vf,...fc->...vc", incidence, face)
    return normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def rotation_matrices(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors (..., 3) to matrices (..., 3, 3); zero gives identity."""
    angle = np.linalg.norm(rotvec, axis=-1)
    axis = rotvec / np.where(angle > 1e-12, angle, 1.0)[..., None]
    x, y, z = np.moveaxis(axis, -1, 0)
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(*x.shape, 3, 3)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def apply(rot: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., n, 3) by matrices (..., 3, 3); leading dimensions broadcast."""
    return np.einsum("...ij,...nj->...ni", rot, vectors)


def smoothness(points: np.ndarray) -> tuple[float, float]:
    """Per-frame max vertex acceleration |x[t+1] - 2 x[t] + x[t-1]|: (max, median)."""
    acc = np.linalg.norm(points[2:] - 2 * points[1:-1] + points[:-2], axis=-1).max(axis=1)
    return float(acc.max()), float(np.median(acc))


def sample_times(frames: int, fps: float, settle: float, substeps: int) -> np.ndarray:
    """Simulation times in seconds: `settle` seconds of run-up, then the clip; time 0 is
    time code 1 and every `substeps`-th step from the end of the run-up lands on a frame."""
    steps = round(settle * fps) * substeps + (frames - 1) * substeps + 1
    return (np.arange(steps) - round(settle * fps) * substeps) / (fps * substeps)


# ---------------------------------------------------------------------------- flags: cloth


@dataclass
class Wind:
    """A horizontal wind (X-Z plane, Y up) whose strength rises and falls between `low` and
    1 and whose direction swings about +X, plus turbulence: a few smooth travelling waves
    that make neighbouring parts of the cloth move differently.

    The mean wind holds a state for a while, then moves smoothly to the next (three states
    of strength and direction, each held twice): within a state the cloth flaps steadily and
    revisits its poses, which gives the motion graph transitions, returning states link the
    clip's parts both ways, and the states and ramps between them give it a range of
    features to follow a constraint with."""

    rng: np.random.Generator
    clip_seconds: float
    low: float = 0.2
    swing: float = np.radians(30.0)  # +-30 degrees: a 60-degree swing
    modes: int = 8

    def __post_init__(self) -> None:
        self.phase = self.rng.uniform(0, 2 * np.pi, 3)
        directions = self.rng.normal(size=(self.modes, 3)) * [1.0, 0.5, 1.0]
        self.mode_dirs = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        wavenumbers = self.rng.normal(size=(self.modes, 3))
        wavenumbers /= np.linalg.norm(wavenumbers, axis=1, keepdims=True)
        self.wavenumbers = wavenumbers * self.rng.uniform(2.0, 5.0, (self.modes, 1))
        self.omegas = 2 * np.pi * self.rng.uniform(0.4, 1.4, self.modes)
        # Levels of strength (in [low, 1]) and angle, one per hold, in a shuffled order.
        # Three wind states (strength, angle), each held twice, in an order that moves
        # between every pair in both directions: the clip can come back to any state.
        states = self.rng.permutation(3)
        order = states[[0, 1, 2, 0, 2, 1]]
        self.holds = order.size
        self.levels = np.linspace(self.low + 0.1, 1.0, 3)[order]
        self.angles = self.rng.permutation(np.linspace(-self.swing, self.swing, 3))[order]
        self.mode_phases = self.rng.uniform(0, 2 * np.pi, self.modes)

    def _held(self, t: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """Hold each level, with a smoothstep ramp over the last third of each hold. Before
        the clip (the run-up) the first level holds."""
        x = np.clip(np.asarray(t, dtype=np.float64) / self.clip_seconds, 0, 1) * self.holds
        index = np.minimum(np.floor(x).astype(int), self.holds - 1)
        ramp = np.clip((x - index - 2 / 3) * 3, 0, 1)
        ramp = ramp * ramp * (3 - 2 * ramp)
        following = levels[np.minimum(index + 1, self.holds - 1)]
        return levels[index] + (following - levels[index]) * ramp

    def strength(self, t: np.ndarray) -> np.ndarray:
        """Normalized strength in [low, 1]."""
        return self._held(t, self.levels)

    def angle(self, t: np.ndarray) -> np.ndarray:
        return self._held(t, self.angles)

    def feature(self, t: np.ndarray) -> np.ndarray:
        """The wind as a feature arrow: horizontal direction times strength."""
        a, s = self.angle(t), self.strength(t)
        return np.stack([s * np.cos(a), np.zeros_like(a), s * np.sin(a)], -1)

    def velocity(self, t: float, x: np.ndarray, speed: float, gustiness: float) -> np.ndarray:
        """Wind velocity (m/s) at points x (V, 3) at time t: mean flow plus turbulence."""
        mean = self.feature(np.asarray(t)) * speed
        waves = np.sin(x @ self.wavenumbers.T - self.omegas * t + self.mode_phases)
        turbulence = waves @ self.mode_dirs * (gustiness * speed / np.sqrt(self.modes))
        return mean + turbulence * self.strength(np.asarray(t))


@dataclass
class ClothParams:
    cols: int  # vertices along the flag (+X)
    rows: int  # vertices down the pole (Y)
    spacing: float  # metres between neighbouring vertices
    top: float  # height of the flag's top corner on the pole
    stretch: float = 40000.0  # spring stiffness per unit mass (1/s^2), structural
    shear: float = 0.3  # shear springs, relative to structural
    bend: float = 0.02  # skip-one bending springs, relative to structural
    damping: float = 0.06  # spring damping as a fraction of critical
    drag_normal: float = 6.0  # air force per unit mass across the cloth, per m/s of wind
    drag_tangent: float = 2.0  # skin friction along the cloth, per m/s of wind
    air_damping: float = 0.15  # still-air damping of every vertex (1/s)
    wind_speed: float = 7.0  # m/s at strength 1
    gustiness: float = 0.35  # turbulence relative to the mean wind
    max_strain: float = 0.06  # stretch beyond which springs are pulled back


def flat_ends(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Flat (vertex * 3 + axis) indices of spring ends, so one bincount scatters every
    spring's 3-vector onto both its ends."""
    return (np.concatenate([a, b])[:, None] * 3 + np.arange(3)).ravel()


def cloth_springs(p: ClothParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spring end points (a, b) and stiffness of a rows x cols grid: structural, shear and
    skip-one bending springs."""
    index = np.arange(p.rows * p.cols).reshape(p.rows, p.cols)
    pairs, stiffness = [], []
    for (dr, dc), k in (
        ((0, 1), 1.0),
        ((1, 0), 1.0),
        ((1, 1), p.shear),
        ((1, -1), p.shear),
        ((0, 2), p.bend),
        ((2, 0), p.bend),
    ):
        r0, r1 = max(0, -dr), p.rows - max(0, dr)
        c0, c1 = max(0, -dc), p.cols - max(0, dc)
        a = index[r0:r1, c0:c1].ravel()
        b = index[r0 + dr : r1 + dr, c0 + dc : c1 + dc].ravel()
        pairs.append(np.stack([a, b], 1))
        stiffness.append(np.full(len(a), k * p.stretch))
    pairs = np.concatenate(pairs)
    return pairs[:, 0], pairs[:, 1], np.concatenate(stiffness)


def limit_strain(x, a, b, length, ends, free, p: ClothParams) -> np.ndarray:
    """Position corrections that pull springs stretched past p.max_strain back (a Jacobi
    pass, shared by the free ends). Springs are soft enough to simulate at a frame-friendly
    time step, and this keeps the corner at the pole, which carries the whole flag, from
    stretching visibly. ends: the flat (vertex, axis) index of each spring end, a then b."""
    d = x[b] - x[a]
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    excess = np.maximum(dist - (1 + p.max_strain) * length, 0.0)
    move = ((excess / (dist * np.maximum(free[a] + free[b], 1.0)))[:, None] * d).ravel()
    corr = np.bincount(ends, np.concatenate([move, -move]), minlength=x.size).reshape(x.shape)
    return corr * free[:, None]


def simulate_flag(
    p: ClothParams, frames: int, fps: float, wind: Wind, substeps: int = 30, settle: float = 3.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass-spring cloth pinned along its pole edge (x = 0), under gravity and the wind.

    Symplectic Euler with many substeps per frame; spring damping along each spring and a
    little air damping keep the high, unresolvable cloth modes out of the recorded frames.
    The run-up lets the flag settle before the first recorded frame.
    Returns the recorded points (frames, V, 3), the quads and the rest points.
    """
    i, j = np.meshgrid(np.arange(p.cols), np.arange(p.rows))  # row j counts up the pole
    rest = np.stack([i * p.spacing, p.top - (p.rows - 1 - j) * p.spacing, 0 * i], -1)
    rest = rest.reshape(-1, 3).astype(np.float64)
    quads = grid_faces(p.rows, p.cols)  # u = +X, v = +Y: normals face +Z
    a, b, k = cloth_springs(p)
    length = np.linalg.norm(rest[b] - rest[a], axis=1)
    c = 2 * p.damping * np.sqrt(k)
    pinned = rest[:, 0] == 0.0
    free = (~pinned).astype(np.float64)
    structural = k == p.stretch
    limited = (
        a[structural],
        b[structural],
        length[structural],
        flat_ends(a[structural], b[structural]),
    )
    vertices = len(rest)
    ends = flat_ends(a, b)
    incidence = np.zeros((vertices, len(quads)))
    np.put_along_axis(incidence.T, quads, 1.0, axis=1)
    gravity = np.array([0.0, -9.81, 0.0])

    times = sample_times(frames, fps, settle, substeps)
    dt = times[1] - times[0]
    x, v = rest.copy(), np.zeros_like(rest)
    recorded = []
    first = len(times) - (frames - 1) * substeps - 1
    for step, t in enumerate(times):
        if step >= first - 3 * substeps:  # every substep, with a margin for the filter
            recorded.append(x.copy())
        # Springs: Hooke plus damping of the stretching speed, scattered onto both ends.
        d = x[b] - x[a]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        u = d / dist[:, None]
        closing = np.einsum("ij,ij->i", v[b] - v[a], u)
        f = ((k * (dist - length) + c * closing)[:, None] * u).ravel()
        springs = np.bincount(ends, np.concatenate([f, -f]), minlength=3 * vertices)
        # Air: pressure across the cloth (the flapping comes from this) plus skin friction
        # along it, from the wind relative to each vertex.
        p4 = x[quads]
        n = incidence @ np.cross(p4[:, 2] - p4[:, 0], p4[:, 3] - p4[:, 1])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        relative = wind.velocity(t, x, p.wind_speed, p.gustiness) - v
        across = np.einsum("ij,ij->i", relative, n)[:, None] * n
        air = p.drag_normal * across + p.drag_tangent * (relative - across)
        acc = springs.reshape(-1, 3) + gravity + air - p.air_damping * v
        acc[pinned] = 0.0
        v += dt * acc
        # Strain limiting moves positions; the velocity follows, as in position-based dynamics.
        moved = x + dt * v
        for _ in range(2):
            moved += limit_strain(moved, *limited, free, p)
        v = (moved - x) / dt
        x = moved
    # Low-pass before keeping one substep per frame: flapping faster than the frame rate
    # would otherwise alias into frame-to-frame jitter.
    fine = gaussian_filter1d(np.stack(recorded), 0.6 * substeps, axis=0, mode="nearest")
    start = 3 * substeps
    return fine[start::substeps][:frames], quads, rest


def make_flag(
    name: str, p: ClothParams, *, frames: int, fps: float, seed: int, color: tuple
) -> Clip:
    wind = Wind(np.random.default_rng(seed), clip_seconds=(frames - 1) / fps)
    points, quads, rest = simulate_flag(p, frames, fps, wind)
    st = np.stack(
        [rest[:, 0] / rest[:, 0].max(), (rest[:, 1] - rest[:, 1].min()) / np.ptp(rest[:, 1])], -1
    )
    times = np.arange(frames) / fps
    return Clip(
        name=name,
        points=points,
        faces=[quads],
        st=st,
        features=wind.feature(times),
        color=color,
        normals=quad_normals(points, quads),
        double_sided=True,
        settings={"orientation": "alignToFlow"},
    )


# ---------------------------------------------------------------------------- meadow: plants


@dataclass
class Gusts:
    """A gusty wind in the horizontal X-Y plane (Z up): a calm base with smooth gust pulses
    at irregular times, normalized so the strongest moment has strength 1."""

    rng: np.random.Generator
    start: float
    end: float

    def __post_init__(self) -> None:
        centers = [self.start - 1.0]
        while centers[-1] < self.end + 2.0:
            centers.append(centers[-1] + self.rng.uniform(1.0, 2.2))
        self.centers = np.array(centers)
        self.heights = self.rng.uniform(0.35, 0.8, len(centers))
        self.widths = self.rng.uniform(0.35, 0.7, len(centers))
        self.phase = self.rng.uniform(0, 2 * np.pi, 2)
        grid = np.linspace(self.start, self.end, 4000)
        self.scale = 1.0 / self._raw(grid).max()

    def _raw(self, t: np.ndarray) -> np.ndarray:
        pulses = np.exp(-(((t[..., None] - self.centers) / self.widths) ** 2)) @ self.heights
        return 0.18 + 0.05 * np.sin(2 * np.pi * t / 4.0 + self.phase[0]) + pulses

    def strength(self, t: np.ndarray) -> np.ndarray:
        return np.minimum(self._raw(t) * self.scale, 1.0)

    def direction(self, t: np.ndarray) -> np.ndarray:
        angle = np.radians(20) * np.sin(2 * np.pi * t / 6.5 + self.phase[1]) + np.radians(
            8
        ) * np.sin(2 * np.pi * t / 2.1)
        return np.stack([np.cos(angle), np.sin(angle)], -1)

    def feature(self, t: np.ndarray) -> np.ndarray:
        flow = self.strength(t)[..., None] * self.direction(t)
        return np.concatenate([flow, np.zeros_like(flow[..., :1])], -1)


@dataclass
class Chain:
    """A bendable part (blade, stem, leaf): a polyline of levels from its base, with its own
    spring (frequency, damping) so parts answer the same gust with different timing."""

    rest_dirs: np.ndarray  # (levels - 1, 3) unit directions of the segments at rest
    seg_len: np.ndarray  # (levels - 1,)
    gain: float  # tip bend (radians) at wind strength 1
    hz: float  # natural frequency
    zeta: float  # damping ratio
    power: float = 1.6  # bend angle grows as (arc length)^power: the tip bends most
    flutter: float = 0.15  # small own oscillation, relative to gain
    lag: float = 0.0  # seconds the gust takes to reach this part


def respond(chains: list[Chain], gusts: Gusts, times: np.ndarray, rng) -> np.ndarray:
    """Tip bend vectors (steps, chains, 2) of damped springs driven by the gusts.

    phi'' = w^2 (drive - phi) - 2 zeta w phi', integrated with symplectic Euler; drive is the
    wind at the part (delayed by its lag) times its gain, plus a small flutter of its own.
    """
    gain = np.array([c.gain for c in chains])
    omega = 2 * np.pi * np.array([c.hz for c in chains])
    zeta = np.array([c.zeta for c in chains])
    lag = np.array([c.lag for c in chains])
    flutter = np.array([c.flutter for c in chains])
    late = times[:, None] - lag
    strength = gusts.strength(late)
    wind = strength[..., None] * gusts.direction(late)
    f_hz = rng.uniform(1.2, 2.6, (len(chains), 2))
    f_phase = rng.uniform(0, 2 * np.pi, (len(chains), 2))
    wobble = np.sin(2 * np.pi * f_hz * times[:, None, None] + f_phase)
    drive = gain[:, None] * (wind + (flutter * (0.3 + strength))[..., None] * wobble)
    dt = times[1] - times[0]
    phi, vel = drive[0].copy(), np.zeros_like(drive[0])
    out = np.empty_like(drive)
    for s in range(len(times)):
        vel += dt * (
            omega[:, None] ** 2 * (drive[s] - phi) - 2 * zeta[:, None] * omega[:, None] * vel
        )
        phi += dt * vel
        out[s] = phi
    return out


def bend_chain(chain: Chain, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose a chain for tip bends phi (T, 2): each segment turns towards phi by
    |phi| * sigma^power about the horizontal axis z x phi. Returns level centres (T, L, 3)
    relative to the base and the rotation at each level (T, L, 3, 3)."""
    levels = len(chain.seg_len) + 1
    sigma = np.linspace(0, 1, levels)
    mid = 0.5 * (sigma[1:] + sigma[:-1])
    axis = np.stack([-phi[:, 1], phi[:, 0], np.zeros(len(phi))], -1)
    rot_level = rotation_matrices(sigma[:, None] ** chain.power * axis[:, None])
    rot_mid = rotation_matrices(mid[:, None] ** chain.power * axis[:, None])
    segments = chain.seg_len[:, None] * np.einsum("tlij,lj->tli", rot_mid, chain.rest_dirs)
    centers = np.concatenate([np.zeros((len(phi), 1, 3)), np.cumsum(segments, axis=1)], 1)
    return centers, rot_level


def arched_dirs(levels: int, azimuth: float, lean0: float, lean1: float) -> np.ndarray:
    """Segment directions of a part leaning out from vertical by lean0 at its base to lean1
    at its tip (radians), in the vertical plane at azimuth."""
    sigma = (np.arange(levels - 1) + 0.5) / (levels - 1)
    lean = lean0 + (lean1 - lean0) * sigma
    return np.stack(
        [np.sin(lean) * np.cos(azimuth), np.sin(lean) * np.sin(azimuth), np.cos(lean)], -1
    )


def ribbon_offsets(dirs: np.ndarray, azimuth: float, half_width: np.ndarray, crease: float):
    """Left, middle and right cross-section offsets (levels, 3, 3) of a flat part (blade,
    leaf) whose width is horizontal and across its azimuth; the middle sits out by a crease."""
    side = np.array([-np.sin(azimuth), np.cos(azimuth), 0.0])
    level_dirs = np.concatenate([dirs[:1], 0.5 * (dirs[1:] + dirs[:-1]), dirs[-1:]])
    normal = np.cross(side, level_dirs)
    w = half_width[:, None] * side
    return np.stack([-w, crease * half_width[:, None] * normal, w], 1)


def ribbon_mesh(centers, rot, offsets, start: int):
    """Vertices (T, 3 * (L - 1) + 1, 3) and faces of a ribbon whose last level is a point."""
    rows = apply(rot[:, :-1], offsets[:-1])  # (T, L-1, 3, 3)
    body = (centers[:, :-1, None] + rows).reshape(len(centers), -1, 3)
    verts = np.concatenate([body, centers[:, -1:]], 1)
    n = offsets.shape[0] - 1
    tip = start + 3 * n
    faces = [grid_faces(n, 3, start), np.array([[tip - 3, tip - 2, tip], [tip - 2, tip - 1, tip]])]
    return verts, faces


def ribbon_st(levels: int) -> np.ndarray:
    v = np.repeat(np.linspace(0, 1, levels)[:-1], 3)
    u = np.tile([0.0, 0.5, 1.0], levels - 1)
    return np.concatenate([np.stack([u, v], -1), [[0.5, 1.0]]])


def make_grass(frames: int, fps: float, gusts: Gusts, seed: int) -> Clip:
    """A tuft of blades, each with its own height, lean, stiffness and wind lag."""
    rng = np.random.default_rng(seed)
    blades, levels = 7, 12
    azimuths = np.linspace(0, 2 * np.pi, blades, endpoint=False) + rng.uniform(-0.3, 0.3, blades)
    heights = rng.uniform(25, 42, blades)
    bases = 2.5 * np.stack([np.cos(azimuths), np.sin(azimuths), np.zeros(blades)], -1)
    chains = []
    for b in range(blades):
        dirs = arched_dirs(levels, azimuths[b], rng.uniform(0.1, 0.3), rng.uniform(0.5, 0.9))
        chains.append(
            Chain(
                rest_dirs=dirs,
                seg_len=np.full(levels - 1, heights[b] / (levels - 1)),
                gain=rng.uniform(0.9, 1.2),
                hz=rng.uniform(0.8, 2.4),
                zeta=rng.uniform(0.1, 0.3),
                power=rng.uniform(1.4, 2.0),
                flutter=rng.uniform(0.2, 0.4),
                lag=rng.uniform(0.0, 0.4),
            )
        )
    times = sample_times(frames, fps, settle=4.0, substeps=8)
    phi = respond(chains, gusts, times, rng)[-(frames - 1) * 8 - 1 :: 8]
    parts, faces, st = [], [], []
    sigma = np.linspace(0, 1, levels)
    for b, chain in enumerate(chains):
        centers, rot = bend_chain(chain, phi[:, b])
        half = 0.6 * (1 - 0.85 * sigma**1.5)
        offsets = ribbon_offsets(chain.rest_dirs, azimuths[b], half, crease=0.25)
        verts, f = ribbon_mesh(centers + bases[b], rot, offsets, sum(p.shape[1] for p in parts))
        parts.append(verts)
        faces += f
        st.append(ribbon_st(levels))
    return Clip(
        name="GrassTuft",
        points=np.concatenate(parts, 1),
        faces=faces,
        st=np.concatenate(st),
        features=gusts.feature(np.arange(frames) / fps),
        color=(0.28, 0.55, 0.18),
        double_sided=True,
        settings={"orientation": "alignToFlow"},
    )


def make_flower(frames: int, fps: float, gusts: Gusts, seed: int) -> Clip:
    """A stem (a tube) with two leaves and a flower head; stem, leaves and head each have
    their own spring, and leaves and head ride on the stem's pose."""
    rng = np.random.default_rng(seed)
    stem_levels, ring, leaf_levels = 16, 6, 9
    stem = Chain(
        rest_dirs=arched_dirs(stem_levels, 0.4, 0.02, 0.18),
        seg_len=np.full(stem_levels - 1, 55.0 / (stem_levels - 1)),
        gain=0.55,
        hz=0.9,
        zeta=0.18,
        power=1.3,
        flutter=0.1,
    )
    # Leaves: (stem level they grow from, azimuth, natural frequency).
    leaf_specs = ((3, 2.0, 2.4), (6, -1.3, 2.9))
    leaves = [
        Chain(
            rest_dirs=arched_dirs(leaf_levels, az, 0.9, 1.9),
            seg_len=np.full(leaf_levels - 1, 18.0 / (leaf_levels - 1)),
            gain=0.35,
            hz=hz,
            zeta=0.3,
            power=1.2,
            flutter=0.25,
            lag=0.05,
        )
        for _, az, hz in leaf_specs
    ]
    # The head only needs a spring of its own (it nods on the stem's tip); no segments.
    head = Chain(
        rest_dirs=np.array([[0.0, 0.0, 1.0]]),
        seg_len=np.array([1.0]),
        gain=0.3,
        hz=3.2,
        zeta=0.22,
        power=1.0,
        flutter=0.3,
    )
    chains = [stem, *leaves, head]
    times = sample_times(frames, fps, settle=4.0, substeps=8)
    phi = respond(chains, gusts, times, rng)[-(frames - 1) * 8 - 1 :: 8]

    stem_c, stem_r = bend_chain(stem, phi[:, 0])
    sigma = np.linspace(0, 1, stem_levels)
    angle = 2 * np.pi * np.arange(ring) / ring
    radius = 0.45 - 0.2 * sigma
    tube = radius[:, None, None] * np.stack([np.cos(angle), np.sin(angle), 0 * angle], -1)
    parts = [(stem_c[:, :, None] + apply(stem_r, tube)).reshape(frames, -1, 3)]
    faces = [grid_faces(stem_levels, ring, 0, wrap=True)]
    u, v = np.meshgrid(np.arange(ring) / ring, sigma)
    st = [np.stack([u.ravel(), v.ravel()], -1)]

    for n, (leaf, (at, az, _)) in enumerate(zip(leaves, leaf_specs, strict=True)):
        centers, rot = bend_chain(leaf, phi[:, 1 + n])
        lsig = np.linspace(0, 1, leaf_levels)
        half = 1.4 * np.sin(np.pi * np.clip(lsig, 0.08, 1)) ** 0.7 + 0.1
        offsets = ribbon_offsets(leaf.rest_dirs, az, half, crease=0.2)
        local, f = ribbon_mesh(centers, rot, offsets, sum(p.shape[1] for p in parts))
        parts.append(stem_c[:, at, None] + apply(stem_r[:, at], local))
        faces += f
        st.append(ribbon_st(leaf_levels))

    # Head: a centre, an inner ring and a petal ring whose radius alternates (petal tips).
    petals = 10
    a_in = 2 * np.pi * np.arange(petals) / petals
    a_out = 2 * np.pi * np.arange(2 * petals) / (2 * petals)
    r_out = np.where(np.arange(2 * petals) % 2 == 0, 5.5, 3.8)
    disc = np.concatenate(
        [
            [[0.0, 0.0, 0.8]],
            np.stack([1.4 * np.cos(a_in), 1.4 * np.sin(a_in), np.full(petals, 0.6)], -1),
            np.stack([r_out * np.cos(a_out), r_out * np.sin(a_out), 0.3 + 0.04 * r_out], -1),
        ]
    )
    nod = rotation_matrices(np.stack([-phi[:, 3, 1], phi[:, 3, 0], 0 * phi[:, 3, 0]], -1))
    start = sum(p.shape[1] for p in parts)
    parts.append(stem_c[:, -1, None] + apply(stem_r[:, -1] @ nod, disc))
    # A kite per petal (centre-side vertex, its flanks and its tip) and a triangle between
    # neighbouring petals, all counter-clockwise seen from above.
    inner = np.arange(petals) + start + 1
    outer = np.arange(2 * petals) + start + 1 + petals
    flank = np.roll(outer[1::2], 1)
    kites = np.stack([inner, flank, outer[0::2], outer[1::2]], -1)
    gaps = np.stack([inner, outer[1::2], np.roll(inner, -1)], -1)
    faces += [fan_faces(start, inner), kites, gaps]
    xy = disc[:, :2] / 11.0 + 0.5
    st.append(xy)
    return Clip(
        name="Flower",
        points=np.concatenate(parts, 1),
        faces=faces,
        st=np.concatenate(st),
        features=gusts.feature(np.arange(frames) / fps),
        color=(0.35, 0.6, 0.2),
        double_sided=True,
        settings={"orientation": "alignToFlow"},
    )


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


@dataclass(frozen=True)
class Units:
    """A stage's up axis, metres per unit and frame rate (time codes per second)."""

    up: str  # "Y" or "Z"
    meters: float
    fps: float


def set_stage_metadata(stage: Usd.Stage, units: Units, end: int, doc: str) -> None:
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if units.up == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, units.meters)
    stage.SetTimeCodesPerSecond(units.fps)
    stage.SetFramesPerSecond(units.fps)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(end)
    stage.GetRootLayer().documentation = doc


def write_template(stage: Usd.Stage, path: str, clip: Clip) -> None:
    """One template mesh: constant topology and UVs, points (and normals) at time codes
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
    if clip.normals is not None:
        normals_attr = mesh.CreateNormalsAttr()
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        for frame, value in enumerate(clip.normals.astype(np.float32), start=1):
            normals_attr.Set(Vt.Vec3fArray.FromNumpy(value), Usd.TimeCode(frame))
    primvars = UsdGeom.PrimvarsAPI(mesh)
    st = primvars.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray.FromNumpy(clip.st.astype(np.float32)))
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
    """templates.usdc: the templates under /Templates (its default prim)."""
    stage = Usd.Stage.CreateNew(str(folder / "templates.usdc"))
    end = max(c.frames for c in clips)
    set_stage_metadata(stage, units, end, "Motion templates: one sample of points per time code.")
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


def fresh_folder(name: str) -> Path:
    folder = OUT / name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    return folder


# ---------------------------------------------------------------------------- the stages


def flag_field() -> list[Clip]:
    units, scene_frames = Units("Y", 1.0, 24.0), 480
    clips = [
        make_flag(
            "FlagA",
            ClothParams(cols=24, rows=14, spacing=0.065, top=2.4),
            frames=288,
            fps=units.fps,
            seed=11,
            color=(0.75, 0.12, 0.1),
        ),
        make_flag(  # smaller, heavier and stiffer: it answers the same wind differently
            "FlagB",
            ClothParams(cols=20, rows=12, spacing=0.065, top=2.1, drag_normal=4.5, bend=0.04),
            frames=288,
            fps=units.fps,
            seed=12,
            color=(0.1, 0.25, 0.7),
        ),
    ]
    folder = fresh_folder("flag_field")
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
    units, frames, scene_frames = Units("Z", 0.01, 30.0), 300, 300
    # Both plants feel the same gusts, so their features agree frame by frame.
    gusts = Gusts(np.random.default_rng(21), start=-4.0, end=(frames - 1) / units.fps)
    clips = [
        make_grass(frames, units.fps, gusts, seed=22),
        make_flower(frames, units.fps, gusts, seed=23),
    ]
    folder = fresh_folder("meadow")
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
    folder = fresh_folder("bird")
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
            print(
                f"{name}/{clip.name}: {clip.frames} frames, {clip.points.shape[1]} vertices, "
                f"acceleration max/median {peak / median:.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
