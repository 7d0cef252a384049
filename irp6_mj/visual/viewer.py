"""MuJoCo's interactive viewer, with a controller stepping in real time (``irp6 view``).

The viewer is :func:`mujoco.viewer.launch_passive`: this process owns the simulation and
steps it (:class:`~irp6_mj.simulation.stepping.Simulation`), the viewer only draws it, with a
translucent ghost of the desired pose q_d. The run is paced against the wall clock
(``--speed`` times real time); at the end it holds the final pose until the window is
closed, or starts again with ``--repeat``.

Without a display (Linux with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``, or a viewer
that fails to start) :class:`DisplayUnavailable` says so in one line; the CLI turns it
into exit status 2 (:mod:`irp6_mj.cli.view`).
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from irp6_mj.errors import Irp6Error, ParameterError
from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.camera import fit_camera
from irp6_mj.visual.renderer import GHOST_RGBA

VIEWER_START_TIMEOUT = 20.0
"""Seconds [s] to wait for the viewer window before giving up."""
MAX_CATCH_UP = 0.25
"""Largest lag [s] of simulation behind the wall clock that is made up; beyond it the
run slows down rather than skipping frames."""


class DisplayUnavailable(Irp6Error):
    """No display to open MuJoCo's interactive viewer on, or the viewer did not start."""


def display_problem() -> str | None:
    """Why no window can be opened here, or None when a display looks available.

    Only Linux and other X11/Wayland systems are checked (a missing ``DISPLAY`` and
    ``WAYLAND_DISPLAY``); on macOS and Windows the viewer itself decides.
    """
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return "no display: neither DISPLAY nor WAYLAND_DISPLAY is set"
    return None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def _glfw_probe() -> None:
    """Initialise GLFW here, turning a failure (e.g. a display that cannot be opened) into
    :class:`DisplayUnavailable` instead of a viewer thread that never reports back."""
    try:
        import glfw
    except Exception as exc:  # ImportError, or the GLFW shared library missing
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: GLFW is not usable ({_first_line(exc)})") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ok = glfw.init()
    if not ok:
        why = "; ".join(str(w.message) for w in caught) or "glfw.init() failed"
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: {why}")


class ViewerSession:
    """A passive viewer handle whose :meth:`close` waits for the window to be torn down
    (leaving the process while MuJoCo's render thread still runs can crash it)."""

    def __init__(self, handle: Any, threads: list[threading.Thread]) -> None:
        self.handle = handle
        self.threads = threads
        self.user_scn = handle.user_scn
        self.cam = handle.cam

    def is_running(self) -> bool:
        return bool(self.handle.is_running())

    def lock(self) -> Any:
        return self.handle.lock()

    def sync(self) -> None:
        self.handle.sync()

    def close(self, timeout: float = 5.0) -> None:
        self.handle.close()
        for t in self.threads:
            t.join(timeout)


def launch_viewer(model: mujoco.MjModel, data: mujoco.MjData, timeout: float = VIEWER_START_TIMEOUT) -> ViewerSession:
    """Open :func:`mujoco.viewer.launch_passive` on ``model``/``data``.

    Raises:
        DisplayUnavailable: if there is no display, GLFW cannot start, or the window
            does not come up within ``timeout`` seconds.
    """
    problem = display_problem()
    if problem:
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: {problem} (run it on a desktop session)")
    try:
        import mujoco.viewer
    except Exception as exc:
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: {_first_line(exc)}") from None
    if sys.platform != "darwin":
        _glfw_probe()
    result: queue.Queue[tuple[bool, Any]] = queue.Queue(1)

    def start() -> None:
        try:
            result.put((True, mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)))
        except BaseException as exc:  # report every failure to the waiting thread
            result.put((False, exc))

    before = set(threading.enumerate())
    starter = threading.Thread(target=start, daemon=True, name="irp6-viewer-start")
    if sys.platform == "darwin":  # launch_passive must run on the main thread (mjpython)
        start()
    else:
        starter.start()
    try:
        ok, value = result.get(timeout=timeout)
    except queue.Empty:
        raise DisplayUnavailable(f"the MuJoCo viewer did not start within {timeout:g} s") from None
    if not ok:
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: {_first_line(value)}")
    threads = [t for t in threading.enumerate() if t not in before and t is not starter]
    return ViewerSession(value, threads)


