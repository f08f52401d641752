"""The cascaded low-level controller of the paper (Figure 6, Eq. 10), as pure functions.

Velocity loop (50 Hz, PI) -> compensator/distributor R_sp = arctan(A_sp / g) with a tilt limit and the
collective thrust for altitude hold -> attitude loop (250 Hz, P) -> body-rate loop (1 kHz, PID) ->
mixer of Eq. (10) -> four rotor-speed setpoints.

Everything is explicit: gains in ``cp`` (see :mod:`drone_nav.control.layout`, ``C_*``), memory in the
state vector ``s`` (``S_*``), measurements as arguments. Nothing here imports MuJoCo or the env. The same
source is run interpreted (the reference, :mod:`drone_nav.control.reference`) and compiled by numba
inside the physics callback (:mod:`drone_nav.control.native`), so the two cannot drift apart.

Frames: world z up; body FLU (x forward, y left, z up). Rotor numbering of Eq. (10):
rotor 1 front-left (+x, +y), 2 front-right (+x, -y), 3 rear-right (-x, -y), 4 rear-left (-x, +y);
1 and 3 spin clockwise seen from above (yaw reaction +z), 2 and 4 counter-clockwise. With per-rotor
thrusts f_i = MT + sR_i MR + sP_i MP + sY_i MY (the rows of Eq. 10) the body moments are
tau_x = 4 a MR, tau_y = 4 a MP, tau_z = 4 km MY (a: hub offset along x and y), and MT is a quarter
of the collective thrust, so MT, MR, MP, MY are all in newtons of per-rotor thrust.

Saturation priority (each rotor thrust must stay in [0, f_max]): the collective thrust first (kept
within [r, f_max - r], r = attitude_reserve * f_max, so altitude holds under any attitude demand),
then roll/pitch (scaled into the room left around the collective, at least r), then yaw (scaled by
the largest factor in [0, 1] that still fits).

Loops are scheduled from simulation time ``t`` (s), not call counts: a loop runs when
``t >= t_next`` and then sets ``t_next`` to the next multiple of its period, so extra calls at the
same time (``mj_forward``) change nothing.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

from drone_nav.control import layout as L

MIX_R = (1.0, -1.0, -1.0, 1.0)
"""Roll column of Eq. (10)."""
MIX_P = (-1.0, -1.0, 1.0, 1.0)
"""Pitch column of Eq. (10)."""
MIX_Y = (1.0, -1.0, 1.0, -1.0)
"""Yaw column of Eq. (10)."""

_EPS_T = 1e-7  # s: tolerance on the loop schedule (float time accumulates rounding)


@register_jitable
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@register_jitable
def yaw_of(qw: float, qx: float, qy: float, qz: float) -> float:
    """Heading (rad, about world z) of a unit quaternion (w, x, y, z), ZYX convention."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@register_jitable
def _next_time(t: float, period: float) -> float:
    return (math.floor((t + _EPS_T) / period) + 1.0) * period


@register_jitable
def init(cp, s, t: float, z: float, yaw: float) -> None:
    """Initialise the controller memory in ``s`` at time ``t`` (s): hover, hold altitude and heading.

    If no setpoint was written (``s[S_SP_VALID] == 0``) the controller holds zero velocity at the
    default altitude and the current heading ``yaw`` (rad). ``z`` (m) is unused but kept for symmetry.
    """
    if s[L.S_SP_VALID] == 0.0:
        s[L.S_VX_SP] = 0.0
        s[L.S_VY_SP] = 0.0
        s[L.S_Z_SP] = cp[L.C_DEFAULT_ALT]
        s[L.S_YAW_SP] = yaw
        s[L.S_SP_VALID] = 1.0
    s[L.S_T_RATE] = t
    s[L.S_T_ATT] = t
    s[L.S_T_VEL] = t
    for i in range(L.S_I_VX, L.S_MY + 1):
        s[i] = 0.0
    s[L.S_FZ] = cp[L.C_MASS] * cp[L.C_G]
    s[L.S_MT] = 0.25 * s[L.S_FZ]
    w_hover = math.sqrt(s[L.S_MT] / cp[L.C_KF])
    for i in range(4):
        s[L.S_W + i] = w_hover
        s[L.S_WSP + i] = w_hover
    s[L.S_INIT] = 1.0


