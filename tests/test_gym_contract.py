"""The single-drone gymnasium env keeps gymnasium's contract: no steps on a finished episode, single-env shapes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from drone_nav.config.env import EnvConfig
from drone_nav.envs import ActionError, DroneNavEnv
from drone_nav.world import default_world


def test_step_after_the_episode_ended_needs_a_reset() -> None:
    world = default_world().with_cylinders(np.array([[3.0, 3.0, 0.5, 3.0]]))  # a post on the diagonal
    env = DroneNavEnv(world, env_cfg=EnvConfig(start_noise=0.0))
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2))  # before the first reset
    env.reset(seed=0)
    # Straight into the post: a collision ends the episode.
    for _ in range(400):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 1.0]))
        if terminated or truncated:
            break
    assert terminated and info["outcome"] == "collision" and reward < 0
    for _ in range(2):  # no more penalties: the env refuses until reset
        with pytest.raises(gym.error.ResetNeeded, match="reset"):
            env.step(np.zeros(2))
    obs, _ = env.reset(seed=1)
    assert obs.shape == (4,)
    env.step(np.zeros(2))  # a fresh episode steps again


def test_truncation_also_needs_a_reset() -> None:
    env = DroneNavEnv(default_world(), env_cfg=EnvConfig(max_episode_steps=3))
    env.reset(seed=0)
    out = [env.step(np.zeros(2)) for _ in range(3)]
    assert out[-1][3] and not any(o[3] for o in out[:-1])
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2))


@pytest.mark.parametrize("shape", [(3,), (1, 2), (2, 1), (), (4,)])
def test_action_shape_errors_speak_the_single_envs_shape(shape: tuple[int, ...]) -> None:
    env = DroneNavEnv(default_world())
    env.reset(seed=0)
    with pytest.raises(ActionError, match=r"action must have shape \(2,\) .*got " + repr(shape).replace("(", r"\(")
                       .replace(")", r"\)")):
        env.step(np.zeros(shape))
    with pytest.raises(ActionError, match=r"action must be finite, got \[nan, 0\.0\]"):
        env.step(np.array([np.nan, 0.0]))
    env.step(np.zeros(2))  # the refused actions changed nothing: the episode goes on
