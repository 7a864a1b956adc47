"""Plain data and shared helpers: no pxr, imported by every layer above."""
