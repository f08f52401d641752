"""drone_nav: MuJoCo simulator and TorchRL trainer for agile quadrotor flight through cluttered worlds.

Rebuilds Liu & Suzuki, "Model-Free Guidance Method for Drones in Complex Environments Using Direct
Policy Exploration and Optimization" (Drones 2023, 7, 514) on MuJoCo, with the cascaded low-level
controller running natively inside ``mj_step``.

``import drone_nav`` registers the gymnasium ids (:data:`GYM_IDS`), so ``gymnasium.make("drone_nav:DroneNav-v0")``
works as gymnasium documents for third-party packages; the environments themselves (and MuJoCo) are only
imported when one is made.
"""

from __future__ import annotations

__version__ = "0.1.0"

from drone_nav import gl as _gl  # before anything of ours imports mujoco

_gl.guard()  # an unusable MUJOCO_GL must not break runs that render nothing (drone_nav/gl.py)


def _register() -> tuple[str, ...]:
    """Register the gymnasium ids (idempotent); returns them.

    ``DroneNav-v0``: paper 4-D state, the default world. ``DroneNavRanger-v0``: range rays, a new
    random-style world every episode. ``DroneNav-<style>-v0`` per generator style: paper state, a fixed world
    of that style (seed 0). Entry points are strings: nothing heavy is imported until ``gymnasium.make``.
    """
    import gymnasium as gym

    from drone_nav.config.world import WORLD_STYLES

    ids = {"DroneNav-v0": ("drone_nav.envs.gym_env:DroneNavEnv", {}),
           "DroneNavRanger-v0": ("drone_nav.envs:_make_ranger", {})}
    ids.update({f"DroneNav-{s}-v0": ("drone_nav.envs:_make_style", {"style": s}) for s in WORLD_STYLES})
    for env_id, (entry_point, kwargs) in ids.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry_point, kwargs=kwargs)
    return tuple(ids)


GYM_IDS: tuple[str, ...] = _register()
"""The gymnasium ids ``import drone_nav`` registers (``gymnasium.make("drone_nav:<id>")``)."""
