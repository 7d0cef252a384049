"""``python -m irp6_mj.cli``: the ``irp6`` command."""

import sys

from irp6_mj.cli import main

if __name__ == "__main__":  # not when a spawned child process (the figures of compare) imports it
    sys.exit(main())
