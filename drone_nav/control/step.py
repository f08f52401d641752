"""One call of the physics callback: rotor lag, controller loops, rotor forces, contact latch."""

from __future__ import annotations

from numba.extending import register_jitable

from drone_nav.control import cascade, rotor
from drone_nav.control import layout as L


@register_jitable
def physics_step(rp, cp, s, t: float, pos, quat, vel, omega, ncon: int, thrust, wrench) -> None:
    """Everything the physics callback does at simulation time ``t`` (s), in order.

    1. advance the rotor speeds to ``t``; 2. run the controller loops that are due; 3. rotor thrusts
    (N, into ``thrust`` (4,)) and drag wrench (world frame, into ``wrench`` (6,)); 4. latch a contact
    (``ncon > 0``) in ``s[S_CONTACT]``. Arrays as in :func:`drone_nav.control.cascade.update`.
    """
    rotor.advance(rp, s, t)
    cascade.update(cp, s, t, pos, quat, vel, omega)
    rotor.forces(rp, s, quat, vel, omega, thrust, wrench)
    if ncon > 0:
        s[L.S_CONTACT] = 1.0
