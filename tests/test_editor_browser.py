"""`motiongraph edit` in a real browser: Debian's Chromium driven by Playwright (no browser
download), on the sample field of flags. The flags move; a drag on the ground keys a new
arrow in the edit layer and the crowd answers it; undo takes it away; Ctrl-C stops the
server in one line and STAGE is never written."""

from __future__ import annotations

import io
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf

SIZE = {"width": 800, "height": 600}
# The viewport's pixels left of the panel and below viser's software-rendering notice.
VIEW = (slice(160, 600), slice(0, 455))
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pixels(page) -> np.ndarray:
    from PIL import Image

    shot = Image.open(io.BytesIO(page.screenshot())).convert("RGB")
    return np.asarray(shot, dtype=np.int16)[VIEW]


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).max(axis=2) > 24).sum())


def _still(page) -> np.ndarray | None:
    """The view, once two screenshots half a second apart agree (software WebGL is slow to
    catch up under load); else None."""
    first = _pixels(page)
    time.sleep(0.5)
    return first if _changed(first, _pixels(page)) == 0 else None


def _wait(condition, what: str, timeout: float = 180.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        found = condition()
        if isinstance(found, np.ndarray) or found:
            return found
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


def _arrows(layer: Path) -> list[str]:
    found = Sdf.Layer.OpenAsAnonymous(str(layer))  # the file as it is now, not a cached copy
    return [
        str(spec.path)
        for spec in found.rootPrims
        for spec in _specs(spec)
        if spec.typeName == "MotionGraphForceArrow"
    ]


def _specs(spec):
    yield spec
    for child in spec.nameChildren:
        yield from _specs(child)


@pytest.fixture
def editor(sample_stage, tmp_path):
    stage = sample_stage("flag_field")
    original = stage.read_bytes()
    port = _free_port()
    command = shutil.which("motiongraph", path=str(Path(sys.executable).parent))
    layer = tmp_path / "edits.usda"
    server = subprocess.Popen(
        [
            command,
            "edit",
            str(stage),
            "--no-browser",
            "--port",
            str(port),
            "--frames",
            "48",
            "-o",
            str(tmp_path / "out.usda"),
            "--layer",
            str(layer),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    line = server.stdout.readline()
    assert f"http://127.0.0.1:{port}/" in line, line + server.stderr.read()
    yield f"http://127.0.0.1:{port}/", layer, server
    if server.poll() is None:
        server.kill()
    assert stage.read_bytes() == original


def test_the_editor_plays_the_field_and_keys_a_drawn_arrow(editor, chromium):
    if chromium is None:
        pytest.skip("no Chromium binary (.ci/run installs Debian's chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    url, layer, server = editor
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport=SIZE)
        page.goto(url)
        _wait(lambda: "wrote" in page.inner_text("body"), "the first compose")
        time.sleep(2.0)  # the instances' meshes arrive
        first = _pixels(page)
        time.sleep(1.0)
        assert _changed(first, _pixels(page)) > 100  # the flags move

        page.get_by_role("button", name="Pause").click()
        page.get_by_label("Show arrows and paths").uncheck()
        before = _wait(lambda: _still(page), "a still frame once paused", 30.0)
        page.get_by_label("Show arrows and paths").check()
        time.sleep(0.5)

        # The pen: press on the ground in front of the field and drag to the right.
        page.mouse.move(300, 380)
        page.mouse.down()
        for step in range(1, 11):
            page.mouse.move(300 + 8 * step, 380 - 3 * step)
            time.sleep(0.1)
        page.mouse.up()
        assert _wait(lambda: _arrows(layer), "the arrow in the edit layer") == [
            "/World/Arrows/Pen1"
        ]
        _wait(
            lambda: (
                "edited" in page.inner_text("body") and "recomposing" not in page.inner_text("body")
            ),
            "the recompose",
        )
        page.get_by_label("Show arrows and paths").uncheck()
        after = _wait(lambda: _still(page), "a still frame after the edit", 30.0)
        assert _changed(before, after) > 100  # the same frame, answering the arrow

        page.get_by_role("button", name="Undo").click()
        _wait(lambda: not _arrows(layer), "undo to take the arrow out of the layer")
        browser.close()
    server.send_signal(signal.SIGINT)
    assert server.wait(30) in (0, 130)
    said = server.stderr.read().strip().splitlines()
    assert said == [f"stopped editing; the edits are in {layer}"], said
