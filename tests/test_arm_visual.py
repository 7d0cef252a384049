"""Plots, frames and videos of an arm that is not the IRp-6: one row, gauge and tint per
joint of the run's own arm (its names and ranges), no limit where a joint has none, and
the camera's heading from the arm's base joint."""

from __future__ import annotations

from dataclasses import fields

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from PIL import Image

from irp6_mj.errors import ParameterError
from irp6_mj.model.limits import IRP6_LIMITS, ArmLimits
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.visual.camera import arm_heading, fit_camera
from irp6_mj.visual.ghost import joint_geoms
from irp6_mj.visual.joints import ArmJoints, limits_of
from irp6_mj.visual.overlay import outside_limits
from irp6_mj.visual.plots import DPI, ROW_HEIGHT_IN, plot_compare, plot_run
from irp6_mj.visual.renderer import FrameRenderer
from irp6_mj.visual.video import render_videos

THREE_JOINT_XML = """<mujoco model="three">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="turn" axis="0 0 1" range="-0.5 0.5"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.04" rgba="0.9 0.6 0.2 1"/>
      <body name="l2" pos="0 0 0.3">
        <joint name="swing" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.035" rgba="0.9 0.6 0.2 1"/>
        <body name="l3" pos="0.3 0 0">
          <joint name="push" type="slide" axis="1 0 0" range="0 0.05"/>
          <geom type="box" pos="0.05 0 0" size="0.05 0.03 0.03" rgba="0.9 0.6 0.2 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="turn" ctrlrange="-20 20"/><motor joint="swing" ctrlrange="-15 15"/>
    <motor joint="push" ctrlrange="-50 50"/>
  </actuator>
</mujoco>
"""
"""A three-joint arm with geoms: a ranged swivel, a hinge without a range, a ranged slide."""


@pytest.fixture(scope="module")
def arm():
    model = mujoco.MjModel.from_xml_string(THREE_JOINT_XML)
    return model, ArmLimits.from_model(model)


def _log(limits: ArmLimits, q: np.ndarray, Ts: float = 0.01) -> RunLog:
    """A hand-made log of ``q`` (K, n), the reference the same, torques at half the limits."""
    K, n = q.shape
    tau = np.tile(0.5 * limits.torque_limit, (K, 1))
    data = dict(
        t=Ts * np.arange(K),
        q=q,
        qd=np.zeros_like(q),
        q_d=q,
        qd_d=np.zeros_like(q),
        tau_cmd=tau,
        tau=tau,
        compute_time=np.zeros(K),
        qp_iterations=np.zeros(K, int),
        q_final=q[-1],
        qd_final=np.zeros(n),
    )
    if "limits" in {f.name for f in fields(RunLog)}:
        data["limits"] = limits
    return RunLog(**data)


def _move(K: int = 12) -> np.ndarray:
    s = np.linspace(0.0, 1.0, K)[:, None]
    return np.hstack([0.8 * s, 2.5 * s, 0.1 * s])  # "swing" goes far, without a range


def test_joints_from_limits_are_the_runs_names_and_ranges(arm):
    """A run's joints are its limits' names and ranges, a slide shown as one (from the model);
    a joint without a range has infinite bounds and is never outside; only the IRp-6's
    ranges are called Table 1, and they give what the IRp-6 model gives."""
    model, limits = arm
    joints = ArmJoints.from_limits(limits, model)
    assert joints.names == ("turn", "swing", "push")
    assert joints.angular == (True, True, False)
    assert joints.limited.tolist() == [True, False, True]
    assert joints.source == "" and joints.limit_words == "its limit"
    assert joints.outside(np.array([0.6, 40.0, 0.01])).tolist() == [True, False, False]
    assert outside_limits(np.array([0.0, 40.0, 0.06]), limits=limits).tolist() == [False, False, True]
    from irp6_mj.model.mjcf import load_model

    irp6 = load_model()
    a, b = ArmJoints.from_limits(IRP6_LIMITS, irp6), ArmJoints.from_model(irp6)
    assert (a.names, a.source, a.angular) == (b.names, "Table 1", b.angular)
    assert np.array_equal(a.lower, b.lower) and np.array_equal(a.upper, b.upper)


