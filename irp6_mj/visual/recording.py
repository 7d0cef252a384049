"""Off-screen frames of a stepped simulation: the current pose on demand, or a clip.

:class:`FrameRecorder` draws one :class:`~irp6_mj.simulation.stepping.Simulation`
with a :class:`~irp6_mj.visual.renderer.FrameRenderer` (translucent ghost of q_d, limit
tint, overlay) and can step the simulation while capturing frames by simulation time.

Example::

    sim = Simulation.from_scenario("paper", controller="ctc-pd", duration=1.5)
    with FrameRecorder(sim) as rec:
        sim.step(50)
        img = rec.render()                 # (240, 320, 3) uint8
        frames = rec.record(0.5, fps=25)   # steps sim 0.5 s, 13 frames
"""

from __future__ import annotations

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.camera import CameraSpec
from irp6_mj.visual.clip import display_name
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.renderer import FrameRenderer

FRAME_WIDTH = 320
"""Default width of :meth:`FrameRecorder.render` frames [px]."""
FRAME_HEIGHT = 240
"""Default height of :meth:`FrameRecorder.render` frames [px]."""


class FrameRecorder:
    """Renders the current pose of a :class:`~irp6_mj.simulation.stepping.Simulation`.

    The renderer is made on the first frame and kept between calls (its OpenGL context
    is slow to make) until the size, camera or shadows change; call :meth:`close` (or use
    the recorder as a context manager) to free it.

    Args:
        sim: the simulation to draw; :meth:`record` steps it.
    """

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self._renderer: FrameRenderer | None = None
        self._renderer_key: tuple[object, ...] | None = None

    def _frame_renderer(self, width: int, height: int, camera: CameraSpec, shadows: bool) -> FrameRenderer:
        """The kept renderer, or a new one for a changed size, camera or shadow setting."""
        sim = self.sim
        key = (int(width), int(height), camera if isinstance(camera, (str, int, type(None))) else id(camera), shadows)
        if self._renderer is None or self._renderer_key != key:
            self.close()
            robot = sim.robot
            joints = ArmJoints.from_limits(robot.limits, sim.plant) if robot is not None else None
            fr = FrameRenderer(sim.plant, int(width), int(height), camera=camera, shadows=shadows, joints=joints)
            if camera is None or camera == "auto":
                traj = sim.scenario.trajectory()
                poses = traj(np.linspace(0.0, sim.scenario.t_f, 30)).q
                fr.fit(poses)
            self._renderer, self._renderer_key = fr, key
        return self._renderer

    def render(
        self,
        width: int = FRAME_WIDTH,
        height: int = FRAME_HEIGHT,
        *,
        camera: str | int | None = None,
        ghost: bool = True,
        overlay: bool = True,
        shadows: bool = False,
    ) -> np.ndarray:
        """Render the simulation's current pose off-screen, with a translucent ghost of q_d.

        Args:
            width, height: image size [px].
            camera: ``None``/``"auto"`` (fitted to the scenario's motion) or a model
                camera (``"front"``, ``"side"``).
            ghost: draw the desired pose.
            overlay: draw the overlay (name, time, error, limits, per-joint gauges).
            shadows: draw shadows (several times slower on a CPU renderer).

        Returns:
            RGB image (height, width, 3), uint8.

        Raises:
            RenderError: if no OpenGL context can be created.
        """
        sim = self.sim
        fr = self._frame_renderer(width, height, camera, shadows)
        goal = sim.scenario.trajectory()(np.array([sim.loop.duration])).q[0]
        return fr.render(
            sim.loop.data.qpos.copy(),
            sim.desired.q if ghost else None,
            label=display_name(sim.controller_name, fr.joints.source == "Table 1"),
            t=sim.loop.time,
            goal=goal,
            ghost=ghost,
            overlay=overlay,
            note=None if sim.loop.status == "ok" else "diverged",
        )

    def record(
        self,
        seconds: float | None = None,
        fps: float = 25.0,
        width: int = FRAME_WIDTH,
        height: int = FRAME_HEIGHT,
        **render_kwargs: bool | str | int | None,
    ) -> list[np.ndarray]:
        """Step the simulation for ``seconds`` of simulation time, capturing frames by simulation time.

        Frame i shows the state at the first control step at or after t0 + i / fps (t0
        the current time), so a video played at ``fps`` runs in real time whatever Ts is.

        Args:
            seconds: simulation time to run [s]; default to the end of the run.
            fps: frames per simulated second [1/s], > 0.
            width, height: frame size [px].
            **render_kwargs: passed to :meth:`render`.

        Returns:
            The frames, each (height, width, 3) uint8, the first at the current time.

        Raises:
            ParameterError: on a non-positive ``fps``.
            RenderError: if no OpenGL context can be created.
        """
        sim = self.sim
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (np.isfinite(fps) and fps > 0):
            raise ParameterError(f"fps must be a positive number of frames per second, got {fps!r}")
        t0 = sim.loop.time
        t_end = sim.loop.duration if seconds is None else min(sim.loop.duration, t0 + float(seconds))
        frames = [self.render(width, height, **render_kwargs)]
        i = 1
        while not sim.loop.done:
            t_i = t0 + i / fps
            if t_i > t_end + 1e-9:
                break
            k_i = int(np.ceil(t_i / sim.loop.Ts - 1e-9))
            if k_i > sim.loop.k:
                sim.step(k_i - sim.loop.k)
            frames.append(self.render(width, height, **render_kwargs))
            i += 1
        return frames

    def close(self) -> None:
        """Free the off-screen renderer (a later :meth:`render` makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
        self._renderer, self._renderer_key = None, None

    def __enter__(self) -> FrameRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
