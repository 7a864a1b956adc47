"""Pictures of outputs: the software renderer, preview images and the HTML report."""
