"""`motiongraph validate`: every problem at once, and the same verdict as compose.

The malformed stages below are the kinds a user authors by mistake: wrong types, ranges,
targets, topology, references, paths and scene values. For each, validate exits 1 and
names the problem, and compose (with warnings as errors) stops with exactly validate's first
line, writes nothing and leaves the input as it was.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest
from authoring import author_attribute, author_relationship, file_hashes
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from stages import define_flight, make_stage

from motiongraph.cli import main
from motiongraph.compose.validate import validate_stage
from motiongraph.usd.contract import MAX_COORDINATE

T = Sdf.ValueTypeNames
SHEET = "/Templates/Sheet"
SAMPLES = Path(__file__).resolve().parent.parent / "sample_stages"
SAMPLE_STAGES = sorted(SAMPLES.glob("*/*.usda"))


def edited(folder: Path, edit: Callable[[Usd.Stage], None], flight: bool = False) -> Path:
    """The test stage (with a flight path when asked), edited with the Usd API and saved."""
    file = make_stage(folder)
    stage = Usd.Stage.Open(str(file))
    if flight:
        define_flight(stage, 60, 0.5)
    edit(stage)
    stage.Save()
    return file


def attribute(prim: str, name: str, type_name, values: dict, uniform: bool = False):
    """A build: the test stage with one attribute authored through Sdf."""

    def build(folder: Path) -> Path:
        file = edited(folder, lambda stage: None, flight=prim == "/World/Flight")
        author_attribute(file, prim, name, type_name, values, uniform)
        return file

    return build


def relationship(prim: str, name: str, targets: list[str]):
    def build(folder: Path) -> Path:
        file = make_stage(folder)
        author_relationship(file, prim, name, targets)
        return file

    return build


def usd_edit(edit: Callable[[Usd.Stage], None], flight: bool = False):
    return lambda folder: edited(folder, edit, flight)


def _set(prim: str, name: str, value, time=None):
    def edit(stage: Usd.Stage) -> None:
        attr = stage.GetPrimAtPath(prim).GetAttribute(name)
        attr.Set(value) if time is None else attr.Set(value, time)

    return edit


def _reference_missing(folder: Path) -> Path:
    file = make_stage(folder)
    layer = Sdf.Layer.FindOrOpen(str(file))
    layer.GetPrimAtPath("/World/Ground").referenceList.Prepend(Sdf.Reference("./gone.usda"))
    layer.Save()
    return file


def _no_templates(folder: Path) -> Path:
    file = folder / "empty.usda"
    stage = Usd.Stage.CreateNew(str(file))
    UsdGeom.Xform.Define(stage, "/World")
    stage.Save()
    return file


def _shrink_points(stage: Usd.Stage) -> None:
    points = stage.GetPrimAtPath("/Templates/Sheet").GetAttribute("points")
    points.Set(points.Get(5)[:-1], 5)


# (id, build, what the first problem says)
MALFORMED = [
    # types, variability, kinds
    (
        "feature-float",
        attribute(SHEET, "motionGraph:feature", T.Float, {1: 0.5, 20: 0.3}),
        "is authored as float",
    ),
    (
        "feature-array",
        attribute(SHEET, "motionGraph:feature", T.Float3Array, {1: Vt.Vec3fArray([(0.1, 0, 0)])}),
        "its type must be vector3f",
    ),
    (
        "window-sampled",
        attribute(SHEET, "motionGraph:window", T.Int, {1: 2, 5: 3}),
        "is time-sampled (2 samples); it is uniform",
    ),
    (
        "counts-scalar",
        attribute("/World/Scatter", "motionGraph:counts", T.Int, {None: 4}),
        "its type must be int[]",
    ),
    (
        "radius-rel",
        relationship("/World/Wind", "motionGraph:radius", ["/World"]),
        "is authored as a relationship",
    ),
    (
        "region-attribute",
        attribute("/World/Scatter", "motionGraph:region", T.String, {None: "/World/Ground"}),
        "it must be a relationship",
    ),
    (
        "indices-float",
        attribute(
            "/World/Ground", "faceVertexIndices", T.FloatArray, {None: Vt.FloatArray([0, 1, 2, 3])}
        ),
        "its type must be int[]",
    ),
    # ranges
    (
        "scene-seed",
        usd_edit(_set("/World/Scene", "motionGraph:seed", -3)),
        "-3 is not valid; it must be an int >= 0",
    ),
    (
        "scene-frames-1",
        usd_edit(_set("/World/Scene", "motionGraph:frames", 1)),
        "1 is not valid; it must be 0 or an int >= 2",
    ),
    (
        "weight-inf",
        usd_edit(_set("/World/Scene", "motionGraph:constraintWeight", float("inf"))),
        "inf is not valid",
    ),
    (
        "points-huge",
        usd_edit(
            lambda stage: (
                stage.GetPrimAtPath(SHEET)
                .GetAttribute("points")
                .Set(Vt.Vec3fArray([(3e38, 0, 0)] * 40), 7)
            )
        ),
        f"within ±{MAX_COORDINATE:g} stage units",
    ),
    (
        "force-nan",
        usd_edit(_set("/World/Wind", "motionGraph:force", Gf.Vec3f(float("nan"), 0, 0), 10)),
        "not finite",
    ),
    (
        "scale-huge",
        usd_edit(_set("/World/Scatter", "motionGraph:scaleRange", Gf.Vec2f(1, 1e6))),
        "0 < min <= max <= 10000",
    ),
    (
        "count-huge",
        usd_edit(_set("/World/Scatter", "motionGraph:counts", Vt.IntArray([10**9]))),
        "has a count above 100000",
    ),
    # targets
    (
        "templates-missing",
        usd_edit(
            lambda stage: (
                stage.GetPrimAtPath("/World/Scatter")
                .GetRelationship("motionGraph:templates")
                .SetTargets(["/Nope"])
            )
        ),
        "which does not exist",
    ),
    (
        "curve-not-curves",
        usd_edit(
            lambda stage: (
                stage.GetPrimAtPath("/World/Flight")
                .GetRelationship("motionGraph:curve")
                .SetTargets(["/World/Ground"])
            ),
            flight=True,
        ),
        "it must be a BasisCurves prim",
    ),
    # topology
    (
        "index-out-of-range",
        usd_edit(_set(SHEET, "faceVertexIndices", Vt.IntArray([0, 1, 2, 99] * 28))),
        "indices must lie in [0, 39]",
    ),
    ("point-count-changes", usd_edit(_shrink_points), "the count must stay constant"),
    # transforms
    (
        "arrow-at-nan",
        usd_edit(_set("/World/Wind", "xformOp:translate", Gf.Vec3d(float("nan"), 0, 0))),
        "/World/Wind.xformOp:translate: is not finite",
    ),
    (
        "arrow-far-away",
        usd_edit(_set("/World/Wind", "xformOp:translate", Gf.Vec3d(1e300, 0, 0))),
        "its world-space origin lies beyond",
    ),
    (
        "translate-string",
        attribute("/World/Wind", "xformOp:translate", T.String, {None: "x"}),
        "is authored as string, which is not a value a translate op takes",
    ),
    (
        "op-order-missing-op",
        usd_edit(_set("/World/Wind", "xformOpOrder", Vt.TokenArray(["xformOp:translate:gone"]))),
        "/World/Wind.xformOpOrder: is not valid",
    ),
    (
        "region-scaled-huge",
        usd_edit(
            lambda stage: (
                UsdGeom.Xformable(stage.GetPrimAtPath("/World/Ground"))
                .AddScaleOp()
                .Set(Gf.Vec3f(1e30, 1, 1e30))
            )
        ),
        "its world-space points lie beyond",
    ),
    # references
    ("missing-reference", _reference_missing, "gone.usda"),
    # paths
    (
        "speed-above-1",
        usd_edit(_set("/World/Flight", "motionGraph:speed", 1.5, 30), flight=True),
        "1.5 at time 30 is outside [0, 1]",
    ),
    (
        "route-length-0",
        usd_edit(
            lambda stage: (
                stage.GetPrimAtPath("/World/Route")
                .GetAttribute("points")
                .Set([(1, 1, 1), (1, 1, 1)])
            ),
            flight=True,
        ),
        "has length 0",
    ),
    # scene values
    (
        "two-scenes",
        usd_edit(lambda stage: stage.DefinePrim("/World/Scene2", "MotionGraphScene")),
        "at most one is valid",
    ),
    (
        "rate-zero",
        usd_edit(lambda stage: stage.SetTimeCodesPerSecond(0)),
        "timeCodesPerSecond 0 is not valid",
    ),
    ("up-x", usd_edit(lambda stage: stage.SetMetadata("upAxis", "X")), "'Y' or 'Z'"),
    (
        "one-frame-range",
        usd_edit(
            lambda stage: (
                _set("/World/Scene", "motionGraph:frames", 0)(stage),
                stage.SetEndTimeCode(1),
            )
        ),
        "gives an output of 1 frames",
    ),
    (
        "region-full",
        usd_edit(_set("/World/Scatter", "motionGraph:counts", Vt.IntArray([5000]))),
        "the region holds only",
    ),
    (
        "no-instances",
        usd_edit(_set("/World/Scatter", "motionGraph:counts", Vt.IntArray([0]))),
        "places no instances",
    ),
    ("no-templates", _no_templates, "has no motion templates"),
]


def one_error_line(capfd) -> str:
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("motiongraph: error: ")
    return lines[0].removeprefix("motiongraph: error: ")


@pytest.mark.parametrize(
    ("build", "expected"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED]
)
def test_validate_agrees_with_compose(tmp_path, capfd, build, expected):
    inputs = tmp_path / "in"
    inputs.mkdir()
    file = build(inputs)
    before = file_hashes(inputs)
    result = validate_stage(file)
    assert not result.valid
    first = str(result.problems[0])
    assert expected in first

    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status = main(["compose", str(file), "-o", str(tmp_path / "out" / "o.usda"), "-q"])
    assert status == 1
    assert one_error_line(capfd).startswith(first)
    assert not (tmp_path / "out").exists()
    assert file_hashes(inputs) == before

    assert main(["validate", str(file)]) == 1
    out, _ = capfd.readouterr()
    assert out.splitlines()[0] == f"error: {first}"


def test_three_independent_problems_are_all_reported(tmp_path, capfd):
    def edit(stage: Usd.Stage) -> None:
        stage.GetPrimAtPath("/World/Wind").GetAttribute("motionGraph:radius").Set(-1.0)
        stage.GetPrimAtPath("/World/Scene").GetAttribute("motionGraph:seed").Set(-3)
        scatter = stage.GetPrimAtPath("/World/Scatter")
        scatter.GetAttribute("motionGraph:scaleRange").Set(Gf.Vec2f(2, 1))

    file = edited(tmp_path, edit)
    capfd.readouterr()
    assert main(["validate", str(file)]) == 1
    out, err = capfd.readouterr()
    errors = [line for line in out.splitlines() if line.startswith("error: ")]
    assert errors == [
        "error: /World/Wind.motionGraph:radius: -1 is not valid; it must be 0 or a finite "
        "number from 1e-06 to 1e+12",
        "error: /World/Scatter.motionGraph:scaleRange: (2, 1) is not a valid range; it needs "
        "0 < min <= max <= 10000",
        "error: /World/Scene.motionGraph:seed: -3 is not valid; it must be an int >= 0",
    ]
    assert out.splitlines()[-1].startswith(f"{file}: 3 problems; compose would stop")
    assert err == ""

    # compose names the first and says there are more
    assert main(["compose", str(file), "-o", str(tmp_path / "o.usda"), "-q"]) == 1
    assert one_error_line(capfd).endswith("(and 2 more problems: motiongraph validate lists all)")


def test_a_scatter_counts_problem_shows_beside_its_templates_problems(tmp_path, capfd):
    """A scatter's counts are checked against its templates in the same pass as the
    templates' own properties, not once those are fixed."""

    def edit(stage: Usd.Stage) -> None:
        sheet = stage.GetPrimAtPath(SHEET)
        sheet.GetAttribute("motionGraph:vertexGroups").Set(-1)
        sheet.GetAttribute("motionGraph:orientation").Set("sideways")
        scatter = stage.GetPrimAtPath("/World/Scatter")
        scatter.GetAttribute("motionGraph:counts").Set(Vt.IntArray([4, 4]))

    file = edited(tmp_path, edit)
    problems = validate_stage(file).problems
    assert [(p.prim, p.property) for p in problems] == [
        (SHEET, "motionGraph:vertexGroups"),
        (SHEET, "motionGraph:orientation"),
        ("/World/Scatter", "motionGraph:counts"),
    ]
    capfd.readouterr()
    assert main(["validate", str(file)]) == 1
    out = capfd.readouterr().out
    assert [line for line in out.splitlines() if line.startswith("error: ")] == [
        f"error: {SHEET}.motionGraph:vertexGroups: -1 is not valid; it must be an int >= 0",
        f"error: {SHEET}.motionGraph:orientation: 'sideways' is not a valid token; valid: "
        "'fixed', 'alignToFlow', 'followFlow'",
        "error: /World/Scatter.motionGraph:counts: has 2 entries but motionGraph:templates has "
        "1 target; give one count per template",
    ]
    assert out.splitlines()[-1].startswith(f"{file}: 3 problems; compose would stop")


