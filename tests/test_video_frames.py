"""What a frame shows: the fitted camera's framing of the links' swept volume, the overlay's
words and gauges, joints and ranges taken from any arm's model, and progress lines."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from PIL import ImageDraw

from irp6_mj.model.params import KEYFRAMES, PAPER
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import Scenario
from irp6_mj.visual.camera import fit_camera, overlay_reserve
from irp6_mj.visual.gauges import gauge_domain
from irp6_mj.visual.ghost import GHOST_RGB, LIMIT_RGBA
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.mp4 import ProgressLines
from irp6_mj.visual.overlay import font, frame_text, joint_status, limit_status, overlay_layout
from irp6_mj.visual.renderer import FrameRenderer
from irp6_mj.visual.video import clip_times, scenario_camera

W, H = 480, 360
MOVE = Scenario(
    name="move",
    q_start=KEYFRAMES["q_int"],
    q_goal=KEYFRAMES["q_g"],
    t_f=0.4,
    duration=0.4,
    description="the paper's move in 0.4 s, for framing tests",
)
ARM3 = """
<mujoco model="arm3">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <light pos="0 0 3"/>
    <body name="base" pos="0 0 0.1">
      <geom type="cylinder" size="0.08 0.1"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="shoulder" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.4" size="0.04"/>
        <body name="fore" pos="0 0 0.4">
          <joint name="elbow" axis="0 1 0" range="-0.5 2"/>
          <geom type="capsule" fromto="0 0 0 0.35 0 0" size="0.035"/>
          <body name="hand" pos="0.35 0 0">
            <joint name="wrist" axis="1 0 0"/>
            <geom type="box" size="0.03 0.05 0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def logs():
    return {name: run(name, MOVE).log for name in ("ctc-pd", "mpc")}


def _glcamera(model: mujoco.MjModel, cam: mujoco.MjvCamera):
    """MuJoCo's own view of ``cam`` (the mono average of its two eyes): position, forward,
    up, and the half-height of the frustum at unit depth."""
    scn = mujoco.MjvScene(model, 2000)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
    eyes = [scn.camera[i] for i in range(2)]
    pos = np.mean([e.pos for e in eyes], axis=0)
    fwd, up = np.asarray(eyes[0].forward, float), np.asarray(eyes[0].up, float)
    half = (eyes[0].frustum_top - eyes[0].frustum_bottom) / 2 / eyes[0].frustum_near
    return pos, fwd, up, half


