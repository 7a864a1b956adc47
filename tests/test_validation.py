"""OpenUSD's validators (pxr.UsdValidation, every registered validator) find nothing in the
outputs of compose and analyze that the input stage does not already have."""

from __future__ import annotations

import pytest
from pxr import Usd

from motiongraph.compose.analyze_stage import analyze_stage
from motiongraph.compose.compose_stage import compose_stage

UsdValidation = pytest.importorskip("pxr.UsdValidation")


def validation_errors(file) -> set[str]:
    """The identifiers of the errors (not warnings) the validators report on a stage."""
    stage = Usd.Stage.Open(str(file))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return {
        error.GetIdentifier()
        for error in errors
        if error.GetType() == UsdValidation.ValidationErrorType.Error
    }


@pytest.fixture(scope="module")
def outputs(tmp_path_factory, sample_stage):
    """The flag field (vertex groups, so subsets), its compose output and analysis layer."""
    file = sample_stage("flag_field")
    folder = tmp_path_factory.mktemp("validated")
    compose_stage(file, folder / "out.usda", frames=24)
    analyze_stage(file, folder / "analysis.usdc")
    return file, folder / "out.usda", folder / "analysis.usdc"


def test_the_input_has_no_errors(outputs):
    """(So that the checks below compare against a clean input.)"""
    stage_file, _, _ = outputs
    assert validation_errors(stage_file) == set()


@pytest.mark.parametrize("which", [1, 2], ids=["compose", "analyze"])
def test_an_output_adds_no_error(outputs, which):
    assert validation_errors(outputs[which]) - validation_errors(outputs[0]) == set()


def test_default_prims(outputs):
    """The analysis layer keeps the input's default prim (it is the input, annotated); the
    compose root names its own, MotionGraph, so a shot references it with no prim path."""

    def default_prim(file) -> str:
        stage = Usd.Stage.Open(str(file))
        return stage.GetRootLayer().defaultPrim

    stage_file, composed, analysis = outputs
    assert default_prim(stage_file) == "World"
    assert default_prim(analysis) == "World"
    assert default_prim(composed) == "MotionGraph"