@register_jitable
def velocity_loop(cp, s, z: float, vx: float, vy: float, vz: float) -> None:
    """50 Hz: velocity error -> acceleration setpoint -> roll/pitch setpoints and vertical force.

    Inputs are world-frame height z (m) and velocity (m/s).
    """
    dt = cp[L.C_P_VEL]
    g = cp[L.C_G]
    # Horizontal PI with a limit on the acceleration norm (integrate only while unsaturated).
    vx_sp = s[L.S_VX_SP]
    vy_sp = s[L.S_VY_SP]
    vn = math.sqrt(vx_sp * vx_sp + vy_sp * vy_sp)
    if vn > cp[L.C_MAX_VXY]:
        vx_sp *= cp[L.C_MAX_VXY] / vn
        vy_sp *= cp[L.C_MAX_VXY] / vn
    ex = vx_sp - vx
    ey = vy_sp - vy
    kp = cp[L.C_KP_VXY]
    ki = cp[L.C_KI_VXY]
    ax = kp * ex + ki * s[L.S_I_VX]
    ay = kp * ey + ki * s[L.S_I_VY]
    amax = cp[L.C_MAX_AXY]
    norm = math.sqrt(ax * ax + ay * ay)
    if norm > amax:
        ax *= amax / norm
        ay *= amax / norm
    else:
        s[L.S_I_VX] += ex * dt
        s[L.S_I_VY] += ey * dt
    # Altitude hold: P on height -> vertical velocity setpoint -> PI -> vertical acceleration.
    vz_sp = _clip(cp[L.C_KP_Z] * (s[L.S_Z_SP] - z), -cp[L.C_MAX_VZ], cp[L.C_MAX_VZ])
    ez = vz_sp - vz
    az_raw = cp[L.C_KP_VZ] * ez + cp[L.C_KI_VZ] * s[L.S_I_VZ]
    az = _clip(az_raw, -cp[L.C_MAX_AZ], cp[L.C_MAX_AZ])
    if az == az_raw:
        s[L.S_I_VZ] += ez * dt
    # Compensator/distributor: R_sp = arctan(A_sp / g), with the tilt limit, in the frame of the
    # commanded heading (the attitude setpoint is built with it).
    c = math.cos(s[L.S_YAW_SP])
    sn = math.sin(s[L.S_YAW_SP])
    a_fwd = c * ax + sn * ay
    a_left = -sn * ax + c * ay
    gz = g + az
    tilt = cp[L.C_MAX_TILT]
    s[L.S_PITCH_SP] = _clip(math.atan2(a_fwd, gz), -tilt, tilt)
    s[L.S_ROLL_SP] = _clip(-math.atan2(a_left, math.sqrt(a_fwd * a_fwd + gz * gz)), -tilt, tilt)
    s[L.S_FZ] = cp[L.C_MASS] * gz
    s[L.S_NVEL] += 1.0


