"""A stand-in for mujoco.viewer's passive Handle, for the viewer's tests (no display needed)."""

from __future__ import annotations

import contextlib

import mujoco


class ViewerHandle:
    """Records the images it is given, presses ``keys[i]`` after sync i, and closes itself
    after ``frames`` syncs; with ``sim`` set, records the loop's time at every sync."""

    def __init__(self, model, key_callback, frames, keys=None, *, maxgeom=2000, viewport=(853, 533)):
        self.model, self.key_callback = model, key_callback
        self.user_scn = mujoco.MjvScene(model, maxgeom)
        self.viewport = mujoco.MjrRect(0, 0, *viewport)
        self.frames, self.syncs, self.closed, self.keys = frames, 0, False, dict(keys or {})
        self.images: list = []
        self.times: list[float] = []
        self.sim = None

    def is_running(self):
        return self.syncs < self.frames

    @contextlib.contextmanager
    def lock(self):
        yield

    def set_images(self, images):
        self.images.append(images)

    def sync(self):
        self.syncs += 1
        if self.sim is not None:
            self.times.append(self.sim.loop.time)
        if self.syncs in self.keys:
            self.key_callback(self.keys[self.syncs])

    def close(self):
        self.closed = True
