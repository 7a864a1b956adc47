"""`python -m motiongraph.cli`: the command line, as the console script runs it."""

from motiongraph.cli.main import run

run()