@register_jitable
def qmul(aw: float, ax: float, ay: float, az: float,
         bw: float, bx: float, by: float, bz: float) -> tuple[float, float, float, float]:
    """Hamilton product a * b of quaternions (w, x, y, z)."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@register_jitable
def attitude_loop(cp, s, qw: float, qx: float, qy: float, qz: float) -> None:
    """250 Hz: attitude error -> body-rate setpoints (rad/s), P control with tilt priority.

    The setpoint q_d (roll_sp, pitch_sp, yaw_sp; ZYX) is split as in PX4: first the shortest rotation
    that brings the thrust axis onto the desired one (full gain), then the remaining rotation about
    the thrust axis (heading), scaled by kp_att_yaw / kp_att_rp, so a large heading change never
    steals tilt authority (or altitude).
    """
    hr = 0.5 * s[L.S_ROLL_SP]
    hp = 0.5 * s[L.S_PITCH_SP]
    hy = 0.5 * s[L.S_YAW_SP]
    cr, sr = math.cos(hr), math.sin(hr)
    cpi, spi = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    # Full setpoint quaternion, ZYX (yaw, pitch, roll).
    dw = cy * cpi * cr + sy * spi * sr
    dx = cy * cpi * sr - sy * spi * cr
    dy = cy * spi * cr + sy * cpi * sr
    dz = sy * cpi * cr - cy * spi * sr
    # Thrust axes (body z in world) now and desired.
    zx, zy, zz = 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
    tx, ty, tz = 2.0 * (dx * dz + dw * dy), 2.0 * (dy * dz - dw * dx), 1.0 - 2.0 * (dx * dx + dy * dy)
    # Shortest rotation (world frame) from the current to the desired thrust axis.
    dot = zx * tx + zy * ty + zz * tz
    cx, cyy, cz = zy * tz - zz * ty, zz * tx - zx * tz, zx * ty - zy * tx
    rw = 1.0 + dot
    if rw < 1e-9:  # opposite axes: any perpendicular axis (body x)
        rw, cx, cyy, cz = 0.0, 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy + qw * qz), 2.0 * (qx * qz - qw * qy)
    n = math.sqrt(rw * rw + cx * cx + cyy * cyy + cz * cz)
    rw, cx, cyy, cz = rw / n, cx / n, cyy / n, cz / n
    # Reduced setpoint (tilt only) and the remaining heading rotation about body z.
    aw, ax, ay, az = qmul(rw, cx, cyy, cz, qw, qx, qy, qz)
    mw, _, _, mz = qmul(aw, -ax, -ay, -az, dw, dx, dy, dz)  # x, y ~ 0: a rotation about body z
    if mw < 0.0:
        mw, mz = -mw, -mz
    yaw_w = _clip(cp[L.C_KP_ATT_Y] / max(cp[L.C_KP_ATT_RP], 1e-9), 0.0, 1.0)
    half = yaw_w * math.atan2(mz, mw)
    fw, fx, fy, fz = qmul(aw, ax, ay, az, math.cos(half), 0.0, 0.0, math.sin(half))
    # Error e = conj(q) * q_d', body frame.
    ew, ex, ey, ez = qmul(qw, -qx, -qy, -qz, fw, fx, fy, fz)
    if ew < 0.0:
        ex, ey, ez = -ex, -ey, -ez
    k = 2.0 * cp[L.C_KP_ATT_RP]
    rrp = cp[L.C_MAX_RATE_RP]
    ry = cp[L.C_MAX_RATE_Y]
    s[L.S_P_SP] = _clip(k * ex, -rrp, rrp)
    s[L.S_Q_SP] = _clip(k * ey, -rrp, rrp)
    s[L.S_R_SP] = _clip(k * ez, -ry, ry)


@register_jitable
def rate_loop(cp, s, qx: float, qy: float, p: float, q: float, r: float) -> None:
    """1 kHz: body-rate PID -> moments -> Eq. (10) mixer -> rotor-speed setpoints (rad/s).

    ``p, q, r``: measured body rates (rad/s); ``qx, qy``: attitude quaternion parts (tilt compensation).
    """
    dt = cp[L.C_P_RATE]
    imax = cp[L.C_MAX_RATE_I]
    meas = (p, q, r)
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    for k in range(3):
        e = s[L.S_P_SP + k] - meas[k]
        ik = _clip(s[L.S_I_P + k] + e * dt, -imax, imax)
        s[L.S_I_P + k] = ik
        deriv = -(meas[k] - s[L.S_P_PREV + k]) / dt
        s[L.S_P_PREV + k] = meas[k]
        a = cp[L.C_KP_RATE + k] * e + cp[L.C_KI_RATE + k] * ik + cp[L.C_KD_RATE + k] * deriv
        if k == 0:
            acc0 = a
        elif k == 1:
            acc1 = a
        else:
            acc2 = a
    jx, jy, jz = cp[L.C_JXX], cp[L.C_JYY], cp[L.C_JZZ]
    # Moments = J alpha + omega x J omega (gyroscopic compensation).
    tx = jx * acc0 + (jz - jy) * q * r
    ty = jy * acc1 + (jx - jz) * p * r
    tz = jz * acc2 + (jy - jx) * p * q
    arm = cp[L.C_ARM]
    mr = tx / (4.0 * arm)
    mp = ty / (4.0 * arm)
    my = tz / (4.0 * cp[L.C_KM])
    # Collective thrust: hold the vertical force whatever the tilt (cos(tilt) = R33).
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    r33 = max(r33, math.cos(cp[L.C_MAX_TILT]))
    mt = 0.25 * s[L.S_FZ] / r33
    fmax = cp[L.C_KF] * cp[L.C_WMAX] * cp[L.C_WMAX]
    # Priority 1: the collective (altitude), kept inside [reserve, fmax - reserve] so that roll and
    # pitch always keep at least `reserve` newtons of authority per rotor.
    reserve = cp[L.C_ATT_RESERVE] * fmax
    if 1.0 - 2.0 * (qx * qx + qy * qy) < math.cos(cp[L.C_MAX_TILT]):
        # Tilted past the limit (an upset, e.g. braking hard): roll/pitch come first until it is back,
        # else the collective (held high by the altitude loop) leaves too little authority to stop
        # the rotation and the drone rolls on to ~65 degrees and falls (measured before this branch).
        reserve = max(reserve, min(abs(mr) + abs(mp), 0.5 * fmax))
    mt = _clip(mt, reserve, fmax - reserve)
    # Priority 2: the roll/pitch differential (+-(MR +- MP) per rotor: symmetric) scaled into the room
    # the collective leaves on both sides.
    room = min(mt, fmax - mt)
    need = abs(mr) + abs(mp)
    if need > room:
        mr *= room / need
        mp *= room / need
    # Priority 3: yaw scaled to whatever headroom is left.
    lam = 1.0
    for i in range(4):
        base = mt + MIX_R[i] * mr + MIX_P[i] * mp
        yi = MIX_Y[i] * my
        if yi > 0.0 and base + yi > fmax:
            lam = min(lam, (fmax - base) / yi)
        elif yi < 0.0 and base + yi < 0.0:
            lam = min(lam, -base / yi)
    lam = max(lam, 0.0)
    my *= lam
    s[L.S_MT] = mt
    s[L.S_MR] = mr
    s[L.S_MP] = mp
    s[L.S_MY] = my
    kf = cp[L.C_KF]
    wmax = cp[L.C_WMAX]
    for i in range(4):
        f = mt + MIX_R[i] * mr + MIX_P[i] * mp + MIX_Y[i] * my
        s[L.S_WSP + i] = _clip(math.sqrt(max(f, 0.0) / kf), 0.0, wmax)


@register_jitable
def update(cp, s, t: float, pos, quat, vel, omega) -> None:
    """Run every loop that is due at simulation time ``t`` (s).

    ``pos`` (3,) m and ``vel`` (3,) m/s world frame; ``quat`` (4,) (w, x, y, z) body-to-world;
    ``omega`` (3,) rad/s body frame. Updates the rotor-speed setpoints ``s[S_WSP:S_WSP+4]``.
    """
    qw, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    if s[L.S_INIT] == 0.0:
        init(cp, s, t, pos[2], yaw_of(qw, qx, qy, qz))
    if t + _EPS_T >= s[L.S_T_VEL]:
        velocity_loop(cp, s, pos[2], vel[0], vel[1], vel[2])
        s[L.S_T_VEL] = _next_time(t, cp[L.C_P_VEL])
    if t + _EPS_T >= s[L.S_T_ATT]:
        attitude_loop(cp, s, qw, qx, qy, qz)
        s[L.S_T_ATT] = _next_time(t, cp[L.C_P_ATT])
    if t + _EPS_T >= s[L.S_T_RATE]:
        rate_loop(cp, s, qx, qy, omega[0], omega[1], omega[2])
        s[L.S_T_RATE] = _next_time(t, cp[L.C_P_RATE])
