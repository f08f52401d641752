"""Shared test set-up: headless GL before MuJoCo is imported, and restoring the native controller."""

from __future__ import annotations

import os

# Before anything imports mujoco: offscreen rendering through EGL unless the caller chose otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):  # PyOpenGL must use the same platform (glfw: leave unset)
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from collections.abc import Iterator

import pytest


@pytest.fixture
def restore_native() -> Iterator[None]:
    """Reinstall the native ``mjcb_control`` dispatcher after the test, whatever the test installed.

    Use it in any test that calls ``drone_nav.control.reference.install()`` (after constructing its
    ``Simulation``, whose constructor installs the native dispatcher).
    """
    yield
    from drone_nav.control import native

    native.install()
