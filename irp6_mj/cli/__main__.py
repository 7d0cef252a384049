"""``python -m irp6_mj.cli``: the ``irp6`` command."""

from irp6_mj.cli import console

if __name__ == "__main__":  # not when a spawned child process (the figures of compare) imports it
    console()
