"""Registration of the codeless motionGraph schema plugin shipped inside the package."""

from __future__ import annotations

from pathlib import Path

from pxr import Plug

PLUGIN_DIR = Path(__file__).resolve().parent.parent / "schema"


def register_schema() -> None:
    """Register the plugin with USD; a second call is harmless.

    USD reads schema plugins when its schema registry is first used, so import motiongraph.usd
    before opening stages (or set PXR_PLUGINPATH_NAME to PLUGIN_DIR).
    """
    Plug.Registry().RegisterPlugins(str(PLUGIN_DIR / "plugInfo.json"))
