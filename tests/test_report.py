"""`motiongraph report`: one self-contained HTML page, its images valid PNGs, checked in
headless Chromium when one is available (or can be installed)."""

import base64
import io
import re
import subprocess

import pytest
from PIL import Image

from motiongraph.cli import main
from motiongraph.viz.report import plot, report


@pytest.fixture(scope="module")
def made(composed_sheet, tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    summary = report(composed_sheet / "out.usda", folder / "report.html")
    return folder / "report.html", summary


def image_sources(text):
    return re.findall(r'<img\b[^>]*\bsrc="([^"]*)"', text)


def test_report_is_self_contained(made):
    file, summary = made
    assert file.exists() and summary["file"] == str(file)
    text = file.read_text(encoding="utf-8")
    sources = image_sources(text)
    assert len(sources) == summary["images"] > 0
    for source in sources:
        prefix = "data:image/png;base64,"
        assert source.startswith(prefix)
        picture = Image.open(io.BytesIO(base64.b64decode(source[len(prefix) :], validate=True)))
        assert picture.format == "PNG"
        picture.verify()
    # no external resources
    assert not re.search(r'\b(?:src|href)="(?!data:)', text)
    assert "<link" not in text
    # the evaluate table
    assert 'class="evaluate"' in text
    for title in ("pop frames", "coverage of the clip", "method", "loop", "one group"):
        assert title in text
    assert text.count("<script") == 1


def test_report_cli(composed_sheet, made, tmp_path, capsys):
    out = composed_sheet / "out.usda"
    target = tmp_path / "sub" / "page.html"
    assert main(["report", str(out), "-o", str(target)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote {target}:") and "images" in line
    assert target.exists()
    assert [p.name for p in target.parent.iterdir()] == ["page.html"]  # no temporary left


def test_report_errors(composed_sheet, made, tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing.usda"), "-o", str(tmp_path / "r.html")]) == 1
    out = composed_sheet / "out.usda"
    assert main(["report", str(out), "-o", str(tmp_path / "r.png")]) == 1
    assert "html" in capsys.readouterr().err


def test_plot_draws_lines_and_axes():
    image, (y0, y1) = plot([([0, 1, 2], [0.0, 1.0, float("nan")], (255, 0, 0))], size=(100, 50))
    assert image.shape == (50, 100, 3) and (y0, y1) == (0.0, 1.0)
    red = (image[..., 0] == 255) & (image[..., 1] == 0)
    assert red.sum() > 50  # the first segment, 2 pixels thick
    assert red[:, 75:].sum() == 0  # the NaN breaks the second one
    assert (image[8:27, 51] != 255).all()  # the left axis, right of the tick labels


def test_report_in_chromium(made, chromium, tmp_path):
    if chromium is None:
        pytest.skip("no Chromium binary (.ci/run installs Debian's chromium)")
    file = made[0]
    result = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--enable-logging=stderr",
            "--v=0",
            "--dump-dom",
            file.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    body = re.search(r"<body\b[^>]*>", result.stdout)
    assert body, result.stdout[:500]
    images = re.search(r'data-images="(\d+)"', body.group(0))
    total = re.search(r'data-total="(\d+)"', body.group(0))
    assert images and total, body.group(0)
    assert int(images.group(1)) == int(total.group(1)) == made[1]["images"] > 0
    errors = [
        line
        for line in result.stderr.splitlines()
        if ("Uncaught" in line or "ERROR:CONSOLE" in line) and file.name in line
    ]
    assert not errors, errors


def test_report_says_each_part_done(composed_sheet, tmp_path):
    said = []
    report(composed_sheet / "out.usda", tmp_path / "report.html", progress=said.append)
    parts = [line.split(":")[0] for line in said if line.startswith("report ")]
    assert parts == ["report of " + str(composed_sheet / "out.usda")] + [
        f"report {k}/4" for k in range(1, 5)
    ]
