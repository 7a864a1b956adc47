"""Make the README's pictures again, each with the commands its caption names.

    python scripts/make_pictures.py [--only flag_field|report|editor]

- docs/flag_field.png: `motiongraph compose` of the sample flag field, then `motiongraph
  preview ... --frame 240`.
- docs/report.png: the top of `motiongraph report` of the field composed with --frames 96,
  in headless Chromium.
- docs/editor.png: `motiongraph edit` on the field (--frames 96), in headless Chromium once
  its first compose is shown.

Chromium is Debian's (/usr/bin/chromium), driven by Playwright (the dev extra) for the
editor. Everything but the pictures goes to a temporary folder.
"""

from __future__ import annotations

import argparse
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / "sample_stages" / "flag_field" / "flag_field.usda"
DOCS = ROOT / "docs"
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def motiongraph(*args: str, **options) -> subprocess.Popen | None:
    command = [shutil.which("motiongraph", path=str(Path(sys.executable).parent)), *args]
    if options.pop("background", False):
        return subprocess.Popen(command, text=True, **options)
    subprocess.run(command, check=True, **options)
    return None


def flag_field(work: Path) -> None:
    motiongraph("compose", str(STAGE), "-o", "out/flag_field.usda", "-q", cwd=work)
    motiongraph(
        "preview",
        "out/flag_field.usda",
        "-o",
        str(DOCS / "flag_field.png"),
        "--frame",
        "240",
        cwd=work,
    )


def report(work: Path, chromium: str) -> None:
    motiongraph(
        "compose",
        str(STAGE),
        "-o",
        "out/flag_field.usda",
        "--frames",
        "96",
        "-q",
        "--fresh",
        cwd=work,
    )
    motiongraph("report", "out/flag_field.usda", "-o", "out/report.html", cwd=work)
    subprocess.run(
        [
            chromium,
            "--headless",
            *CHROMIUM_FLAGS,
            f"--user-data-dir={work / 'profile'}",
            "--window-size=1200,900",
            f"--screenshot={DOCS / 'report.png'}",
            (work / "out" / "report.html").as_uri(),
        ],
        check=True,
        capture_output=True,
    )


def editor(work: Path, chromium: str) -> None:
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = motiongraph(
        "edit",
        str(STAGE),
        "--no-browser",
        "--port",
        str(port),
        "--frames",
        "96",
        background=True,
        cwd=work,
        stdout=subprocess.PIPE,
    )
    try:
        server.stdout.readline()  # serving
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            page.goto(f"http://127.0.0.1:{port}/")
            end = time.monotonic() + 300
            while "wrote" not in page.inner_text("body") and time.monotonic() < end:
                time.sleep(0.5)
            page.get_by_role("button", name="Pause").click()
            for close in page.get_by_role("button").all():  # viser's software-WebGL notice
                if close.get_attribute("class") and "CloseButton" in close.get_attribute("class"):
                    close.click()
            time.sleep(2.0)
            page.screenshot(path=str(DOCS / "editor.png"))
            browser.close()
    finally:
        server.terminate()
        server.wait(30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["flag_field", "report", "editor"])
    args = parser.parse_args()
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    with tempfile.TemporaryDirectory() as folder:
        work = Path(folder)
        if args.only in (None, "flag_field"):
            flag_field(work)
        if args.only in (None, "report"):
            report(work, chromium)
        if args.only in (None, "editor"):
            editor(work, chromium)
    print(f"wrote the pictures in {DOCS}")


if __name__ == "__main__":
    main()
