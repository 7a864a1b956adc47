"""compose: the analysis of a stage's templates, compose's phases, edits and run state."""
