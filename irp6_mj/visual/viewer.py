"""MuJoCo's interactive viewer, with a controller stepping in real time (``irp6 view``).

The viewer is :func:`mujoco.viewer.launch_passive`: this process owns the simulation and
steps it (:class:`~irp6_mj.simulation.stepping.Simulation`), the viewer only draws it, with
what the videos show (:mod:`irp6_mj.visual.viewer_scene`): the translucent ghost of the
desired pose q_d, the links of joints outside their range in red, and the header and
per-joint gauges of the overlay in the window's top-left corner. The viewer draws a copy
of the model (the tint is a colour change in it), the simulation's own data. The run is
paced against the wall clock (``--speed`` times real time); space pauses and resumes it,
the right arrow steps one frame while paused. At the end it shows the final pose for
:data:`END_PAUSE` and closes, or holds it until the window is closed (``--hold``), or
starts again (``--repeat``).

The window is opened by :mod:`irp6_mj.visual.viewer_window`: without a display (Linux
with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``, or a viewer that fails to start)
:class:`DisplayUnavailable` says so in one line; the CLI turns it into exit status 2
(:mod:`irp6_mj.cli.view`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.camera import fit_camera
from irp6_mj.visual.clip import display_name
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.viewer_scene import STEP_S, KeyControls, ViewerGhost, ViewerTint, viewer_card
from irp6_mj.visual.viewer_window import (  # noqa: F401 (DisplayUnavailable, display_problem: re-exported with the viewer)
    DisplayUnavailable,
    display_problem,
    launch_viewer,
)

END_PAUSE = 1.0
"""Wall-clock time [s] the final pose stays on screen before the viewer closes (without ``hold``)."""
CARD_PERIOD = 1 / 15
"""Least wall-clock time [s] between two redraws of the overlay card."""
MAX_CATCH_UP = 0.25
"""Largest lag [s] of simulation behind the wall clock that is made up; beyond it the
run slows down rather than skipping frames."""


KEY_HELP = ("space\nright arrow", "pause / resume\none frame, while paused")
"""The keys' help, shown in the window's bottom-left corner."""


def _show_card(handle: Any, img: np.ndarray) -> None:
    """Show ``img`` in the top-left corner of the viewer's window and the keys' help in the
    bottom-left one (where the handle can; MuJoCo's viewer draws images only with text)."""
    set_images = getattr(handle, "set_images", None)
    if set_images is None:
        return
    set_texts = getattr(handle, "set_texts", None)
    if set_texts is not None:
        set_texts((None, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, *KEY_HELP))
    view = getattr(handle, "viewport", None)
    h, w = img.shape[:2]
    if view is not None and (view.width < w or view.height < h):
        return  # a window too small for the card: the picture first
    bottom = view.height - h if view is not None else 0
    set_images((mujoco.MjrRect(0, int(bottom), w, h), img))


def run_viewer(
    sim: Simulation,
    *,
    speed: float = 1.0,
    repeat: bool = False,
    hold: bool = False,
    ghost: bool = True,
    overlay: bool = True,
    launcher: Callable[..., Any] = launch_viewer,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
    status: Callable[[str], None] | None = print,
) -> Simulation:
    """Step ``sim`` in (``speed`` times) real time inside the interactive viewer.

    Args:
        sim: the simulation to show (stepped from its current time).
        speed: simulated seconds per wall-clock second [-], > 0.
        repeat: start again at the end.
        hold: at the end, hold the final pose until the window is closed (else close
            after :data:`END_PAUSE`).
        ghost: draw the desired pose q_d as a translucent arm.
        overlay: show the videos' header and gauges and tint links outside their range.
        launcher: opens the viewer, ``launcher(model, data, key_callback=...)``, and returns
            its handle (``is_running``, ``lock``, ``sync``, ``user_scn``, and where it has
            them ``cam``, ``viewport``, ``set_images``); a stand-in in tests.
        clock, sleep: wall-clock source [s] and wait, replaceable in tests.
        status: where one-line progress messages go (None: silent).

    Returns:
        The simulation, at the time the window was closed or the run ended.

    Raises:
        DisplayUnavailable: if the viewer cannot be opened.
        ParameterError: on a non-positive speed.
    """
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not (np.isfinite(speed) and speed > 0):
        raise ParameterError(f"speed must be a positive factor of real time, got {speed!r}")
    plant = sim.loop.model
    view_model = plant.__copy__()  # the viewer's own copy: the tint changes its colours only
    keys = KeyControls()
    handle = launcher(view_model, sim.loop.data, key_callback=keys)
    traj = sim.scenario.trajectory()
    cam = getattr(handle, "cam", None)
    if cam is not None:  # frame the whole move, as the videos do
        fitted = fit_camera(plant, traj(np.linspace(0.0, sim.scenario.t_f, 30)).q)
        with handle.lock():
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = fitted.lookat
            cam.distance, cam.azimuth, cam.elevation = fitted.distance, fitted.azimuth, fitted.elevation
    robot = sim.robot
    joints = ArmJoints.from_limits(robot.limits, plant) if robot is not None else ArmJoints.from_model(plant)
    goal = traj(np.array([sim.loop.duration])).q[0]
    drawer = ViewerGhost(plant) if ghost else None
    tint = ViewerTint(view_model, joints) if overlay else None
    say = status or (lambda _msg: None)
    say(f"irp6 view: {sim.controller_name} on {sim.scenario.name}, {sim.loop.duration:g} s at {speed:g}x real time "
        "(space: pause, right arrow: step)")  # fmt: skip
    last_card, card = -np.inf, None

    def draw(note: str | None = None) -> None:
        nonlocal last_card, card
        q, q_d = sim.loop.data.qpos.copy(), sim.desired.q
        with handle.lock():
            if drawer is not None:
                drawer.draw(handle.user_scn, q, q_d)
            if tint is not None:
                tint.apply(q)
        if overlay:
            if card is None or clock() - last_card >= CARD_PERIOD:
                card = viewer_card(joints, display_name(sim.controller_name, joints.source == "Table 1"), sim.loop.time, q,
                                   q_d if ghost else None, goal=goal, note=note)  # fmt: skip
                last_card = clock()
            _show_card(handle, card)  # each sync shows the images set since the last one
        handle.sync()

    try:
        sim_t0, wall_t0 = sim.loop.time, clock()
        ended_at: float | None = None
        while handle.is_running():
            if sim.loop.done:
                if ended_at is None:
                    say(
                        f"irp6 view: run {'ended' if sim.loop.status == 'ok' else 'diverged: ' + sim.loop.diverged_reason} "
                        f"at t = {sim.loop.time:.2f} s"
                        + ("; restarting" if repeat else "; holding the final pose" if hold else "")
                    )
                    ended_at = clock()
                    draw("run ended" if sim.loop.status == "ok" else "diverged")
                if repeat:
                    with handle.lock():
                        sim.reset()
                    sim_t0, wall_t0, ended_at = sim.loop.time, clock(), None
                    continue
                if not hold and clock() - ended_at >= END_PAUSE:
                    break
                draw("run ended" if sim.loop.status == "ok" else "diverged")
                sleep(0.05)
                continue
            if keys.paused:
                n_frames = keys.take_steps()
                if n_frames:
                    with handle.lock():
                        sim.step_until(min(sim.loop.duration, sim.loop.time + n_frames * STEP_S))
                draw("paused: space resumes, right arrow steps")
                sleep(0.02)
                sim_t0, wall_t0 = sim.loop.time, clock()  # resume from here, in real time
                continue
            target = sim_t0 + (clock() - wall_t0) * speed  # where the run should be [s]
            behind = target - sim.loop.time
            if behind > MAX_CATCH_UP:  # too slow to keep up: run slower, do not jump
                wall_t0 += (behind - MAX_CATCH_UP) / speed
                behind = MAX_CATCH_UP
            n = int(np.floor(behind / sim.loop.Ts + 1e-9))
            if n > 0:
                with handle.lock():
                    sim.step(n)
            draw()
            wall_next = wall_t0 + (sim.loop.time + sim.loop.Ts - sim_t0) / speed  # when the next step is due
            sleep(min(0.05, max(0.0, wall_next - clock())))
    finally:
        close = getattr(handle, "close", None)
        if close is not None:
            close()
    return sim
