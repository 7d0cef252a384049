"""``irp6 beyond``: the MPC's linearisations and soft limits against tracking pressure."""

from __future__ import annotations

import argparse
from typing import Any


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 beyond`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.outputs import output_folder
    from irp6_mj.io import write_json, write_text

    with output_folder(args.out, command="irp6 beyond") as tmp:
        from irp6_mj.studies.beyond import run_beyond
        from irp6_mj.studies.beyond_output import beyond_markdown, plot_pressure

        data = run_beyond(quick=args.quick)
        plot_pressure(data, tmp / "beyond.png")
        write_text(tmp / "beyond.md", "\n".join(beyond_markdown(data, "beyond.png")) + "\n")
        write_json(tmp / "beyond.json", data)
    print(f"wrote {args.out}/: beyond.json, beyond.md and beyond.png")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 beyond`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    p = subparsers.add_parser("beyond", help="the MPC's linearisations and soft limits against tracking pressure",
                              description="Sweep T_ref for the MPC's three linearisations and both soft-limit "
                              "forms (and the hybrid), and run the robustness study by linearisation: "
                              "DIR/beyond.{json,md,png}.")  # fmt: skip
    p.add_argument("--out", default="runs/beyond", help="output folder, replaced whole (default runs/beyond)")
    p.add_argument("--quick", action="store_true", help="two T_ref values and no robustness study (a smoke test)")
    p.set_defaults(func=main)
    return p
