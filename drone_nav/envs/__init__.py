"""Environments: the gymnasium env (one drone) and the batched TorchRL env, over one task engine.

The gymnasium ids (``DroneNav-v0``, ``DroneNavRanger-v0``, ``DroneNav-<style>-v0``) are registered by
``import drone_nav`` itself (:data:`drone_nav.GYM_IDS`), so ``gymnasium.make("drone_nav:DroneNav-v0")`` works;
``_make_style`` and ``_make_ranger`` below are their entry points.
"""

from __future__ import annotations

from drone_nav.envs.core import ActionError, FixedWorld, GeneratedWorlds, MixedWorlds, NavCore, WorldList
from drone_nav.envs.gym_env import DroneNavEnv

__all__ = ["ActionError", "DroneNavEnv", "FixedWorld", "GeneratedWorlds", "MixedWorlds", "NavCore", "WorldList"]


def _make_style(style: str, obs_mode: str = "paper", **kwargs: object) -> DroneNavEnv:
    import numpy as np

    from drone_nav.config.env import EnvConfig
    from drone_nav.config.world import WorldConfig
    from drone_nav.world.generate import generate

    world = generate(WorldConfig(style=style), np.random.default_rng(0))
    return DroneNavEnv(world, env_cfg=EnvConfig(obs_mode=obs_mode), **kwargs)  # type: ignore[arg-type]


def _make_ranger(**kwargs: object) -> DroneNavEnv:
    from drone_nav.config.env import EnvConfig
    from drone_nav.config.world import WorldConfig

    return DroneNavEnv(GeneratedWorlds(WorldConfig()), env_cfg=EnvConfig(obs_mode="ranger"), **kwargs)  # type: ignore[arg-type]

