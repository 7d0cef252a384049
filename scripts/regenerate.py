"""Regenerate every measured number, figure and video the repository shows.

    python scripts/regenerate.py            # everything (a few minutes on 2 cores)
    python scripts/regenerate.py --no-bench # skip the benchmark reference run
    python scripts/regenerate.py --bench-only  # only the benchmark reference and its section
    python scripts/regenerate.py --tune     # only the tuned gains (then regenerate the rest)

This script alone writes the committed results: every ``irp6`` command writes under
``runs/``, and the steps below copy what the repository shows out of it (each copy
atomic). Steps, each through the project's own commands:

1. ``irp6 report --out runs/report``: REPRODUCTION.md, the runs' ``compare.json`` and the
   "Beyond the paper" study; copied: ``REPRODUCTION.md``, ``videos/figures/beyond.png``;
2. ``irp6 compare --scenario paper --plots --video --out runs/paper``; copied: the four
   videos into ``videos/``, the figures into ``videos/figures/``, and an animated GIF of
   ``compare.mp4`` for the README;
3. ``irp6 robustness --scenario paper`` with both parameter sets: runs/robustness*/;
4. ``irp6 leaderboard`` (the full sweep): runs/leaderboard/, its figure copied to
   videos/figures/leaderboard.png (``--leaderboard-only``: this step and its section alone);
5. ``irp6 bench``: runs/bench_reference.json, copied to docs/ (the committed reference run);
6. the generated sections of README.md and docs/*.md (:func:`irp6_mj.studies.docs.update_docs`).

``--tune`` runs ``irp6 tune --out runs/tune/tuned.json`` and copies it over the package's
``irp6_mj/control/tuned.json`` (the ``tuned`` parameter set); the other steps use it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def irp6(*args: str, ok: tuple[int, ...] = (0,)) -> None:
    """Run ``irp6 args``; an exit status outside ``ok`` stops the regeneration."""
    cmd = [sys.executable, "-m", "irp6_mj.cli", *args]
    print("+ irp6 " + " ".join(args), flush=True)
    code = subprocess.run(cmd, cwd=ROOT).returncode
    if code not in ok:
        raise SystemExit(f"irp6 {args[0]} exited with status {code}")


def install(src: Path, dst: Path) -> None:
    """Copy ``src`` (under runs/) onto the committed ``dst`` atomically (a temporary name beside it, renamed)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.regenerate-tmp")
    try:
        shutil.copyfile(src, tmp)
        tmp.replace(dst)
    finally:
        tmp.unlink(missing_ok=True)


def make_gif(mp4: Path, gif: Path, width: int = 720, fps: float = 10.0) -> None:
    """A small looping GIF of ``mp4`` (every n-th frame, downscaled) for the README."""
    import imageio.v3 as iio
    import numpy as np
    from PIL import Image

    frames = iio.imread(mp4, plugin="FFMPEG", index=None)  # (T, H, W, 3)
    src_fps = float(iio.immeta(mp4, plugin="FFMPEG")["fps"])
    step = max(1, round(src_fps / fps))
    images = []
    for f in frames[::step]:
        img = Image.fromarray(np.asarray(f))
        h = round(img.height * width / img.width)
        # 256 colours by octree: the arm stays orange beside the red of a crossed limit
        images.append(img.resize((width, h), Image.LANCZOS).quantize(colors=256, method=Image.Quantize.FASTOCTREE))
    tmp = gif.with_name(f".{gif.stem}.regenerate-tmp.gif")
    try:
        images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(1000 * step / src_fps), loop=0)
        tmp.replace(gif)
    finally:
        tmp.unlink(missing_ok=True)


def leaderboard() -> None:
    """The full leaderboard into runs/leaderboard, figure to videos/figures/.

    It resumes from the runs saved there only where their records check: a record's key
    digests the package source and model files, so a run of other code is run again.
    """
    irp6("leaderboard", "--out", "runs/leaderboard")
    for png in sorted((ROOT / "runs" / "leaderboard").glob("leaderboard*.png")):  # the summary and each task's curves
        install(png, ROOT / "videos" / "figures" / png.name)


def bench() -> None:
    """The benchmark reference run into runs/, copied to docs/bench_reference.json (exit 1, a target missed, is
    recorded, not fatal)."""
    irp6("bench", "--json", "runs/bench_reference.json", "--table", "runs/bench.md", ok=(0, 1))
    install(ROOT / "runs" / "bench_reference.json", ROOT / "docs" / "bench_reference.json")


def tune() -> None:
    """The systematic gain search into runs/tune/, copied over the package's tuned set."""
    irp6("tune", "--scenario", "paper", "--out", "runs/tune/tuned.json")
    install(ROOT / "runs" / "tune" / "tuned.json", ROOT / "irp6_mj" / "control" / "tuned.json")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-bench", action="store_true", help="keep the committed benchmark reference")
    parser.add_argument("--leaderboard-only", action="store_true",
                        help="only run the leaderboard and regenerate its section")  # fmt: skip
    parser.add_argument("--bench-only", action="store_true",
                        help="only run the benchmark reference and regenerate its section")  # fmt: skip
    parser.add_argument("--tune", action="store_true",
                        help="only rerun the gain search and replace irp6_mj/control/tuned.json")  # fmt: skip
    args = parser.parse_args()
    from irp6_mj.studies.docs import leaderboard_section, performance_section, update_docs

    if args.tune:
        tune()
        print("replaced irp6_mj/control/tuned.json; run scripts/regenerate.py for the numbers that depend on it")
        return 0
    if args.bench_only:  # the other sections read records under runs/ that only the whole regeneration makes
        bench()
        update_docs(sections={"performance": performance_section})
        print("updated the performance section")
        return 0
    if args.leaderboard_only:
        leaderboard()
        update_docs(sections={"leaderboard": leaderboard_section})
        print("updated the leaderboard section")
        return 0
    videos, figures = ROOT / "videos", ROOT / "videos" / "figures"
    irp6("report", "--out", "runs/report")
    install(ROOT / "runs" / "report" / "REPRODUCTION.md", ROOT / "REPRODUCTION.md")
    install(ROOT / "runs" / "report" / "beyond" / "beyond.png", figures / "beyond.png")
    irp6("compare", "--scenario", "paper", "--plots", "--video", "--out", "runs/paper")
    for mp4 in sorted((ROOT / "runs" / "paper" / "videos").glob("*.mp4")):
        install(mp4, videos / mp4.name)
    for png in sorted((ROOT / "runs" / "paper").glob("*.png")):
        install(png, figures / png.name)
    make_gif(videos / "compare.mp4", videos / "compare.gif")
    irp6("robustness", "--scenario", "paper", "--out", "runs/robustness")
    install(ROOT / "runs" / "robustness" / "robustness.png", figures / "robustness.png")
    irp6("robustness", "--scenario", "paper", "--params", "tuned", "--out", "runs/robustness-tuned")
    install(ROOT / "runs" / "robustness-tuned" / "robustness.png", figures / "robustness-tuned.png")
    leaderboard()
    if not args.no_bench:
        bench()
    update_docs()
    print("updated README.md and docs/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
