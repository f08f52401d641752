"""The plain-Python reference of the physics callback (same source as the native one, interpreted).

Use it to read or debug the controller, or in tests: :func:`install` makes it MuJoCo's control
callback (about 100x slower than :mod:`drone_nav.control.native`). Reads state through MuJoCo's
Python bindings instead of raw pointers, so agreement with the native callback also checks the
native struct offsets.
"""

from __future__ import annotations

import mujoco
import numpy as np

from drone_nav.control import layout as L
from drone_nav.control.step import physics_step


def callback(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """``mjcb_control`` in Python: same checks and the same step as the native dispatcher."""
    if m.nnumeric < 2 or m.nuserdata < L.STATE_SIZE:
        return
    a0, a1 = int(m.numeric_adr[0]), int(m.numeric_adr[1])
    rp = m.numeric_data[a0:a0 + L.ROTOR_SIZE]
    cp = m.numeric_data[a1:a1 + L.CTRL_SIZE]
    if rp[L.R_MAGIC] != L.MAGIC or cp[L.C_MAGIC] != L.MAGIC:
        return
    qa, va, ca, body = (int(rp[i]) for i in (L.R_QPOS, L.R_QVEL, L.R_CTRL, L.R_BODY))
    wrench = np.zeros(6)
    physics_step(rp, cp, d.userdata, float(d.time), d.qpos[qa:qa + 3], d.qpos[qa + 3:qa + 7],
                 d.qvel[va:va + 3], d.qvel[va + 3:va + 6], int(d.ncon), d.ctrl[ca:ca + 4], wrench)
    d.xfrc_applied[body] = wrench


def install() -> None:
    """Make the reference the process-global control callback."""
    mujoco.set_mjcb_control(callback)