def test_a_broken_template_is_one_problem_not_a_cascade(tmp_path):
    file = make_stage(tmp_path)
    author_attribute(file, "/Templates/Sheet", "motionGraph:window", T.Float, {None: 2.0})
    problems = validate_stage(file).problems
    assert [str(p) for p in problems] == [
        f"/Templates/Sheet.motionGraph:window: is authored as float in @{file}@; its type must "
        "be int"
    ]
    assert (problems[0].prim, problems[0].property) == ("/Templates/Sheet", "motionGraph:window")


@pytest.mark.parametrize("stage", SAMPLE_STAGES, ids=[s.stem for s in SAMPLE_STAGES])
def test_every_sample_stage_validates(stage, capfd):
    assert SAMPLE_STAGES, "no sample stages found"
    result = validate_stage(stage)
    assert result.problems == []
    assert result.usd_validators  # this usd-core has UsdValidation
    assert [f for f in result.usd if f.severity == "error"] == []
    capfd.readouterr()
    assert main(["validate", str(stage)]) == 0
    out, err = capfd.readouterr()
    assert out.splitlines()[-1].startswith(f"{stage}: valid: composes")
    assert err == ""


def test_a_valid_stage_composes_and_usd_findings_do_not_fail_it(tmp_path, capfd):
    file = edited(tmp_path, lambda stage: None, flight=True)  # no defaultPrim, no units
    result = validate_stage(file)
    assert result.valid
    assert "usdValidation:StageMetadataChecker" in {f.validator for f in result.usd}
    capfd.readouterr()
    assert main(["validate", "--json", str(file)]) == 0
    report = json.loads(capfd.readouterr().out)
    assert report["valid"] is True and report["problems"] == []
    assert any("defaultPrim" in f["message"] for f in report["usdValidation"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["compose", str(file), "-o", str(tmp_path / "o.usda"), "-q"]) == 0


def test_json_lists_every_problem_with_prim_and_property(tmp_path, capfd):
    file = edited(
        tmp_path,
        lambda stage: (
            _set("/World/Scene", "motionGraph:seed", -3)(stage),
            _set("/Templates/Sheet", "motionGraph:window", 0)(stage),
        ),
    )
    capfd.readouterr()
    assert main(["validate", "--json", str(file)]) == 1
    report = json.loads(capfd.readouterr().out)
    assert report["valid"] is False
    assert [(p["prim"], p["property"]) for p in report["problems"]] == [
        ("/Templates/Sheet", "motionGraph:window"),
        ("/World/Scene", "motionGraph:seed"),
    ]


def test_a_file_that_is_not_usd_is_one_problem(tmp_path, capfd):
    file = tmp_path / "garbage.usda"
    file.write_text("this is not USD {{{\n")
    capfd.readouterr()
    assert main(["validate", str(file)]) == 1
    out, err = capfd.readouterr()
    assert out.splitlines()[0].startswith(f"error: {file}: cannot be read as USD")
    assert "Traceback" not in out + err


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        (["--seed", "-5"], "The 'seed' parameter must be an int >= 0 and <= 2147483647. Got -5"),
        (["--seed", "99999999999999999999"], "Got 99999999999999999999 instead"),
        (["--frames", "1"], "The 'frames' parameter must be an int >= 2 and <= 100000. Got 1"),
        (["--frames", "0"], "Got 0 instead"),
    ],
    ids=["negative-seed", "huge-seed", "one-frame", "zero-frames"],
)
def test_simple_options_are_one_line(tmp_path, capfd, option, expected):
    file = make_stage(tmp_path)
    capfd.readouterr()
    assert main(["compose", str(file), "-o", str(tmp_path / "o.usda"), "-q", *option]) == 1
    assert expected in one_error_line(capfd)
    assert not (tmp_path / "o.usda").exists()
