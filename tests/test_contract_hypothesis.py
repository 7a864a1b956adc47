"""Property-based: any contract property authored with any type, shape or value (NaN,
infinity, huge, negative, empty) gives either a stage that reads, or one-line problems,
never another exception, a traceback or a numpy warning (warnings are errors here).

Most examples stop at reading (the library's validate path, on an in-memory copy of a
small sample-like stage); a few go through the whole command line, compose included.
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from authoring import author_values
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pxr import Gf, Sdf, Usd, Vt
from stages import define_flight, make_stage

from motiongraph.cli import main
from motiongraph.compose.validate import scene_problems
from motiongraph.core.errors import ContractError
from motiongraph.usd.contract import MAX_COORDINATE, MAX_SCALE, MAX_SPEED, MAX_WEIGHT, NS
from motiongraph.usd.read import read_stage, stage_problems

T = Sdf.ValueTypeNames

# Every property the contract has users author, on the prim of the test stage that has it,
# and the USD attributes read from templates, regions and routes.
PROPERTIES = [
    *(
        ("/Templates/Sheet", NS + name)
        for name in (
            "feature",
            "motionType",
            "vertexGroups",
            "components",
            "window",
            "orientation",
            "maxSpeed",
        )
    ),
    ("/Templates/Bird", NS + "maxSpeed"),
    ("/World/Wind", NS + "force"),
    ("/World/Wind", NS + "radius"),
    *(("/World/Flight", NS + name) for name in ("curve", "template", "count", "speed", "loop")),
    *(
        ("/World/Scatter", NS + name)
        for name in (
            "region",
            "templates",
            "counts",
            "seed",
            "scaleRange",
        )
    ),
    *(
        ("/World/Scene", NS + name)
        for name in (
            "frames",
            "constraintWeight",
            "transitionWeight",
            "seed",
        )
    ),
    ("/Templates/Sheet", "points"),
    ("/Templates/Sheet", "faceVertexCounts"),
    ("/Templates/Sheet", "faceVertexIndices"),
    ("/World/Ground", "points"),
    ("/World/Ground", "faceVertexIndices"),
    ("/World/Route", "points"),
    ("/World/Route", "curveVertexCounts"),
    ("/World/Wind", "xformOp:translate"),
    ("/World/Wind", "xformOpOrder"),
    ("/Templates/Sheet", "xformOp:translate"),
]

SPECIAL_FLOATS = [
    0.0,
    -0.0,
    -1.0,
    1e-30,
    1e-6,
    1.0,
    1.5,
    1e9,
    1e12,
    3e38,
    -3e38,
    math.inf,
    -math.inf,
    math.nan,
]
FLOAT32 = st.one_of(st.sampled_from(SPECIAL_FLOATS), st.floats(width=32))
DOUBLE = st.one_of(st.sampled_from([*SPECIAL_FLOATS, 1e300, -1e300]), st.floats())
INT = st.one_of(
    st.sampled_from([0, 1, 2, -1, -3, 100_000, 100_001, 10**9, 2**31 - 1, -(2**31)]),
    st.integers(-(2**31), 2**31 - 1),
)
VEC3 = st.tuples(FLOAT32, FLOAT32, FLOAT32)
TEXT = st.one_of(
    st.sampled_from(["static", "dynamic", "fixed", "alignToFlow", "followFlow", "", "x"]),
    st.text(max_size=8),
)

# value type -> a strategy of values Sdf accepts for it
VALUES = {
    T.Float: FLOAT32,
    T.Double: DOUBLE,
    T.Int: INT,
    T.Bool: st.booleans(),
    T.Token: TEXT,
    T.String: TEXT,
    T.Float2: st.tuples(FLOAT32, FLOAT32).map(lambda v: Gf.Vec2f(*v)),
    T.Vector3f: VEC3.map(lambda v: Gf.Vec3f(*v)),
    T.Float3: VEC3.map(lambda v: Gf.Vec3f(*v)),
    T.Double3: st.tuples(DOUBLE, DOUBLE, DOUBLE).map(lambda v: Gf.Vec3d(*v)),
    T.IntArray: st.lists(INT, max_size=6).map(Vt.IntArray),
    T.FloatArray: st.lists(FLOAT32, max_size=6).map(Vt.FloatArray),
    T.Float3Array: st.lists(VEC3, max_size=6).map(Vt.Vec3fArray),
    T.Point3fArray: st.lists(VEC3, max_size=6).map(Vt.Vec3fArray),
    T.TokenArray: st.lists(
        st.sampled_from(["xformOp:translate", "xformOp:scale", "xformOp:rotateY", "bad"]),
        max_size=3,
    ).map(Vt.TokenArray),
}
TIMES = st.one_of(st.integers(-5, 70).map(float), st.floats(-5, 70, allow_nan=False))


@st.composite
def authored(draw):
    """(prim, property, what to author): an attribute of some type with a default and/or
    time samples, or a relationship."""
    prim, name = draw(st.sampled_from(PROPERTIES))
    if draw(st.integers(0, 9)) == 0:
        targets = draw(
            st.lists(
                st.sampled_from(
                    [
                        "/World/Ground",
                        "/World/Route",
                        "/Templates/Sheet",
                        "/Templates/Bird",
                        "/Nope",
                    ]
                ),
                max_size=3,
            )
        )
        return prim, name, ("rel", targets)
    type_name = draw(st.sampled_from(list(VALUES)))
    values = {}
    if draw(st.booleans()):
        values[None] = draw(VALUES[type_name])
    for t in draw(st.lists(TIMES, max_size=3, unique=True)):
        values[t] = draw(VALUES[type_name])
    uniform = draw(st.booleans())
    return prim, name, ("attr", type_name, values, uniform)


@pytest.fixture(scope="module")
def base_layer(tmp_path_factory):
    folder = tmp_path_factory.mktemp("contract")
    file = make_stage(folder, frames=30)
    stage = Usd.Stage.Open(str(file))
    define_flight(stage, 30, 0.5)
    stage.Save()
    return Sdf.Layer.FindOrOpen(str(file))


def copy_of(layer: Sdf.Layer) -> Sdf.Layer:
    copy = Sdf.Layer.CreateAnonymous(".usda")
    copy.TransferContent(layer)
    return copy


def author(layer: Sdf.Layer, prim: str, name: str, what: tuple) -> None:
    spec = layer.GetPrimAtPath(prim)
    if name in spec.properties:
        spec.RemoveProperty(spec.properties[name])
    if what[0] == "rel":
        rel = Sdf.RelationshipSpec(spec, name)
        for target in what[1]:
            rel.targetPathList.Append(Sdf.Path(target))
        return
    _, type_name, values, uniform = what
    author_values(layer, spec, name, type_name, values, uniform)


def check_reading(stage: Usd.Stage) -> None:
    """validate's path and read_stage agree, and neither fails but with one-line problems."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        problems, data = stage_problems(stage)
        try:
            read_stage(stage)
            read_error = None
        except ContractError as error:
            read_error = str(error)
        if data is not None:
            problems += scene_problems(stage.GetRootLayer().identifier, data)
    assert (read_error is None) == (data is not None)
    if read_error is not None:
        assert read_error.startswith(str(problems[0]))
    for problem in problems:
        assert "\n" not in str(problem) and problem.message


