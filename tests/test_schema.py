"""The motionGraph schema plugin: registered on import, complete, and not stale."""

import subprocess
import sys
from pathlib import Path

import pytest
from pxr import Usd, UsdGeom

import motiongraph.usd

ROOT = Path(__file__).resolve().parent.parent
TYPES = ["MotionGraphForceArrow", "MotionGraphPath", "MotionGraphScatter", "MotionGraphScene"]


def test_committed_plugin_matches_schema_source():
    pytest.importorskip("jinja2")
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "gen_schema.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, (
        "src/motiongraph/schema/ is stale; regenerate it with `python scripts/gen_schema.py`\n"
        + result.stdout
        + result.stderr
    )


@pytest.mark.parametrize("type_name", TYPES)
def test_registry_knows_every_prim_type(type_name):
    assert Usd.SchemaRegistry().FindConcretePrimDefinition(type_name) is not None


def test_registry_knows_the_template_api():
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("MotionGraphTemplateAPI")
    assert definition is not None
    assert "motionGraph:feature" in definition.GetPropertyNames()


@pytest.mark.parametrize(
    ("type_name", "attribute", "fallback"),
    [
        ("MotionGraphForceArrow", "motionGraph:radius", 0.0),
        ("MotionGraphPath", "motionGraph:count", 1),
        ("MotionGraphPath", "motionGraph:speed", 0.5),
        ("MotionGraphPath", "motionGraph:loop", False),
        ("MotionGraphScatter", "motionGraph:seed", 0),
        ("MotionGraphScene", "motionGraph:frames", 0),
        ("MotionGraphScene", "motionGraph:constraintWeight", 1.0),
    ],
)
def test_unauthored_attributes_read_their_fallbacks(type_name, attribute, fallback):
    stage = Usd.Stage.CreateInMemory()
    prim = stage.DefinePrim("/P", type_name)
    value = prim.GetAttribute(attribute).Get()
    assert value == pytest.approx(fallback)
    assert not prim.GetAttribute(attribute).HasAuthoredValue()


def test_template_api_applies_to_a_mesh_with_fallbacks():
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/Flag").GetPrim()
    assert mesh.CanApplyAPI("MotionGraphTemplateAPI")
    mesh.ApplyAPI("MotionGraphTemplateAPI")
    assert mesh.HasAPI("MotionGraphTemplateAPI")
    assert mesh.GetAttribute("motionGraph:window").Get() == 1
    assert mesh.GetAttribute("motionGraph:motionType").Get() == "static"
    assert mesh.GetAttribute("motionGraph:orientation").Get() == "alignToFlow"
    assert tuple(mesh.GetAttribute("motionGraph:feature").Get()) == (0, 0, 0)


def test_template_api_does_not_apply_to_an_xform():
    stage = Usd.Stage.CreateInMemory()
    assert not UsdGeom.Xform.Define(stage, "/X").GetPrim().CanApplyAPI("MotionGraphTemplateAPI")


def test_every_property_has_documentation():
    source = Usd.Stage.Open(str(ROOT / "schemas" / "schema.usda"))
    for prim in source.GetPseudoRoot().GetChildren():
        if prim.GetName().startswith("MotionGraph"):
            for prop in prim.GetAuthoredProperties():
                assert prop.GetDocumentation(), f"{prop.GetPath()} has no doc"


def test_plugin_path_works_for_other_usd_applications(tmp_path):
    """A separate process that does not import motiongraph sees the schema through
    PXR_PLUGINPATH_NAME."""
    code = (
        "from pxr import Usd; import sys; "
        "sys.exit(0 if Usd.SchemaRegistry().FindConcretePrimDefinition("
        "'MotionGraphScene') else 3)"
    )
    env = {"PXR_PLUGINPATH_NAME": str(motiongraph.usd.PLUGIN_DIR), "PATH": ""}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True)
    assert result.returncode == 0, result.stderr


def test_registered_type_names_are_not_doubled():
    """Each schema's TfType is named as its prims' type, not MotionGraphMotionGraph..."""
    for name in [*TYPES, "MotionGraphTemplateAPI"]:
        assert Usd.SchemaRegistry.GetTypeFromSchemaTypeName(name).typeName == name


def test_tokens_name_the_registered_schema():
    from motiongraph.usd import tokens

    registry = Usd.SchemaRegistry()
    assert set(tokens.SCHEMA_TYPES) == {*TYPES, "MotionGraphTemplateAPI"}
    api = registry.FindAppliedAPIPrimDefinition(tokens.TEMPLATE_API)
    arrow = registry.FindConcretePrimDefinition(tokens.ARROW_TYPE)
    path = registry.FindConcretePrimDefinition(tokens.PATH_TYPE)
    assert tokens.FEATURE in api.GetPropertyNames()
    assert {tokens.FORCE, tokens.RADIUS} <= set(arrow.GetPropertyNames())
    assert tokens.CURVE in path.GetPropertyNames()
    assert all(name.startswith(tokens.NS) for name in api.GetPropertyNames())
