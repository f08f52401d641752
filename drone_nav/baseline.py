"""The paper's comparison: a conventional planner + tracker pipeline on the same airframe and controller.

Plan: shortest collision-free path on the known obstacle map (8-connected grid search on obstacles
inflated by the drone's footprint plus a margin, then line-of-sight smoothing; see
:mod:`drone_nav.world.solvable`). Track: pure pursuit of a carrot ``lookahead`` metres ahead along
the path with a proportional speed law capped at the speed limit, sent as velocity setpoints to the
same cascaded low-level controller the policy uses.
"""

from __future__ import annotations

import numpy as np

from drone_nav.config.baseline import BaselineConfig
from drone_nav.world.layout import World
from drone_nav.world.solvable import smoothed_shortest_path

MIN_APPROACH_SPEED = 0.3
"""Speed floor of the approach law near the goal, m/s (so the drone always reaches the goal radius)."""


class PlanningError(RuntimeError):
    """No collision-free path exists for the baseline's footprint."""


def plan(world: World, start_xy: np.ndarray, cfg: BaselineConfig) -> np.ndarray:
    """Waypoints (P, 2) m from ``start_xy`` to the goal, clear of obstacles by footprint + margin."""
    w = world.replace(start=np.array([start_xy[0], start_xy[1], world.start[2]]))
    found = smoothed_shortest_path(w, cfg.drone_radius + cfg.margin, cfg.resolution)
    if found is None:
        found = smoothed_shortest_path(w, cfg.drone_radius, cfg.resolution)  # try without the margin
    if found is None:
        raise PlanningError(f"baseline: no path in world {world.name!r} for a {cfg.drone_radius} m footprint")
    return found[0]


def carrot(path: np.ndarray, pos: np.ndarray, lookahead: float) -> tuple[np.ndarray, float]:
    """The point ``lookahead`` m along ``path`` (P, 2) beyond the point closest to ``pos`` (2,), and the
    remaining path length from the closest point to the end (m)."""
    seg = np.diff(path, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    lens = np.maximum(seg_len, 1e-12)
    t = np.clip(np.einsum("ij,ij->i", pos - path[:-1], seg) / lens**2, 0.0, 1.0)
    closest = path[:-1] + t[:, None] * seg
    k = int(np.argmin(np.linalg.norm(closest - pos, axis=1)))
    s_along = np.concatenate([[0.0], np.cumsum(seg_len)])
    s = s_along[k] + t[k] * seg_len[k]
    remaining = s_along[-1] - s
    target = min(s + lookahead, s_along[-1])
    j = min(int(np.searchsorted(s_along, target, side="right")) - 1, len(seg) - 1)
    u = (target - s_along[j]) / max(seg_len[j], 1e-12)
    return path[j] + u * seg[j], remaining


class BaselinePilot:
    """Planner + tracker for N environments of a :class:`~drone_nav.envs.core.NavCore`.

    ``reset(core, ids)`` plans for those environments' worlds from their actual start; calling the
    pilot with the core gives actions (N, 2) in [-1, 1] (velocity / max_command_speed).
    """

    def __init__(self, cfg: BaselineConfig | None = None) -> None:
        self.cfg = BaselineConfig() if cfg is None else cfg
        self.paths: dict[int, np.ndarray] = {}

    def reset(self, core: object, ids: np.ndarray) -> None:
        """Plan a path for each environment in ``ids``."""
        for i in np.asarray(ids).ravel():
            self.paths[int(i)] = plan(core.worlds[i], core.sim.pos[i, :2].copy(), self.cfg)  # type: ignore[attr-defined]

    def __call__(self, core: object, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 2) for the current states."""
        pos = core.sim.pos[:, :2]  # type: ignore[attr-defined]
        scale = core.env_cfg.max_command_speed  # type: ignore[attr-defined]
        out = np.zeros((len(pos), 2))
        for i, path in self.paths.items():
            c, remaining = carrot(path, pos[i], self.cfg.lookahead)
            d = c - pos[i]
            n = np.linalg.norm(d)
            speed = min(self.cfg.speed, self.cfg.kp * remaining + MIN_APPROACH_SPEED)
            if n > 1e-9:
                out[i] = d / n * speed / scale
        return np.clip(out, -1.0, 1.0)
