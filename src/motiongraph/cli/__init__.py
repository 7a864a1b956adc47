"""The command line (`motiongraph`): one library call per command, and --watch."""

import sys

try:
    from motiongraph.cli.main import cli, main, run
except KeyboardInterrupt:  # Ctrl-C while click and the commands load: as at any later time
    sys.stderr.write("motiongraph: aborted\n")
    sys.exit(130)

__all__ = ["cli", "main", "run"]
