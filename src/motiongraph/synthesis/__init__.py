"""Synthesis: plans walks on the motion graphs and plays them back into points (pure numpy)."""
