"""The paper's task as a gymnasium environment (one drone, one world per episode).

``gymnasium.make("drone_nav:DroneNav-v0")`` (the module prefix imports drone_nav, which registers the ids).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from drone_nav import gl, names, task
from drone_nav.config import DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.envs.core import ActionError, NavCore, WorldSource
from drone_nav.world.generate import default_world
from drone_nav.world.layout import World


def observation_space(cfg: EnvConfig) -> gym.spaces.Box:
    """Box of the observation: 4 unbounded task values, then ``n_rays`` ranges in [0, 1] (ranger mode) and
    ``ray_history`` x ``n_rays`` range changes, the guide (2) and the tracked movers (5 per slot), all in [-1, 1]."""
    low = np.full(cfg.obs_dim, -np.inf, dtype=np.float32)
    high = np.full(cfg.obs_dim, np.inf, dtype=np.float32)
    if cfg.obs_mode == "ranger":
        low[4:4 + cfg.n_rays], high[4:4 + cfg.n_rays] = 0.0, 1.0
        low[4 + cfg.n_rays:], high[4 + cfg.n_rays:] = -1.0, 1.0
    return gym.spaces.Box(low, high, dtype=np.float32)


class DroneNavEnv(gym.Env):
    """Fly from the start to the goal at constant height through the obstacles, fast, without touching.

    Action: (2,) in [-1, 1], the horizontal velocity command divided by ``max_command_speed``
    (clipped; another shape, NaN or inf raise ``ActionError``). Observation: see :func:`drone_nav.task.observation`.
    Reward: sum of the named terms of Eq. (15), each reported in ``info["reward/<term>"]``.
    ``info["outcome"]`` is one of ``drone_nav.task.OUTCOMES``; arrival, collision and leaving the
    arena terminate, ``max_episode_steps`` truncates; after either, ``step`` raises gymnasium's
    ``ResetNeeded`` until ``reset`` (no penalties keep accruing on a finished episode).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, world: World | WorldSource | Sequence[World] | None = None, env_cfg: EnvConfig | None = None,
                 drone_cfg: DroneConfig | None = None, render_mode: str | None = None,
                 width: int = 640, height: int = 480, camera: str = names.CHASE_CAMERA) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.env_cfg = EnvConfig() if env_cfg is None else env_cfg
        self.core = NavCore(default_world() if world is None else world, 1, env_cfg=self.env_cfg,
                            drone_cfg=drone_cfg, nthread=1)
        self.observation_space = observation_space(self.env_cfg)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.render_mode = render_mode
        self._render_size = (height, width)
        self._camera = camera
        self._renderer: mujoco.Renderer | None = None
        self._render_data: mujoco.MjData | None = None
        self._needs_reset = True

    @property
    def world(self) -> World:
        """The current episode's world."""
        return self.core.worlds[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode; ``seed`` re-seeds the start perturbations (and generated worlds)."""
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        obs = self.core.reset(np.array([0]))
        self._needs_reset = False
        return obs[0], {"world": self.world.name}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One control period (0.02 s at the defaults).

        Raises:
            gymnasium.error.ResetNeeded: before the first :meth:`reset`, or after an episode ended
                (terminated or truncated) until the next one.
            ActionError: ``action`` is not of shape (2,), or not finite.
        """
        if self._needs_reset:
            raise gym.error.ResetNeeded("DroneNavEnv.step: the episode has ended (or none started); call reset() "
                                        "before stepping again")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ActionError(f"action must have shape (2,) (the action space), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError(f"action must be finite, got {a.tolist()}")
        obs, reward, terms, code = self.core.step(a.reshape(1, 2))
        c = int(code[0])
        info: dict[str, Any] = {f"reward/{k}": float(v[0]) for k, v in terms.items()}
        info["outcome"] = task.OUTCOMES[c]
        info["is_success"] = c == task.ARRIVED
        terminated = c in (task.ARRIVED, task.COLLISION, task.OUT_OF_BOUNDS)
        truncated = c == task.TIMEOUT
        self._needs_reset = terminated or truncated
        return obs[0], float(reward[0]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """RGB frame (H, W, 3) uint8 from the chase camera, offscreen (EGL/OSMesa), shadows off."""
        if self.render_mode != "rgb_array":
            return None
        model = self.core.wm.model
        if self._renderer is None:
            h, w = self._render_size
            self._renderer = gl.make_renderer(model, w, h)
            self._render_data = mujoco.MjData(model)
        self.core.sim.batch.get_data(0, self._render_data)
        mujoco.mj_kinematics(model, self._render_data)
        mujoco.mj_comPos(model, self._render_data)  # the tracking camera follows the subtree centre of mass
        mujoco.mj_camlight(model, self._render_data)
        self._renderer.update_scene(self._render_data, camera=self._camera)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