# Derandomized, so that a run is repeatable; MOTIONGRAPH_EXAMPLES=5000 explores further.
EXAMPLES = int(os.environ.get("MOTIONGRAPH_EXAMPLES", "150"))
QUIET = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
SLOW = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=QUIET,
)


@SLOW
@given(authored())
def test_any_authored_property_reads_or_is_a_problem(base_layer, change):
    prim, name, what = change
    layer = copy_of(base_layer)
    author(layer, prim, name, what)
    check_reading(Usd.Stage.Open(layer))


@SLOW
@given(st.lists(authored(), min_size=2, max_size=4))
def test_several_broken_properties_each_read_or_are_problems(base_layer, changes):
    layer = copy_of(base_layer)
    for prim, name, what in changes:
        author(layer, prim, name, what)
    check_reading(Usd.Stage.Open(layer))


@settings(
    max_examples=6, deadline=None, derandomize=True, database=None, suppress_health_check=QUIET
)
@given(authored())
def test_the_command_line_composes_or_prints_one_line(base_layer, capfd, change):
    """The whole run, compose included: exit 0, or exit 1 with one line; no warning."""
    prim, name, what = change
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "scene.usda"
        layer = copy_of(base_layer)
        author(layer, prim, name, what)
        layer.Export(str(file))
        capfd.readouterr()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            status = main(["compose", str(file), "-o", str(Path(folder) / "out.usda"), "-q"])
        out, err = capfd.readouterr()
        assert status in (0, 1)
        assert "Traceback" not in out + err and "Warning" not in err
        if status == 1:
            assert len(err.splitlines()) == 1 and err.startswith("motiongraph: error: ")
            assert not (Path(folder) / "out.usda").exists()


