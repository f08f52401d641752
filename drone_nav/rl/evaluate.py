"""Deterministic policy evaluation: N drones, one episode each, mean action (no exploration noise)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from drone_nav import task


@dataclass(frozen=True)
class EvalResult:
    """Outcome rates over ``episodes`` episodes (fractions in [0, 1]) and times (s)."""

    episodes: int
    """Episodes evaluated."""
    success: float
    """Fraction that arrived at the goal without collision."""
    collision: float
    """Fraction that crashed (contact or too low)."""
    out_of_bounds: float
    """Fraction that left the arena."""
    timeout: float
    """Fraction still flying at the episode limit."""
    mean_return: float
    """Mean episode return."""
    mean_time_to_goal: float
    """Mean flight time of the successful episodes, s (nan if none)."""

    def to_dict(self) -> dict[str, float]:
        """Plain dict."""
        return asdict(self)


@torch.no_grad()
def evaluate(env: EnvBase, policy: TensorDictModuleBase, control_period: float, seed: int | None = None) -> EvalResult:
    """Fly one episode in each of ``env``'s N drones with the policy's deterministic (mean) action.

    ``env`` must auto-reset nothing itself (a :class:`~drone_nav.envs.torchrl_env.DroneNavBatchEnv`, possibly
    transformed); finished drones keep flying but only their first outcome counts. ``control_period``: s per
    step. ``seed`` reseeds the env's start perturbations first (the same episodes at every evaluation).
    """
    if seed is not None:
        env.set_seed(seed, static_seed=True)
    n = env.batch_size[0]
    max_steps = env.base_env.env_cfg.max_episode_steps if hasattr(env, "base_env") else env.env_cfg.max_episode_steps
    outcome = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    ret = np.zeros(n)
    alive = np.ones(n, dtype=bool)
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for t in range(max_steps):
            td = env.step(policy(td))
            nxt = td["next"]
            ret[alive] += nxt["reward"].reshape(n).numpy()[alive]
            done = nxt["done"].reshape(n).numpy() & alive
            outcome[done] = nxt["outcome"].reshape(n).numpy()[done]
            steps[done] = t + 1
            alive &= ~done
            if not alive.any():
                break
            td = step_mdp(td)
    outcome[alive] = task.TIMEOUT
    arrived = outcome == task.ARRIVED
    return EvalResult(
        episodes=n,
        success=float(arrived.mean()),
        collision=float((outcome == task.COLLISION).mean()),
        out_of_bounds=float((outcome == task.OUT_OF_BOUNDS).mean()),
        timeout=float((outcome == task.TIMEOUT).mean()),
        mean_return=float(ret.mean()),
        mean_time_to_goal=float(steps[arrived].mean() * control_period) if arrived.any() else float("nan"),
    )
