"""Off-screen rendering and mp4 videos: short, low-resolution clips of a real closed-loop run."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from irp6_mj.errors import ParameterError, RenderError
from irp6_mj.model.params import KEYFRAMES, PAPER
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import Scenario
from irp6_mj.studies.bench.render_speed import render_fps
from irp6_mj.visual.gl import make_renderer
from irp6_mj.visual.mp4 import write_mp4
from irp6_mj.visual.overlay import TINT_TOL, outside_limits
from irp6_mj.visual.renderer import FrameRenderer
from irp6_mj.visual.video import frame_times, render_compare, render_run

W, H = 160, 120  # low resolution keeps every clip well under a second of rendering
SHORT = Scenario(
    name="short",
    q_start=KEYFRAMES["q_int"],
    q_goal=KEYFRAMES["q_g"],
    t_f=0.5,
    duration=0.5,
    description="the paper's move in 0.5 s, for rendering tests",
)


@pytest.fixture(scope="module")
def log():
    return run("ctc-pd", SHORT).log


@pytest.fixture(scope="module")
def renderer(model, log):
    q, q_d = log.sample(frame_times(log.duration, 30))
    fr = FrameRenderer(model, W, H)
    fr.fit(np.vstack([q, q_d]))
    yield fr
    fr.close()


def _no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if ".tmp" in p.name]


# ------------------------------------------------------------------ time base
def test_frame_times_count_is_duration_times_fps():
    assert len(frame_times(0.5, 30)) == 15
    assert len(frame_times(3.0, 30)) == 90
    assert len(frame_times(1.0, 24)) == 24
    np.testing.assert_allclose(frame_times(0.5, 30)[:3], [0, 1 / 30, 2 / 30])


def test_sample_log_hits_samples_and_final_state(log):
    assert log.duration == pytest.approx(SHORT.duration, abs=1e-9)
    q, q_d = log.sample(log.t[[0, 7, 20]])
    np.testing.assert_allclose(q, log.q[[0, 7, 20]], atol=1e-12)
    np.testing.assert_allclose(q_d, log.q_d[[0, 7, 20]], atol=1e-12)
    q_end, _ = log.sample(np.array([log.duration, log.duration + 1.0]))
    np.testing.assert_allclose(q_end, np.vstack([log.q_final, log.q_final]), atol=1e-12)
    mid, _ = log.sample(np.array([0.5 * (log.t[3] + log.t[4])]))
    np.testing.assert_allclose(mid[0], 0.5 * (log.q[3] + log.q[4]), atol=1e-12)


# ------------------------------------------------------------------ camera (framing: tests/test_video_frames.py)
def test_unknown_camera_and_tiny_image_are_rejected(model):
    with pytest.raises(ParameterError, match="unknown camera 'nope'"):
        FrameRenderer(model, W, H, camera="nope")
    with pytest.raises(ParameterError, match="at least 8 x 8"):
        FrameRenderer(model, 4, 4)


def test_named_model_camera_renders(model):
    with FrameRenderer(model, W, H, camera="side") as fr:
        img = fr.render(KEYFRAMES["q_g"], None, overlay=False)
    assert img.shape == (H, W, 3) and img.std() > 5


# ------------------------------------------------------------------ frames
def test_frames_not_blank_and_change_while_moving(renderer, log):
    q, q_d = log.sample(np.array([0.1, 0.2, 0.3]))
    imgs = [renderer.render(q[i], q_d[i], label="CTC-PD", t=0.1 * (i + 1)) for i in range(3)]
    for img in imgs:
        assert img.shape == (H, W, 3) and img.dtype == np.uint8
        assert img.std() > 10, "frame is (nearly) uniform"
    for a, b in zip(imgs, imgs[1:], strict=False):
        changed = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 20
        assert changed.mean() > 0.005, "successive frames of a moving arm are the same"


def test_ghost_visible_where_poses_differ(renderer):
    q = KEYFRAMES["q_g"].copy()
    q_d = q + np.array([0.0, 0.25, 0.0, 0.6, 0.0, 0.0])
    plain = renderer.render(q, None, overlay=False).astype(int)
    with_ghost = renderer.render(q, q_d, overlay=False).astype(int)
    same_pose = renderer.render(q, q.copy(), overlay=False).astype(int)
    np.testing.assert_array_equal(same_pose, plain)  # q_d == q: no ghost drawn
    changed = np.abs(with_ghost - plain).max(axis=2) > 25
    assert changed.mean() > 0.01, f"ghost changed only {changed.mean():.4f} of the pixels"
    # The ghost tints towards its light blue: where it is drawn, blue rises relative to red.
    d = with_ghost - plain
    assert np.mean(d[changed][:, 2] - d[changed][:, 0]) > 10


def test_joint_outside_limit_is_tinted_red(renderer):
    q = KEYFRAMES["q_g"].copy()  # q_g(3) = -pi/2, below the Table 1 minimum of -25 deg
    assert outside_limits(q).tolist() == [False, False, True, False, False, False]
    q_in = np.clip(q, PAPER.q_min, PAPER.q_max)
    assert not outside_limits(q_in).any()
    near = q_in.copy()
    near[2] = PAPER.q_min[2] - 0.5 * TINT_TOL  # resting on the limit to the solver's accuracy
    assert not outside_limits(near).any()
    near[2] = PAPER.q_min[2] - 2 * TINT_TOL
    assert outside_limits(near).tolist() == [False, False, True, False, False, False]

    def red(img):
        img = img.astype(int)
        return np.mean((img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] < 60))

    tinted = renderer.render(q, None, overlay=False)
    untinted = renderer.render(q, None, overlay=False, highlight=False)
    assert red(tinted) > red(untinted) + 0.005


def test_overlay_is_drawn_top_left(renderer):
    q = KEYFRAMES["q_g"]
    bare = renderer.render(q, q, overlay=False).astype(int)
    text = renderer.render(q, q, label="CTC-PD", t=1.23).astype(int)
    diff = np.abs(text - bare).max(axis=2) > 40
    assert diff[: H // 5, : W // 2].mean() > 0.05
    assert diff[H // 2 : 3 * H // 4].mean() == 0  # between the header box and the footer


# ------------------------------------------------------------------ videos
def test_render_run_writes_decodable_h264(model, log, tmp_path):
    path = tmp_path / "clip.mp4"
    info = render_run(model, log, path, label="ctc-pd", fps=30, width=W, height=H)
    n = int(round(log.duration * 30))
    assert n == 15
    assert info.n_frames == n and (info.width, info.height) == (W, H)
    assert path.is_file() and info.size_bytes == path.stat().st_size > 1000
    assert _no_temp_files(tmp_path)
    frames = iio.imread(path, plugin="FFMPEG", index=None)
    assert frames.shape == (n, H, W, 3)
    meta = iio.immeta(path, plugin="FFMPEG")
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == pytest.approx(30)
    assert all(f.std() > 10 for f in frames)
    moving = [np.abs(frames[i + 1].astype(int) - frames[i].astype(int)).mean() for i in range(4)]
    assert min(moving) > 0.3  # the arm moves in the first frames, so they differ


def test_render_compare_panels_share_one_clock(model, log, tmp_path):
    short = run("computed-torque", SHORT).log
    # A run that stopped early (as on divergence) holds its last pose on the same time base.
    k = 20
    per_step = ("t", "q", "qd", "q_d", "qd_d", "tau_cmd", "tau", "compute_time", "qp_iterations")
    stopped = replace(short, **{f: getattr(short, f)[:k] for f in per_step}, q_final=short.q[k], qd_final=short.qd[k])
    path = tmp_path / "compare.mp4"
    info = render_compare(model, {"ctc-pd": log, "computed-torque": stopped}, path, fps=20, width=W, height=H)
    assert info.n_frames == 10 and (info.width, info.height) == (2 * W, H)
    frames = iio.imread(path, plugin="FFMPEG", index=None)
    assert frames.shape == (10, H, 2 * W, 3)
    # The stopped run's panel is frozen after its end (up to encoder noise).
    right = frames[:, :, W + 4 :].astype(int)
    assert np.abs(right[-1] - right[-2]).mean() < 1.5
    assert _no_temp_files(tmp_path)


def test_bad_video_arguments_raise(model, log, tmp_path):
    with pytest.raises(ParameterError, match="even"):
        render_run(model, log, tmp_path / "x.mp4", label="x", width=161, height=H)
    with pytest.raises(ParameterError, match="fps"):
        render_run(model, log, tmp_path / "x.mp4", label="x", fps=0, width=W, height=H)
    with pytest.raises(ParameterError, match="at least one log"):
        render_compare(model, {}, tmp_path / "x.mp4")
    assert not (tmp_path / "x.mp4").exists()


def test_failed_encode_leaves_no_file(tmp_path):
    def frames():
        for i in range(3):
            yield np.full((32, 32, 3), 40 * i, np.uint8)
        raise RuntimeError("renderer crashed")

    with pytest.raises(RuntimeError, match="crashed"):
        write_mp4(tmp_path / "broken.mp4", frames(), 10)
    assert list(tmp_path.iterdir()) == []


def test_progress_bar_only_when_asked_or_on_a_terminal(tmp_path, capsys):
    frames = [np.full((32, 32, 3), 10 * i, np.uint8) for i in range(5)]
    write_mp4(tmp_path / "quiet.mp4", frames, 10, total=5)  # stderr is captured: not a terminal
    assert capsys.readouterr().err == ""
    write_mp4(tmp_path / "loud.mp4", frames, 10, total=5, progress=True)
    assert "frame" in capsys.readouterr().err


def test_render_fps_measures_positive_throughput(model):
    fps = render_fps(model, 64, 48, n=3)
    assert np.isfinite(fps) and fps > 0


# ------------------------------------------------------------------ GL failures
def test_gl_failure_becomes_one_line_render_error(model, monkeypatch):
    def no_context(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error\nsecond line")

    monkeypatch.setattr(mujoco, "Renderer", no_context)
    with pytest.raises(RenderError) as exc:
        make_renderer(model, 64, 48)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "MUJOCO_GL=egl" in msg and "MUJOCO_GL=osmesa" in msg and "gladLoadGL error" in msg
    with pytest.raises(RenderError):
        FrameRenderer(model, 64, 48)


@pytest.mark.parametrize("value", ["glfw", "glx"])  # glx: MuJoCo's other name for GLFW
def test_real_backend_failure_is_reported_without_traceback_and_a_second_try_does_not_abort(value):
    """Without a display GLFW cannot make a context: one line naming the backend MuJoCo
    loaded and the ones to try, and a second attempt in the same process (which GLFW
    answers by aborting the process), even after MUJOCO_GL is set to the hint's egl, is
    the same error, saying it failed before, and the process goes on."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    env["MUJOCO_GL"] = value  # no display here: GLFW cannot make a context
    code = (
        "from irp6_mj.errors import RenderError\n"
        "from irp6_mj.visual.gl import check_gl\n"
        "import os\n"
        "for _ in range(2):  # the second after the hint's egl: MuJoCo keeps the backend it was imported with\n"
        "    try:\n        print('OK', check_gl())\n"
        "    except RenderError as e:\n        print('ERR', e)\n"
        "    os.environ['MUJOCO_GL'] = 'egl'\n"
        "print('END')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    if out.stdout.startswith("OK"):
        pytest.skip("GLFW found a display here")
    assert out.returncode == 0, out.stderr
    first, second, end = out.stdout.splitlines()
    assert first.startswith("ERR ") and "MuJoCo's glfw backend" in first and "MUJOCO_GL=egl" in first
    assert second.startswith(first) and "failed earlier in this process" in second and end == "END"
    assert "Traceback" not in out.stderr