def _link_points(model: mujoco.MjModel, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every moving link's frame origin and its geoms' surface samples (box corners, capsule
    and cylinder end rims, sphere poles) at each pose: ``(origins, surface)`` in world [m]."""
    data = mujoco.MjData(model)
    moving = [b for b in range(1, model.nbody) if model.body_weldid[b] != 0]
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in moving]
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    origins, surface = [], []
    for q in poses:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        origins.append(data.xpos[moving])
        for g in geoms:
            size, kind = model.geom_size[g], model.geom_type[g]
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                loc = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
            else:  # capsule, cylinder, sphere: circles of the radius at both ends, and the capsule's caps
                r, h = size[0], (size[1] if kind != mujoco.mjtGeom.mjGEOM_SPHERE else 0.0)
                ring = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])
                loc = np.vstack([ring + [0, 0, z] for z in (-h, h)])
                if kind != mujoco.mjtGeom.mjGEOM_CYLINDER:
                    loc = np.vstack([loc, [[0, 0, h + r], [0, 0, -h - r]]])
            surface.append(loc @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
    return np.vstack(origins), np.vstack(surface)


def _pixels(model, cam, pts, width, height):
    pos, fwd, up, half = _glcamera(model, cam)
    right = np.cross(fwd, up)
    v = pts - pos
    depth = v @ fwd
    assert np.all(depth > 0), "a point behind the camera"
    u = width / 2 * (1 + (v @ right) / depth / (half * width / height))
    w = height / 2 * (1 - (v @ up) / depth / half)
    return u, w


def test_camera_frames_the_links_swept_volume(model, logs):
    """Every moving link (frame origin and geom surface), actual and desired, at every frame of
    both runs projects inside the panel between the overlay's bands; the swept volume fills at
    least 60 % of the binding dimension; the eye is above the floor."""
    cam = scenario_camera(model, logs, width=W, height=H)
    times = clip_times(logs, 30)
    poses = np.vstack([np.vstack(log.sample(times)) for log in logs.values()])
    origins, surface = _link_points(model, poses)
    top, bottom = (round(f * H) for f in overlay_reserve(model, W, H))
    lay = overlay_layout(W, H, 6)
    assert (top, bottom) == (lay.top, lay.bottom)
    for pts in (origins, surface):
        u, w = _pixels(model, cam, pts, W, H)
        assert u.min() >= 0 and u.max() <= W, "a link is cut off at a side"
        assert w.min() >= top - 0.5 and w.max() <= H - bottom + 0.5, "a link is under an overlay band"
    u, w = _pixels(model, cam, surface, W, H)
    fill_w, fill_h = (u.max() - u.min()) / W, (w.max() - w.min()) / (H - top - bottom)
    binding = max(fill_w, fill_h)
    assert binding >= 0.9, f"the swept volume fills {fill_w:.2f} of the width and {fill_h:.2f} of the window"
    assert max((u.max() - u.min()) / W, (w.max() - w.min()) / H) >= 0.6
    pos = _glcamera(model, cam)[0]
    assert pos[2] > 0.05


def test_the_pedestal_alone_does_not_set_the_framing(model, logs):
    """Fitting to the moving links frames them larger than fitting with the fixed pedestal."""
    poses = np.vstack(logs["ctc-pd"].sample(clip_times(logs, 30)))
    links = fit_camera(model, poses, width=W, height=H)
    whole = fit_camera(model, poses, width=W, height=H, static=True, azimuth=links.azimuth)
    assert links.distance < whole.distance


def test_goal_beyond_the_range_is_labelled_held_or_outside():
    """The limits' line: held at the limit (the MPC's case), outside it (CTC-PD's), on its way."""
    joints = ArmJoints(("j1", "j2", "j3"), np.array([-1.0, -1.0, -0.5]), np.array([1.0, 1.0, 0.5]), "Table 1")
    goal = np.array([0.0, 0.0, -1.5])
    held = limit_status(joints, np.array([0.0, 0.0, -0.5 + 1e-4]), goal)
    assert held == (("j3 goal beyond Table 1: held at the limit", held[0][1]),)
    past = limit_status(joints, np.array([0.0, 1.2, -1.4]), goal)
    assert [s for s, _ in past] == ["outside Table 1 limit: j2, j3 (j3: goal beyond it)"]
    assert [s for s, _ in limit_status(joints, np.array([0.0, 0.0, -1.4]), goal)] == [
        "outside Table 1 limit: j3 (goal beyond it)"
    ]
    assert [s for s, _ in limit_status(joints, np.array([0.0, 0.0, 0.2]), goal)] == ["j3 goal beyond Table 1"]
    assert limit_status(joints, np.zeros(3), np.zeros(3)) == ()
    assert joint_status(joints, np.array([0.0, 1.2, -0.5]), goal).tolist() == [0, 1, 2]
    text = frame_text(joints, "Hybrid (CTC-PD j1-3, MPC j4-6)", 1.5, np.zeros(3), np.array([0.1, -0.3, 0.05]))
    assert (text.title, text.subtitle, text.time) == ("Hybrid", "CTC-PD j1-3, MPC j4-6", "t =  1.50 s")
    assert text.error == f"worst joint error |q_d \u2212 q|: {np.degrees(0.3):.1f}\u00b0 (j2)"


def test_gauges_place_limits_reference_and_position(model):
    """In a joint's gauge the limit ticks, the reference tick and the position marker sit where
    the range maps them, and a position beyond a limit is red."""
    joints = ArmJoints.from_model(model)
    q = np.clip(KEYFRAMES["q_g"], PAPER.q_min, PAPER.q_max)
    q[1] = PAPER.q_max[1] + 0.1  # j2 beyond its upper limit
    q_d = q.copy()
    q_d[0] = 0.5
    with FrameRenderer(model, W, H) as fr:
        img = fr.render(q, q_d, label="mpc", t=1.0).astype(int)
    lay = overlay_layout(W, H, joints.n)
    foot = img[H - lay.bottom :]
    cw = W / joints.n
    ref = np.array([int(255 * c) for c in GHOST_RGB])
    for j, (lo, hi) in enumerate(zip(PAPER.q_min, PAPER.q_max, strict=True)):
        d_lo, d_hi = gauge_domain(lo, hi)
        m = max(3.0, 0.09 * cw)
        x0, x1 = j * cw + m, (j + 1) * cw - m
        cols = np.flatnonzero((np.abs(foot - ref).sum(axis=2) < 30).any(axis=0))
        expect = x0 + (q_d[j] - d_lo) / (d_hi - d_lo) * (x1 - x0)
        mine = cols[(cols >= j * cw) & (cols < (j + 1) * cw)]
        assert mine.size and abs(mine.mean() - expect) <= 2.5, f"j{j + 1} reference tick at {mine}, expected {expect}"
    red = (foot[..., 0] > 200) & (foot[..., 1] < 110) & (foot[..., 2] < 110)
    in_cell = [red[:, int(j * cw) : int((j + 1) * cw)].mean() for j in range(joints.n)]
    assert in_cell[1] > 0.005 and max(in_cell[:1] + in_cell[2:]) < 0.002


def test_any_arm_takes_joints_from_its_model(tmp_path):
    """A three-joint arm: names, ranges (none for the wrist) and n from the model; the camera
    frames its links, the overlay names its joints, an out-of-range link is tinted."""
    m = mujoco.MjModel.from_xml_string(ARM3)
    joints = ArmJoints.from_model(m)
    assert joints.names == ("shoulder", "elbow", "wrist") and joints.source == ""
    np.testing.assert_array_equal(joints.lower, [-1, -0.5, -np.inf])
    np.testing.assert_array_equal(joints.upper, [1, 2, np.inf])
    q, goal = np.array([0.3, 2.4, 5.0]), np.array([0.3, 2.5, 0.0])
    assert [s for s, _ in limit_status(joints, q, goal)] == ["outside its limit: elbow (goal beyond it)"]
    poses = np.array([[0.0, 0.0, 0.0], [0.8, 1.5, 1.0], [-0.8, -0.4, 0.0]])
    cam = fit_camera(m, poses, width=W, height=H)
    origins, surface = _link_points(m, poses)
    u, w = _pixels(m, cam, surface, W, H)
    top, bottom = (f * H for f in overlay_reserve(m, W, H))
    assert u.min() >= 0 and u.max() <= W and w.min() >= top - 0.5 and w.max() <= H - bottom + 0.5
    assert max((u.max() - u.min()) / W, (w.max() - w.min()) / H) >= 0.6
    with FrameRenderer(m, 240, 180, camera=cam) as fr:
        img = fr.render(q, None, label="pd", t=0.0, goal=goal, overlay=False).astype(int)
        plain = fr.render(q, None, overlay=False, highlight=False).astype(int)
    assert LIMIT_RGBA[0] > 0.9 > 0.1 > max(LIMIT_RGBA[1:3])

    def red(im: np.ndarray) -> float:
        return float(np.mean((im[..., 0] > 120) & (im[..., 1] < 50) & (im[..., 2] < 50)))

    assert red(img) > red(plain) + 0.002


def test_text_sizes_follow_the_frame():
    """The body text is 17 px on the 480 x 360 panel (6 px in the README's 480-px GIF of three
    panels, 9 px at 720) and scales with the frame; the title fits in its band."""
    lay = overlay_layout(480, 360, 6)
    assert (lay.unit, lay.title) == (17, 27)
    assert overlay_layout(960, 720, 6).unit == 34
    draw = ImageDraw.Draw(__import__("PIL.Image", fromlist=["Image"]).new("RGB", (10, 10)))
    assert draw.textbbox((0, 0), "Linear MPC", font=font(lay.title, True))[2] < 480 / 2


def test_progress_lines_every_tenth(capsys):
    """Where stderr is not a terminal, progress comes as one line per tenth of the frames."""
    with ProgressLines(180, "videos x.mp4") as bar:
        for _ in range(180):
            bar.update(1)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 10 and lines[0] == "irp6: videos x.mp4: 18/180 frames (10 %)"
    assert lines[-1].endswith("180/180 frames (100 %)")


def test_window_between_the_bands_is_the_full_frames_rows(model):
    """A frame with the overlay renders only the rows between its bands; those rows are the
    full frame's (the frustum narrowed, not the picture moved or scaled)."""
    q = np.clip(KEYFRAMES["q_g"], PAPER.q_min, PAPER.q_max)
    q_d = q + 0.3
    w, h = 240, 180
    with FrameRenderer(model, w, h) as fr:
        fr.fit(np.vstack([q, q_d]))
        full = fr.render(q, q_d, overlay=False).astype(int)
        framed = fr.render(q, q_d, label="mpc", t=0.0).astype(int)
        r0, r1 = fr.window
    lay = overlay_layout(w, h, 6)
    assert (r0, r1) == (lay.top, h - lay.bottom)
    diff = np.abs(framed[r0:r1] - full[r0:r1])
    assert diff.max() <= 2 and (diff > 0).mean() < 0.05  # the projection rounded once more
