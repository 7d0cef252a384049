"""OpenGL backend probing for off-screen rendering.

Rendering goes through :class:`mujoco.Renderer`, whose OpenGL context comes from the
backend named by ``MUJOCO_GL`` (:mod:`irp6_mj` picks ``egl`` unless the user chose;
on a machine without a GPU, EGL runs through Mesa's llvmpipe). When no context can be
made, :class:`~irp6_mj.errors.RenderError` says which backends to try (:data:`GL_HINT`).
"""

from __future__ import annotations

import os
import warnings

import mujoco

from irp6_mj.errors import ParameterError, RenderError

GL_HINT = "try MUJOCO_GL=egl (GPU, or Mesa's llvmpipe on a CPU) or MUJOCO_GL=osmesa (needs libOSMesa)"
"""The backends a :class:`~irp6_mj.errors.RenderError` suggests."""

_FAILED: list[str] = []
"""The first context failure of GLFW in this process: once it is there, no context is tried
again here. After a failed GLFW initialisation (the backend ``MUJOCO_GL`` unset, ``glfw``,
``glx`` or ``1`` give) a second attempt aborts the whole process inside the GL library
(``libc++abi: __cxa_guard_acquire detected recursive initialization``), and MuJoCo keeps
the backend it picked when it was imported, whatever ``MUJOCO_GL`` says by then. (EGL and
OSMesa report a failure each time; they may be tried again.)"""


def gl_backend() -> str:
    """The OpenGL backend MuJoCo uses in this process: ``glfw``, ``egl`` or ``osmesa``, the
    one it picked from ``MUJOCO_GL`` when it was imported (where MuJoCo does not say, the
    ``MUJOCO_GL`` value, ``"default"`` if unset)."""
    module = getattr(getattr(mujoco, "GLContext", None), "__module__", None) or ""
    if module.startswith("mujoco.") and module.count(".") == 1:
        return module.split(".", 1)[1]
    return os.environ.get("MUJOCO_GL", "") or "default"


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """Create a :class:`mujoco.Renderer`, turning a GL failure into :class:`RenderError`.

    Args:
        model: the model to render; its off-screen buffer must be at least ``width`` x
            ``height`` (see :class:`~irp6_mj.visual.renderer.FrameRenderer`, which enlarges it on a copy).
        width, height: image size [px].

    Raises:
        RenderError: if no OpenGL context can be created (one line, naming the backends), or
            if GLFW could not make one earlier in this process (with any ``MUJOCO_GL`` since).
        ParameterError: if the image is larger than the model's off-screen buffer.
    """
    buf = (model.vis.global_.offwidth, model.vis.global_.offheight)
    if width > buf[0] or height > buf[1]:
        raise ParameterError(
            f"image {width} x {height} px exceeds the model's off-screen buffer {buf[0]} x {buf[1]} px; "
            "use FrameRenderer (it enlarges the buffer) or set <visual><global offwidth/offheight>"
        )
    if _FAILED:  # GLFW again (MuJoCo keeps its first backend): the attempt would abort the process
        raise RenderError(f"{_FAILED[0]} (failed earlier in this process, which cannot retry it: start a new "
                          "process with another MUJOCO_GL)")  # fmt: skip
    backend = gl_backend()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw reports its failures as warnings first
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # FatalError, ImportError, RuntimeError, EGL/OSMesa errors ...
        text = str(exc).strip()
        first = text.splitlines()[0] if text else type(exc).__name__
        text = (f"cannot create an OpenGL context for off-screen rendering with MuJoCo's {backend} backend "
                f"({type(exc).__name__}: {first}); {GL_HINT}, set before Python starts (MuJoCo reads it once, when "
                "it is imported)")  # fmt: skip
        if backend == "glfw":
            _FAILED.append(text)
        raise RenderError(text) from None


def check_gl(model: mujoco.MjModel | None = None) -> str:
    """Check that off-screen rendering works by rendering one small frame.

    Args:
        model: model to render (default: a one-box scene).

    Returns:
        One line naming the backend and, when PyOpenGL can tell, the GL renderer.

    Raises:
        RenderError: if no OpenGL context can be created or the frame comes back blank.
    """
    if model is None:
        model = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><light pos="0 0 2"/><geom type="box" size=".1 .1 .1" rgba="1 0 0 1"/>'
            "</worldbody></mujoco>"
        )
    renderer = make_renderer(model, 64, 48)
    try:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        renderer.update_scene(data)
        img = renderer.render()
        info = ""
        try:
            from OpenGL import GL

            name = GL.glGetString(GL.GL_RENDERER)
            version = GL.glGetString(GL.GL_VERSION)
            if name:
                info = f": {name.decode()} / OpenGL {version.decode() if version else '?'}"
        except Exception:  # PyOpenGL absent or bound to another platform: name unknown
            pass
    finally:
        renderer.close()
    if img is None or img.size == 0 or int(img.max()) == 0:
        raise RenderError(f"the OpenGL context of MuJoCo's {gl_backend()} backend renders blank frames; {GL_HINT}")
    return f"MUJOCO_GL={gl_backend()}{info}"
