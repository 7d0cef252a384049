"""The interactive viewer shows what the videos show (ghost, red tint, overlay card), pauses
and steps on its keys, and closes when the run ends unless asked to hold; checked with a
stand-in for MuJoCo's passive viewer handle (no display needed)."""

from __future__ import annotations

import numpy as np
import pytest
from viewer_handle import ViewerHandle

from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.ghost import LIMIT_RGBA, joint_geoms
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.video import display_name
from irp6_mj.visual.viewer import END_PAUSE, run_viewer
from irp6_mj.visual.viewer_scene import KEY_RIGHT, KEY_SPACE, STEP_S, viewer_card


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.now += max(dt, 1e-3)


def _view(duration, frames, keys=None, **kwargs):
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=duration)
    clock, made = _Clock(), []

    def launcher(model, data, key_callback):
        assert data is sim.loop.data and model is not sim.loop.model
        made.append(ViewerHandle(model, key_callback, frames, keys))
        made[0].sim = sim
        return made[0]

    run_viewer(sim, launcher=launcher, clock=clock, sleep=clock.sleep, status=None, **kwargs)
    return sim, made[0], clock


def test_viewer_shows_the_videos_overlay_tint_and_ghost():
    """The card shown top-left is the videos' overlay of the current state; the links of joints
    outside their range are red in the viewer's copy of the model only; the ghost is drawn."""
    sim, handle, _ = _view(0.3, frames=400)
    assert handle.closed and sim.loop.done
    rect, img = handle.images[-1]
    q = sim.loop.data.qpos.copy()
    goal = sim.scenario.trajectory()(np.array([sim.loop.duration])).q[0]
    expect = viewer_card(ArmJoints.from_model(sim.loop.model), display_name("ctc-pd"), sim.loop.time, q,
                         sim.desired.q, goal=goal, note="run ended")  # fmt: skip
    np.testing.assert_array_equal(img, expect)
    assert (rect.left, rect.bottom + rect.height, rect.width) == (0, 533, img.shape[1])
    bad = ArmJoints.from_model(sim.loop.model).outside(q)
    assert bad.any()
    owner = joint_geoms(sim.loop.model)
    for g, j in enumerate(owner):
        tinted = np.allclose(handle.model.geom_rgba[g], LIMIT_RGBA)
        assert tinted == bool(j >= 0 and bad[j]), f"geom {g}"
        assert not np.allclose(sim.loop.model.geom_rgba[g], LIMIT_RGBA)
    assert handle.user_scn.ngeom > 0


def test_viewer_pauses_steps_and_closes_at_the_end():
    """Space pauses (time stands still), the right arrow steps one frame, space resumes; the
    viewer closes END_PAUSE after the run ends, unless it holds."""
    keys = {3: KEY_SPACE, 10: KEY_RIGHT, 20: KEY_SPACE}
    sim, handle, clock = _view(0.5, frames=5000, keys=keys)
    t = handle.times
    assert t[4] == t[9], "paused: no step"
    assert t[10] == pytest.approx(t[9] + STEP_S, abs=sim.loop.Ts), "one frame per right arrow"
    assert t[19] == t[11] and t[-1] == pytest.approx(0.5)
    assert handle.closed and handle.syncs < 5000, "closed at the end without --hold"
    assert clock.now >= 0.5 + END_PAUSE - 0.05, "the final pose stays up for END_PAUSE"
    _, held, _ = _view(0.2, frames=300, hold=True)
    assert held.syncs == 300, "held until the window closed"
