"""drone_nav: MuJoCo simulator and TorchRL trainer for agile quadrotor flight through cluttered worlds.

Rebuilds Liu & Suzuki, "Model-Free Guidance Method for Drones in Complex Environments Using Direct
Policy Exploration and Optimization" (Drones 2023, 7, 514) on MuJoCo, with the cascaded low-level
controller running natively inside ``mj_step``.
"""

from __future__ import annotations

__version__ = "0.1.0"

from drone_nav import gl as _gl  # before anything of ours imports mujoco

_gl.guard()  # an unusable MUJOCO_GL must not break runs that render nothing (drone_nav/gl.py)
