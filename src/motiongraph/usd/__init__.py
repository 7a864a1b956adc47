"""The only code that imports pxr: reading stages into plain data and writing layers.

Importing this package registers the motionGraph schema plugin, so stages opened afterwards
know MotionGraphTemplateAPI, MotionGraphForceArrow and the other types.
"""

from motiongraph.usd.plugin import PLUGIN_DIR, register_schema

register_schema()

__all__ = ["PLUGIN_DIR", "register_schema"]
