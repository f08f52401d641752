"""The RotorS rotor model, as pure functions: first-order motor lag, thrust, drag and rolling moment.

This is the airframe's physics (not the controller); it runs in the same physics callback because
MuJoCo has no asymmetric motor lag or velocity-dependent rotor drag of its own. Parameters in ``rp``
(see :mod:`drone_nav.control.layout`, ``R_*``); rotor speeds are state in ``s[S_W:S_W+4]`` (rad/s).
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

from drone_nav.control import layout as L


@register_jitable
def advance(rp, s, t: float) -> None:
    """Integrate the motor lag exactly from ``s[S_T_MOTOR]`` to ``t`` (s) under the held setpoints.

    omega <- omega_sp + (omega - omega_sp) exp(-dt / tau), tau = tau_up when speeding up, else tau_down.
    A call at the same time as the last one changes nothing.
    """
    dt = t - s[L.S_T_MOTOR]
    if dt > 0.0:
        for i in range(4):
            w = s[L.S_W + i]
            wsp = s[L.S_WSP + i]
            tau = rp[L.R_TAU_UP] if wsp > w else rp[L.R_TAU_DOWN]
            s[L.S_W + i] = wsp + (w - wsp) * math.exp(-dt / tau)
    s[L.S_T_MOTOR] = t


@register_jitable
def forces(rp, s, quat, vel, omega, thrust, wrench) -> None:
    """Rotor thrusts (N, one per actuator) and the rotor drag wrench on the body.

    ``quat`` (4,) body-to-world, ``vel`` (3,) m/s world, ``omega`` (3,) rad/s body. Writes
    ``thrust`` (4,) N and ``wrench`` (6,) = world-frame force (N) and torque (N m) about the centre of
    mass ``rp[R_COM:R_COM + 3]`` (body frame, m, where MuJoCo applies ``xfrc_applied``): per rotor, drag
    F = -|w| c_d v_perp at the hub and rolling moment M = -|w| c_rm v_perp, v_perp the hub's air velocity
    in the rotor plane (body z is the rotor axis).
    """
    qw, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    # Rotation matrix body -> world.
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    # Body-frame velocity of the centre of mass.
    bvx = r00 * vel[0] + r10 * vel[1] + r20 * vel[2]
    bvy = r01 * vel[0] + r11 * vel[1] + r21 * vel[2]
    wx, wy, wz = omega[0], omega[1], omega[2]
    kf = rp[L.R_KF]
    cd = rp[L.R_DRAG]
    crm = rp[L.R_ROLL]
    fx = 0.0
    fy = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for i in range(4):
        w = s[L.S_W + i]
        thrust[i] = kf * w * w
        hx = rp[L.R_HUB + 3 * i]
        hy = rp[L.R_HUB + 3 * i + 1]
        hz = rp[L.R_HUB + 3 * i + 2]
        # Hub air velocity in the rotor plane: v + omega x r, z component dropped.
        vpx = bvx + wy * hz - wz * hy
        vpy = bvy + wz * hx - wx * hz
        aw = abs(w)
        dfx = -aw * cd * vpx
        dfy = -aw * cd * vpy
        fx += dfx
        fy += dfy
        # r x F (F has no z component) plus the rolling moment.
        tx += -hz * dfy - aw * crm * vpx
        ty += hz * dfx - aw * crm * vpy
        tz += hx * dfy - hy * dfx
    # MuJoCo applies the wrench at the body's centre of mass c (rp[R_COM:], body frame): the torque above
    # is about the body origin, so subtract c x F (F = (fx, fy, 0)).
    cx = rp[L.R_COM]
    cy = rp[L.R_COM + 1]
    cz = rp[L.R_COM + 2]
    tx += cz * fy
    ty -= cz * fx
    tz -= cx * fy - cy * fx
    wrench[0] = r00 * fx + r01 * fy
    wrench[1] = r10 * fx + r11 * fy
    wrench[2] = r20 * fx + r21 * fy
    wrench[3] = r00 * tx + r01 * ty + r02 * tz
    wrench[4] = r10 * tx + r11 * ty + r12 * tz
    wrench[5] = r20 * tx + r21 * ty + r22 * tz

