"""motiongraph: background crowds for OpenUSD by improved motion graphs.

Importing the package loads nothing of USD: the pure layers (core, analysis, scene,
synthesis) work without pxr. Importing motiongraph.usd (which every reader and writer does)
registers the motionGraph schema plugin with USD.
"""

__version__ = "0.1.0"
CONTRACT_VERSION = 1

__all__ = ["CONTRACT_VERSION", "__version__"]
