"""motiongraph: background crowds for OpenUSD by improved motion graphs.

Importing the package registers the motionGraph schema plugin with USD, so stages opened
afterwards know MotionGraphTemplateAPI, MotionGraphForceArrow and the other types.
"""

from motiongraph.usd.plugin import PLUGIN_DIR, register_schema

__version__ = "0.1.0"
CONTRACT_VERSION = 1

register_schema()

__all__ = ["CONTRACT_VERSION", "PLUGIN_DIR", "__version__", "register_schema"]