@pytest.mark.parametrize(
    ("points_scale", "scale_range"),
    [(MAX_COORDINATE / 10, (1, 1)), (1, (MAX_SCALE / 2, MAX_SCALE))],
    ids=["largest-points", "largest-scale"],
)
def test_the_ends_of_the_valid_ranges_compose_without_warnings(
    base_layer, tmp_path, capfd, points_scale, scale_range
):
    """Template points near the largest valid coordinate, or the largest scale, with the
    largest weights and speed and a region and route at the coordinate limit: the
    arithmetic stays finite and quiet."""
    layer = copy_of(base_layer)
    stage = Usd.Stage.Open(layer)
    for path in ("/Templates/Sheet", "/Templates/Bird"):
        points = stage.GetPrimAtPath(path).GetAttribute("points")
        for t in points.GetTimeSamples():
            frame = np.asarray(points.Get(t), dtype=np.float64) * points_scale
            points.Set(Vt.Vec3fArray.FromNumpy(frame.astype(np.float32)), t)
    limit = MAX_COORDINATE
    ground = stage.GetPrimAtPath("/World/Ground").GetAttribute("points")
    corners = [(-limit, 0, -limit), (limit, 0, -limit), (limit, 0, limit), (-limit, 0, limit)]
    ground.Set(Vt.Vec3fArray([Gf.Vec3f(*c) for c in corners]))
    route = stage.GetPrimAtPath("/World/Route").GetAttribute("points")
    route.Set(Vt.Vec3fArray([Gf.Vec3f(-limit, 1, 0), Gf.Vec3f(limit, 1, 0)]))
    scatter = stage.GetPrimAtPath("/World/Scatter")
    scatter.GetAttribute(NS + "scaleRange").Set(Gf.Vec2f(*scale_range))
    scatter.GetAttribute(NS + "counts").Set(Vt.IntArray([2]))
    scene = stage.GetPrimAtPath("/World/Scene")
    scene.GetAttribute(NS + "constraintWeight").Set(MAX_WEIGHT)
    scene.GetAttribute(NS + "transitionWeight").Set(MAX_WEIGHT)
    scene.GetAttribute(NS + "frames").Set(24)
    stage.GetPrimAtPath("/Templates/Bird").GetAttribute(NS + "maxSpeed").Set(MAX_SPEED)
    file = tmp_path / "extremes.usda"
    layer.Export(str(file))
    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status = main(["compose", str(file), "-o", str(tmp_path / "out.usda"), "-q"])
    out, err = capfd.readouterr()
    assert (status, err) == (0, ""), err
