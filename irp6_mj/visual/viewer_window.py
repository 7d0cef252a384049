"""The window of MuJoCo's interactive viewer (:func:`mujoco.viewer.launch_passive`), opened
for :func:`irp6_mj.visual.viewer.run_viewer`, or the reason it cannot be.

Without a display (Linux with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``, or a viewer
that fails to start) :class:`DisplayUnavailable` says so in one line; the CLI turns it
into exit status 2 (:mod:`irp6_mj.cli.view`). :class:`ViewerSession` is the passive
viewer's handle, whose ``close`` waits for the window to be torn down.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import warnings
from collections.abc import Callable
from typing import Any

import mujoco

from irp6_mj.errors import Irp6Error

VIEWER_START_TIMEOUT = 20.0
"""Seconds [s] to wait for the viewer window before giving up."""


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

    @property
    def viewport(self) -> Any:
        return self.handle.viewport

    def set_images(self, images: Any) -> None:
        self.handle.set_images(images)

    def set_texts(self, texts: Any) -> None:
        self.handle.set_texts(texts)

    def close(self, timeout: float = 5.0) -> None:
        self.handle.close()
        for t in self.threads:
            t.join(timeout)


def launch_viewer(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    timeout: float = VIEWER_START_TIMEOUT,
    *,
    key_callback: Callable[[int], None] | None = None,
) -> ViewerSession:
    """Open :func:`mujoco.viewer.launch_passive` on ``model``/``data`` (``key_callback`` gets
    each key pressed in the window).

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
            handle = mujoco.viewer.launch_passive(
                model, data, key_callback=key_callback, show_left_ui=False, show_right_ui=False
            )
            result.put((True, handle))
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
