"""Analytic horizontal range rays against vertical cylinders, optionally inflated (a C-space range sensor).

``EnvConfig.ray_inflate = m > 0`` makes the range rays report the distance the drone's centre can travel
along each ray before coming within ``m`` of a cylinder's surface, i.e. rays cast against every cylinder
grown by ``m`` (with ``m`` = the footprint radius, the distance to contact). A navigation stack gets the
same from a map or a point cloud with costmap inflation. Two things change against the physical lidar of
``ray_inflate = 0`` (``mujoco.batch`` rays against the obstacle geoms): a thin post can no longer slip
between two rays (a 0.25 m post grown by 0.36 m is seen by 10-degree rays out to 7 m), and a reading is a
clearance. Only cylinders (static and moving) are modelled, so worlds with mesh obstacles need
``ray_inflate = 0``.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=False, fastmath=False)
def circle_ray_distances(origin: np.ndarray, dirs: np.ndarray, circles: np.ndarray, max_range: float) -> np.ndarray:
    """Distances (N, R) from ``origin`` (N, 3) along unit horizontal ``dirs`` (R, 2) to the nearest circle.

    ``circles`` (N, M, 4): x, y, radius (<= 0: unused slot), top height (a ray from above it misses), m.
    A ray that misses everything within ``max_range`` reads -1 (MuJoCo's convention); an origin inside a
    circle reads 0 on every ray.
    """
    n, r = origin.shape[0], dirs.shape[0]
    m = circles.shape[1]
    out = np.full((n, r), -1.0)
    for i in range(n):
        ox, oy, oz = origin[i, 0], origin[i, 1], origin[i, 2]
        for j in range(m):
            rad = circles[i, j, 2]
            if rad <= 0.0 or oz > circles[i, j, 3] or oz < 0.0:
                continue
            cx, cy = circles[i, j, 0] - ox, circles[i, j, 1] - oy
            c2 = cx * cx + cy * cy - rad * rad
            if c2 <= 0.0:  # inside
                for k in range(r):
                    out[i, k] = 0.0
                continue
            if np.sqrt(cx * cx + cy * cy) - rad > max_range:
                continue
            for k in range(r):
                b = cx * dirs[k, 0] + cy * dirs[k, 1]  # projection of the centre on the ray
                if b <= 0.0:
                    continue
                disc = b * b - c2
                if disc < 0.0:
                    continue
                t = b - np.sqrt(disc)
                if t <= max_range and (out[i, k] < 0.0 or t < out[i, k]):
                    out[i, k] = t
    return out