def test_limits_of_prefers_the_given_then_the_logs(arm):
    """``limits_of`` takes the argument, else the log's own arm."""
    _, limits = arm
    log = _log(limits, _move())
    assert limits_of(log, IRP6_LIMITS) is IRP6_LIMITS
    if "limits" in {f.name for f in fields(RunLog)}:
        assert limits_of(log) is limits


def _row_red(path, n: int) -> list[float]:
    """Share of red pixels in the middle of each row of the position column (a)."""
    arr = np.asarray(Image.open(path).convert("RGB")).astype(int)
    H, W = arr.shape[:2]
    red = (arr[..., 0] > 180) & (arr[..., 1] < 90) & (arr[..., 2] < 90)
    top, bottom = int(0.06 * H), int(0.95 * H)  # below the titles, above the time axis
    step = (bottom - top) / n
    col = slice(int(0.08 * W), int(0.33 * W))
    return [float(red[int(top + (j + 0.1) * step) : int(top + (j + 0.9) * step), col].mean()) for j in range(n)]


def test_plot_has_one_named_row_per_joint_and_limits_only_where_ranged(arm, tmp_path):
    """An n-joint run's figure is n rows tall; the red range lines appear on the rows of
    joints with a range and not on the row of the joint without one; a log of another
    arm's width is refused."""
    _, limits = arm
    log = _log(limits, _move())
    path = plot_run(log, tmp_path / "run.png", limits=limits)
    with Image.open(path) as im:
        assert im.size == (13 * DPI, int(max(4.0, ROW_HEIGHT_IN * 3) * DPI))
    red = _row_red(path, 3)
    assert red[0] > 1e-3 and red[2] > 1e-3, red
    assert red[1] < 1e-4, red
    with pytest.raises(ParameterError, match=r"expected \(6,\)"):
        plot_run(log, tmp_path / "bad.png", limits=IRP6_LIMITS)
    with pytest.raises(ParameterError, match=r"log 'b' has joint vectors of shape \(3,\); expected \(6,\)"):
        plot_compare({"b": log}, tmp_path / "bad.png", limits=IRP6_LIMITS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.png"]


def test_tint_follows_the_runs_ranges(arm):
    """A joint beyond its range tints its links red; the joint without a range never does,
    however far it turns."""
    model, limits = arm
    joints = ArmJoints.from_limits(limits, model)
    assert joint_geoms(model, joints.names).tolist() == [-1, 0, 1, 2]

    def red(img):
        img = img.astype(int)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        return np.mean((r > 60) & (r > 2.5 * g) & (r > 2.5 * b))  # red, however lit

    with FrameRenderer(model, 160, 120, joints=joints) as fr:
        fr.fit(np.array([[0.9, 0.3, 0.02], [0.4, 3.0, 0.02]]))
        far = np.array([0.4, 3.0, 0.02])  # swing far round, no range: no tint
        assert red(fr.render(far, overlay=False)) == red(fr.render(far, overlay=False, highlight=False))
        out = np.array([0.9, 0.3, 0.02])  # turn beyond its range: its links go red
        assert red(fr.render(out, overlay=False)) > red(fr.render(out, overlay=False, highlight=False)) + 0.01


def test_video_of_a_three_joint_arm(arm, tmp_path):
    """A three-joint run renders to an mp4 of its frames; a log of the wrong width is refused."""
    model, limits = arm
    log = _log(limits, _move(), Ts=0.05)
    (info,) = render_videos(model, {"ctc-pd": log}, {"ctc-pd": tmp_path / "a.mp4"}, fps=10, width=96, height=80,
                            progress=False, limits=limits)  # fmt: skip
    assert info.n_frames == 6 and iio.imread(tmp_path / "a.mp4").shape[0] == 6
    with pytest.raises(ParameterError, match=r"6 joints \(j1.*got \[\(3,\)\]"):
        render_videos(model, {"x": _log(limits, _move())}, {"x": tmp_path / "b.mp4"}, limits=IRP6_LIMITS)
    assert not (tmp_path / "b.mp4").exists()


def test_heading_from_a_vertical_base_joint_only(arm):
    """The camera faces the arm's plane by joint 1 where it turns about the vertical (its
    sign the axis's) and holds azimuth 0 + offset otherwise."""
    model, _ = arm
    poses = np.array([[0.4, 0, 0], [0.6, 0, 0]])
    assert arm_heading(model, poses) == pytest.approx(np.degrees(0.5))
    flipped = mujoco.MjModel.from_xml_string(THREE_JOINT_XML.replace('axis="0 0 1"', 'axis="0 0 -1"'))
    assert arm_heading(flipped, poses) == pytest.approx(-np.degrees(0.5))
    tilted = mujoco.MjModel.from_xml_string(THREE_JOINT_XML.replace('axis="0 0 1"', 'axis="1 0 0"'))
    assert arm_heading(tilted, poses) == 0.0
    cam = fit_camera(model, _move())
    assert np.isfinite(cam.distance) and cam.distance > 0


def test_hybrid_is_named_without_the_irp6_split_on_another_arm():
    """The overlay's hybrid name carries the IRp-6's split (j1-3, j4-6) on the IRp-6 only."""
    from irp6_mj.visual.video import DISPLAY_NAMES, display_name

    assert display_name("hybrid") == DISPLAY_NAMES["hybrid"] and "j1-3" in display_name("hybrid")
    assert display_name("hybrid", irp6=False) == "Hybrid" and display_name("mpc", irp6=False) == "Linear MPC"


def test_viewer_card_of_another_arm_has_its_joints(arm):
    """The viewer on another arm (a stand-in handle, no display) shows the videos' card of
    that arm's joints: one gauge per joint, the hybrid without the IRp-6's split."""
    import tempfile
    from pathlib import Path

    from viewer_handle import ViewerHandle

    from irp6_mj.model.robots import load_robot
    from irp6_mj.simulation.stepping import Simulation
    from irp6_mj.visual.video import display_name
    from irp6_mj.visual.viewer import run_viewer
    from irp6_mj.visual.viewer_scene import viewer_card

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "three.xml"
        path.write_text(THREE_JOINT_XML)
        robot = load_robot(str(path))
    sim = Simulation.from_scenario(None, "hybrid", robot=robot, duration=0.1)
    made = []
    now = [0.0]

    def sleep(dt):
        now[0] += max(dt, 1e-3)

    run_viewer(sim, launcher=lambda m, d, key_callback: made.append(ViewerHandle(m, key_callback, 30, maxgeom=500, viewport=(640, 400))) or made[0],
               clock=lambda: now[0], sleep=sleep, status=None)  # fmt: skip
    _, img = made[0].images[-1]
    q = sim.loop.data.qpos.copy()
    goal = sim.scenario.trajectory()(np.array([sim.loop.duration])).q[0]
    joints = ArmJoints.from_limits(robot.limits, robot.plant)
    expect = viewer_card(joints, display_name("hybrid", irp6=False), sim.loop.time, q, sim.desired.q, goal=goal,
                         note="run ended")  # fmt: skip
    np.testing.assert_array_equal(img, expect)


@pytest.mark.parametrize(
    "names, short",
    [
        (("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"), ("shoulder_pan", "shoulder_lift", "elbow")),
        (("joint_1", "joint_2", "joint_3"), ("1", "2", "3")),
        (("joint1", "joint2"), ("joint1", "joint2")),  # no separator: kept
        (("j1", "j2", "j3", "j4", "j5", "j6"), ("j1", "j2", "j3", "j4", "j5", "j6")),
        (("a_b", "a_c_b"), ("a_b", "a_c_b")),  # a name would be left empty: kept
    ],
)
def test_short_names_drop_what_every_name_shares(names, short):
    """The gauges' short names drop the prefix and suffix all names share, cut at a separator,
    and keep the names where that would leave one empty."""
    n = len(names)
    assert ArmJoints(names, np.zeros(n), np.ones(n)).short_names == short
