"""Regenerate every measured number, figure and video the repository shows.

    python scripts/regenerate.py            # everything (a few minutes on 2 cores)
    python scripts/regenerate.py --no-bench # skip the benchmark reference run
    python scripts/regenerate.py --bench-only  # only the benchmark reference and the README

Steps, each through the project's own commands:
1. ``irp6 report``: REPRODUCTION.md, runs/<scenario>-<params>/compare.json and the
   "Beyond the paper" study (runs/beyond/, its figure copied to videos/figures/);
2. ``irp6 compare --scenario paper --plots --video``: videos/*.mp4, the figures in
   videos/figures/, and an animated GIF of videos/compare.mp4 for the README;
3. ``irp6 robustness --scenario paper`` with both parameter sets: runs/robustness*/;
4. ``irp6 leaderboard`` (the full sweep): runs/leaderboard/, its figure copied to
   videos/figures/leaderboard.png (``--leaderboard-only``: this step and its README section alone);
5. ``irp6 bench``: docs/bench_reference.json (the committed reference run);
6. the generated sections of README.md (irp6_mj.studies.docs).
The tuned gains (irp6_mj/control/tuned.json) are regenerated separately by ``irp6 tune``.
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


def make_gif(mp4: Path, gif: Path, width: int = 480, fps: float = 10.0) -> None:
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
        images.append(img.resize((width, h), Image.LANCZOS).quantize(colors=128, method=Image.Quantize.MEDIANCUT))
    tmp = gif.with_suffix(".tmp.gif")
    images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(1000 * step / src_fps), loop=0)
    tmp.replace(gif)


def leaderboard() -> None:
    """The full leaderboard into runs/leaderboard, figure to videos/figures/.

    It resumes from the runs saved there only where their records check: a record's key
    digests the package source and model files, so a run of other code is run again.
    """
    irp6("leaderboard", "--out", "runs/leaderboard")
    figures = ROOT / "videos" / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    for png in sorted((ROOT / "runs" / "leaderboard").glob("leaderboard*.png")):  # the summary and each task's curves
        shutil.copy(png, figures / png.name)


def bench() -> None:
    """The benchmark reference run into docs/bench_reference.json (exit 1, a target missed, is recorded, not fatal)."""
    irp6("bench", "--json", "docs/bench_reference.json", "--table", "runs/bench.md", ok=(0, 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-bench", action="store_true", help="keep the committed benchmark reference")
    parser.add_argument("--leaderboard-only", action="store_true",
                        help="only run the leaderboard and regenerate its README section")  # fmt: skip
    parser.add_argument("--bench-only", action="store_true",
                        help="only run the benchmark reference and regenerate README.md from the records")  # fmt: skip
    args = parser.parse_args()
    if args.bench_only:
        bench()
        from irp6_mj.studies.docs import update_readme

        update_readme()
        print("updated README.md")
        return 0
    if args.leaderboard_only:
        leaderboard()
        from irp6_mj.studies.docs import leaderboard_section, update_readme

        update_readme(sections={"leaderboard": leaderboard_section})
        print("updated the leaderboard section of README.md")
        return 0
    irp6("report", "--out", "REPRODUCTION.md", "--runs", "runs")
    (ROOT / "videos" / "figures").mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "runs" / "beyond" / "beyond.png", ROOT / "videos" / "figures" / "beyond.png")
    irp6("compare", "--scenario", "paper", "--plots", "--video", "--video-dir", "videos", "--out", "runs/paper")
    figures = ROOT / "videos" / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    for png in (ROOT / "runs" / "paper").glob("*.png"):
        shutil.copy(png, figures / png.name)
    make_gif(ROOT / "videos" / "compare.mp4", ROOT / "videos" / "compare.gif")
    irp6("robustness", "--scenario", "paper", "--out", "runs/robustness")
    shutil.copy(ROOT / "runs" / "robustness" / "robustness.png", figures / "robustness.png")
    irp6("robustness", "--scenario", "paper", "--params", "tuned", "--out", "runs/robustness-tuned")
    shutil.copy(ROOT / "runs" / "robustness-tuned" / "robustness.png", figures / "robustness-tuned.png")
    leaderboard()
    if not args.no_bench:
        bench()
    from irp6_mj.studies.docs import update_readme

    update_readme()
    print("updated README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