class _Ghost:
    """Draws the desired pose as translucent geoms into the viewer's ``user_scn``."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()

    def draw(self, scn: mujoco.MjvScene | None, q_d: np.ndarray) -> None:
        if scn is None:
            return
        self.data.qpos[:] = q_d
        mujoco.mj_kinematics(self.model, self.data)
        scn.ngeom = 0
        mujoco.mjv_addGeoms(self.model, self.data, self.option, self.perturb, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            g.rgba[:] = GHOST_RGBA
            g.matid = -1
            g.castshadow = False
            g.transparent = True


def run_viewer(
    sim: Simulation,
    *,
    speed: float = 1.0,
    repeat: bool = False,
    ghost: bool = True,
    launcher: Callable[[mujoco.MjModel, mujoco.MjData], Any] = launch_viewer,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
    status: Callable[[str], None] | None = print,
) -> Simulation:
    """Step ``sim`` in (``speed`` times) real time inside the interactive viewer.

    Args:
        sim: the simulation to show (stepped from its current time).
        speed: simulated seconds per wall-clock second [-], > 0.
        repeat: start again at the end instead of holding the final pose.
        ghost: draw the desired pose q_d as a translucent arm.
        launcher: opens the viewer and returns its handle (``is_running``, ``lock``,
            ``sync``, ``user_scn``); a stand-in in tests.
        clock, sleep: wall-clock source [s] and wait, replaceable in tests.
        status: where one-line progress messages go (None: silent).

    Returns:
        The simulation, at the time the window was closed.

    Raises:
        DisplayUnavailable: if the viewer cannot be opened.
        ParameterError: on a non-positive speed.
    """
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not (np.isfinite(speed) and speed > 0):
        raise ParameterError(f"speed must be a positive factor of real time, got {speed!r}")
    handle = launcher(sim.loop.model, sim.loop.data)
    cam = getattr(handle, "cam", None)
    if cam is not None:  # frame the whole move, as the videos do
        fitted = fit_camera(sim.loop.model, sim.scenario.trajectory()(np.linspace(0.0, sim.scenario.t_f, 12)).q)
        with handle.lock():
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = fitted.lookat
            cam.distance, cam.azimuth, cam.elevation = fitted.distance, fitted.azimuth, fitted.elevation
    drawer = _Ghost(sim.loop.model) if ghost else None
    say = status or (lambda _msg: None)
    say(f"irp6 view: {sim.controller_name} on {sim.scenario.name}, {sim.loop.duration:g} s at {speed:g}x real time")
    try:
        sim_t0, wall_t0 = sim.loop.time, clock()
        reported = False
        while handle.is_running():
            if sim.loop.done:
                if not reported:
                    say(
                        f"irp6 view: run {'ended' if sim.loop.status == 'ok' else 'diverged: ' + sim.loop.diverged_reason} "
                        f"at t = {sim.loop.time:.2f} s" + ("; restarting" if repeat else "; holding the final pose")
                    )
                    reported = True
                if repeat:
                    with handle.lock():
                        sim.reset()
                    sim_t0, wall_t0, reported = sim.loop.time, clock(), False
                else:
                    with handle.lock():
                        if drawer is not None:
                            drawer.draw(handle.user_scn, sim.desired.q)
                    handle.sync()
                    sleep(0.05)
                    continue
            target = sim_t0 + (clock() - wall_t0) * speed  # where the run should be [s]
            behind = target - sim.loop.time
            if behind > MAX_CATCH_UP:  # too slow to keep up: run slower, do not jump
                wall_t0 += (behind - MAX_CATCH_UP) / speed
                behind = MAX_CATCH_UP
            n = int(np.floor(behind / sim.loop.Ts + 1e-9))
            with handle.lock():
                if n > 0:
                    sim.step(n)
                if drawer is not None:
                    drawer.draw(handle.user_scn, sim.desired.q)
            handle.sync()
            wall_next = wall_t0 + (sim.loop.time + sim.loop.Ts - sim_t0) / speed  # when the next step is due
            sleep(min(0.05, max(0.0, wall_next - clock())))
    finally:
        close = getattr(handle, "close", None)
        if close is not None:
            close()
    return sim
