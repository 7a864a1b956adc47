"""The command line (`motiongraph`): one library call per command, and --watch."""

from motiongraph.cli.main import cli, main, run

__all__ = ["cli", "main", "run"]
