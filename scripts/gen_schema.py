"""Regenerate the motionGraph schema plugin from schemas/schema.usda.

    python scripts/gen_schema.py          # rewrite src/motiongraph/schema/
    python scripts/gen_schema.py --check  # exit 1 if the committed files are stale

usd-core ships the generator as pxr.Usd.usdGenSchema; it needs jinja2 (the dev extra).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "schemas" / "schema.usda"
TARGET = ROOT / "src" / "motiongraph" / "schema"
FILES = ("generatedSchema.usda", "plugInfo.json")

# A codeless plugin has no library; its resources sit beside plugInfo.json.
PLACEHOLDERS = {
    "@PLUG_INFO_LIBRARY_PATH@": "",
    "@PLUG_INFO_RESOURCE_PATH@": ".",
    "@PLUG_INFO_ROOT@": ".",
}


def generate() -> dict[str, str]:
    """Run usdGenSchema on the source schema and return the plugin files' texts."""
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", str(SOURCE), tmp],
            check=True,
            capture_output=True,
        )
        texts = {name: (Path(tmp) / name).read_text() for name in FILES}
    for key, value in PLACEHOLDERS.items():
        texts["plugInfo.json"] = texts["plugInfo.json"].replace(key, value)
    return texts


def stale_files() -> list[str]:
    """Names of the committed plugin files that differ from a fresh generation."""
    fresh = generate()
    return [
        name
        for name, text in fresh.items()
        if not (TARGET / name).exists() or (TARGET / name).read_text() != text
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report stale files")
    args = parser.parse_args()
    if args.check:
        stale = stale_files()
        for name in stale:
            print(f"stale: src/motiongraph/schema/{name}")
        return 1 if stale else 0
    TARGET.mkdir(parents=True, exist_ok=True)
    for name, text in generate().items():
        (TARGET / name).write_text(text)
        print(f"wrote src/motiongraph/schema/{name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
