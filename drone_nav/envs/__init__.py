"""Environments: the gymnasium env (one drone) and the batched TorchRL env, over one task engine.

Registered ids: ``DroneNav-v0`` (paper 4-D state, the default world), ``DroneNavRanger-v0`` (range
rays, a new random-style world every episode), and ``DroneNav-<style>-v0`` per generator style (paper
state, a fixed world of that style, seed 0).
"""

from __future__ import annotations

import gymnasium as gym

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


def _register() -> None:
    from drone_nav.world.generate import STYLES

    if "DroneNav-v0" in gym.registry:
        return
    gym.register("DroneNav-v0", entry_point="drone_nav.envs.gym_env:DroneNavEnv")
    gym.register("DroneNavRanger-v0", entry_point="drone_nav.envs:_make_ranger")
    for style in STYLES:
        gym.register(f"DroneNav-{style}-v0", entry_point="drone_nav.envs:_make_style", kwargs={"style": style})


_register()
