"""World -> model: any arena size compiles, and the top camera sees the whole arena."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from drone_nav import names
from drone_nav.world import default_world
from drone_nav.world.build import build_model


@pytest.mark.parametrize("side", [6.0, 16.0, 160.0, 171.0, 200.0, 2000.0])
def test_any_arena_size_builds_and_the_top_view_covers_it(side: float) -> None:
    w = default_world().with_cylinders(np.zeros((0, 4))).replace(
        goal=np.array([2.0, 0.5, 1.0]), bounds=np.array([-2.0, -2.0, side - 2.0, 0.5 * side - 2.0]))
    model = build_model(w).model
    cam = model.camera(names.TOP_CAMERA)
    pos, fovy = model.cam_pos[cam.id], float(model.cam_fovy[cam.id])
    np.testing.assert_allclose(pos[:2], [0.5 * side - 2.0, 0.25 * side - 2.0])
    if model.cam_projection[cam.id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC:
        view = fovy  # orthographic: the view height in metres
    else:
        view = 2.0 * pos[2] * np.tan(np.radians(0.5 * fovy))  # the floor's extent seen from the camera's height
        assert pos[2] > 20.0  # above any obstacle
        assert pos[2] < model.vis.map.zfar * model.stat.extent  # the floor lies within the far clip plane
    assert fovy < 180.0
    assert view >= side  # the larger side, with a margin
    assert view <= 1.1 * side
