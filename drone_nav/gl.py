"""The OpenGL backend MuJoCo renders with (``MUJOCO_GL``), checked before MuJoCo is imported.

MuJoCo picks its backend when it is imported: an unknown ``MUJOCO_GL`` (or one whose library is missing)
breaks ``import mujoco`` and so every run, even one that renders nothing. :func:`guard` (run by
``import drone_nav``, before anything of ours imports MuJoCo) probes the backend; if it cannot work it
records why and sets ``MUJOCO_GL=disable`` for this process, so training and evaluation without video
run normally. Only a request to render (:func:`require`: ``eval --video``, the gym env's ``render()``,
:func:`drone_nav.render.render_frames`) then fails, with one line naming the backend and the package
to install (:class:`RenderError`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import numbers
import os
import sys
from typing import Any

DISABLED = ("disable", "disabled", "off", "false", "0")
"""MUJOCO_GL values that turn MuJoCo's rendering off."""
LIBRARIES = {"egl": ("EGL", "libEGL.so.1", "libegl1 libegl-mesa0 libgl1-mesa-dri"),
             "osmesa": ("OSMesa", "libOSMesa.so.8", "libosmesa6")}
"""Backend -> (ctypes library name, fallback soname, Debian/Ubuntu packages that provide it)."""
OTHER_BACKENDS = ("", "glfw", "glx", "enable", "enabled", "on", "true", "1")
"""Values MuJoCo also accepts on Linux (not probed: they need a display)."""

problem: str | None = None
"""Why rendering cannot work in this process (set by :func:`guard`), or None."""


class RenderError(RuntimeError):
    """Rendering was asked for but the OpenGL backend cannot work (the message names it and the fix)."""


def probe(value: str, libraries: dict[str, tuple[str, str, str]] | None = None) -> str | None:
    """Why backend ``value`` (a ``MUJOCO_GL`` value) cannot render, or None when it may work."""
    libs = LIBRARIES if libraries is None else libraries
    v = value.lower().strip()
    if v in DISABLED:
        return "rendering is disabled (set MUJOCO_GL=egl or osmesa to render offscreen)"
    if v in libs:
        name, soname, packages = libs[v]
        try:
            ctypes.CDLL(ctypes.util.find_library(name) or soname)
        except OSError as err:
            return f"cannot load the {v} library ({err}); install it (apt-get install -y {packages}) or choose " \
                   f"another backend ({', '.join(sorted(set(libs) - {v}))})"
        return None
    if v in OTHER_BACKENDS:
        return None
    return "not a backend MuJoCo knows; use egl or osmesa (headless) or glfw (a display)"


def guard() -> None:
    """Before MuJoCo is imported: if ``MUJOCO_GL`` names a backend that cannot work, record why in
    :data:`problem` and set ``MUJOCO_GL=disable`` (so ``import mujoco`` works). No-op once MuJoCo is loaded."""
    global problem
    value = os.environ.get("MUJOCO_GL")
    if value is None or "mujoco" in sys.modules:
        return
    reason = probe(value)
    if reason is not None:
        problem = f"MUJOCO_GL={value!r}: {reason}"
        if value.lower().strip() not in DISABLED:
            os.environ["MUJOCO_GL"] = "disable"


def choose_headless(default: str = "egl") -> None:
    """Default ``MUJOCO_GL`` to ``default`` (and ``PYOPENGL_PLATFORM`` to match) unless the user chose one,
    then :func:`guard`. For CLIs, before MuJoCo is imported."""
    if "mujoco" in sys.modules:
        return
    os.environ.setdefault("MUJOCO_GL", default)
    if os.environ["MUJOCO_GL"] in LIBRARIES:
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    guard()


def require() -> None:
    """Raise :class:`RenderError` if this process cannot render (see :func:`guard`)."""
    if problem is not None:
        raise RenderError(f"cannot render: {problem}")


def check_size(model: Any, width: int, height: int) -> None:
    """A view of ``width`` x ``height`` pixels must fit the model's offscreen buffer (``<visual><global
    offwidth offheight>``, 1280 x 720 in ``assets/iris.xml``). Raises ValueError saying which limit."""
    ow, oh = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
    for what, v, top in (("width", width, ow), ("height", height, oh)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 1 <= v <= top:
            raise ValueError(f"{what} must be an integer in [1, {top}] pixels (the model's offscreen buffer is "
                             f"{ow} x {oh}, assets/iris.xml <visual><global>), got {v!r}")


def make_renderer(model: Any, width: int, height: int) -> Any:
    """An offscreen renderer of ``width`` x ``height`` (checked by :func:`check_size`).

    Raises:
        ValueError: the size does not fit the offscreen buffer.
        RenderError: no working OpenGL backend (one line naming ``MUJOCO_GL`` and the fix).
    """
    import mujoco

    check_size(model, width, height)
    require()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # ImportError/OSError/RuntimeError/FatalError from the GL backend
        backend = os.environ.get("MUJOCO_GL", "(unset: glfw)")
        text = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise RenderError(f"cannot render with MUJOCO_GL={backend!r}: {type(err).__name__}: {text}; headless "
                          "machines need EGL (apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri, "
                          "MUJOCO_GL=egl) or OSMesa (libosmesa6, MUJOCO_GL=osmesa)") from err
