"""Figures about stages and outputs: inspect (of an analysis) and evaluate (of an output)."""
