"""``python -m irp6_mj.cli``: the ``irp6`` command."""

import sys

from irp6_mj.cli import main

sys.exit(main())
