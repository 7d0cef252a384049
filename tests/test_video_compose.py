"""One camera and one rendering per run for a scenario's videos; the floor; SIGTERM during a render."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import numpy as np
import pytest

import irp6_mj.visual.video as video
from irp6_mj.model.params import KEYFRAMES
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import Scenario
from irp6_mj.visual.camera import camera_record
from irp6_mj.visual.floor import check_floor, floor_height
from irp6_mj.visual.renderer import FrameRenderer
from irp6_mj.visual.video import (
    SEPARATOR_PX,
    clip_times,
    compose_panels,
    render_compare,
    render_run,
    render_videos,
    scenario_camera,
)

W, H = 160, 120
SHORT = Scenario(
    name="short",
    q_start=KEYFRAMES["q_int"],
    q_goal=KEYFRAMES["q_g"],
    t_f=0.3,
    duration=0.3,
    description="the paper's move in 0.3 s, for video tests",
)


@pytest.fixture(scope="module")
def logs():
    return {name: run(name, SHORT).log for name in ("ctc-pd", "mpc")}


def test_scenario_videos_share_one_camera(model, logs, tmp_path):
    infos = render_videos(
        model, logs, {n: tmp_path / f"{n}.mp4" for n in logs}, compare_path=tmp_path / "compare.mp4", width=W, height=H
    )
    assert [i.path.name for i in infos] == ["ctc-pd.mp4", "mpc.mp4", "compare.mp4"]
    expected = camera_record(scenario_camera(model, logs, width=W, height=H))
    assert all(i.camera == expected for i in infos)
    assert (infos[-1].width, infos[-1].height) == (2 * W, H) and infos[-1].n_frames == infos[0].n_frames == 9
    # An explicit camera is used as given, by a single video and a side-by-side alike.
    cam = scenario_camera(model, {"ctc-pd": logs["ctc-pd"]}, width=W, height=H)
    one = render_run(model, logs["mpc"], tmp_path / "one.mp4", label="mpc", width=W, height=H, camera=cam)
    both = render_compare(model, logs, tmp_path / "both.mp4", width=W, height=H, camera=cam)
    assert one.camera == both.camera == camera_record(cam) != expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["both.mp4", "compare.mp4", "ctc-pd.mp4", "mpc.mp4", "one.mp4"]


def test_side_by_side_frame_is_the_single_frames_side_by_side(model, logs, tmp_path, monkeypatch):
    written: dict[str, list[np.ndarray]] = {}

    @contextmanager
    def capture(path, width, height, fps, *, crf):
        frames = written.setdefault(os.path.basename(path), [])
        yield lambda frame: frames.append(frame.copy())
        open(path, "wb").close()

    monkeypatch.setattr(video, "mp4_writer", capture)
    render_videos(
        model, logs, {n: tmp_path / f"{n}.mp4" for n in logs}, compare_path=tmp_path / "c.mp4", width=W, height=H
    )
    a, b, c = (np.array(written[n]) for n in ("ctc-pd.mp4", "mpc.mp4", "c.mp4"))
    assert a.shape == b.shape == (9, H, W, 3) and c.shape == (9, H, 2 * W, 3)
    np.testing.assert_array_equal(c[:, :, :W], a)
    np.testing.assert_array_equal(c[:, :, W + SEPARATOR_PX :], b[:, :, SEPARATOR_PX:])
    assert np.all(c[:, :, W : W + SEPARATOR_PX] == 255)
    for k in range(len(c)):
        np.testing.assert_array_equal(c[k], compose_panels([a[k], b[k]]))
    # The single frames are the frames a fresh renderer draws with the same camera, to the byte
    # (a fresh context's first frame, which may round a pixel differently, is drawn and discarded).
    times = clip_times(logs, 30)
    q, q_d = logs["mpc"].sample(times)
    with FrameRenderer(model, W, H, camera=scenario_camera(model, logs, width=W, height=H)) as fr:
        fresh = fr.render(q[4], q_d[4], label=video.display_name("mpc"), t=float(times[4]), goal=logs["mpc"].q_d[-1])
    np.testing.assert_array_equal(fresh, b[4])


def test_floor_is_opaque_and_the_arm_stays_above_it(model, logs):
    floor = model.geom("floor")
    assert floor_height(model) == 0.0
    assert floor.rgba[3] == 1.0 and model.mat_rgba[floor.matid[0]][3] == 1.0
    for log in logs.values():
        check = check_floor(model, np.vstack([log.q, log.q_d]))
        assert check is not None and not check.through_floor and check.clearance > 0
    down = [check_floor(model, np.array([[0, s * np.pi / 2, 0, 0, 0, 0]])) for s in (-1, 1)]
    low = min(down, key=lambda c: c.clearance)
    assert low.through_floor and low.clearance < -0.1


def test_sigterm_during_render_leaves_nothing_behind(tmp_path):
    out = tmp_path / "ctc-pd.mp4"
    proc = subprocess.Popen(
        [sys.executable, "-m", "irp6_mj.cli", "render", "--controller", "ctc-pd", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not any(tmp_path.iterdir()) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "render ended before a temporary file appeared"
        time.sleep(0.3)  # well inside the frames
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM
    assert "terminated" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
