"""Shared fixtures: sample stages, a small composed output, and Chromium when installed.

Helpers that build stages (tests/stages.py) are plain functions; fixtures that several test
modules share live here, so no test module imports another."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from stages import make_stage

from motiongraph.compose.compose_stage import compose_stage

SAMPLES = Path(__file__).resolve().parent.parent / "sample_stages"


@pytest.fixture(autouse=True)
def analysis_cache(tmp_path_factory, monkeypatch) -> Path:
    """Each test its own, empty cache of analyses (compose/analysis_cache.py), never the
    user's: a test sees the analyses it made itself, as before the cache."""
    folder = tmp_path_factory.mktemp("cache")
    monkeypatch.setenv("MOTIONGRAPH_CACHE_DIR", str(folder))
    return folder


@pytest.fixture(scope="session")
def sample_stage():
    """The file of a sample stage by its folder's name (bird, flag_field, meadow). Tests
    only read it: outputs go elsewhere."""

    def file(name: str) -> Path:
        return SAMPLES / name / f"{name}.usda"

    return file


@pytest.fixture(scope="session")
def composed_sheet(tmp_path_factory) -> Path:
    """A folder holding out.usda: the small test stage (60 frames) composed with seed 5.
    Shared by the modules that measure or draw an output; copy it before changing it."""
    folder = tmp_path_factory.mktemp("composed")
    compose_stage(make_stage(folder, frames=60), folder / "out.usda", seed=5)
    return folder


@pytest.fixture(scope="session")
def chromium() -> str | None:
    """A headless Chromium binary, or None. Tests never install it: .ci/run does."""
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None
