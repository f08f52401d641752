"""The velocity and attitude loops, their schedule and initialisation (drone_nav.control.cascade), on synthetic
states: pure functions, no simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from controller_params import LEVEL, hovering, params

from drone_nav.control import cascade
from drone_nav.control import layout as L

RP, CP = params()
G = CP[L.C_G]


def test_quaternion_helpers() -> None:
    for yaw in (0.0, 0.3, -1.2, 3.0):
        assert cascade.yaw_of(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)) == pytest.approx(yaw, abs=1e-12)
    # Roll and pitch do not change the heading (ZYX): yaw 0.5 then pitch 0.3.
    q = cascade.qmul(math.cos(0.25), 0.0, 0.0, math.sin(0.25), math.cos(0.15), 0.0, math.sin(0.15), 0.0)
    assert cascade.yaw_of(*q) == pytest.approx(0.5, abs=1e-12)
    i, j, k = (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(cascade.qmul(*i, *j), k)          # i j = k
    np.testing.assert_allclose(cascade.qmul(*j, *i), [0, 0, 0, -1])  # j i = -k
    np.testing.assert_allclose(cascade.qmul(*j, *k), i)
    np.testing.assert_allclose(cascade.qmul(*k, *i), j)
    np.testing.assert_allclose(cascade.qmul(2.0, 0, 0, 0, 0.5, 1.0, 2.0, 3.0), [1.0, 2.0, 4.0, 6.0])


def test_init_hovers_and_keeps_a_given_setpoint() -> None:
    s = np.zeros(L.STATE_SIZE)
    s[L.S_I_VX] = 5.0  # stale memory is cleared
    cascade.init(CP, s, 2.0, 0.3, 0.7)
    assert (s[L.S_VX_SP], s[L.S_VY_SP], s[L.S_Z_SP], s[L.S_YAW_SP]) == (0.0, 0.0, CP[L.C_DEFAULT_ALT], 0.7)
    assert s[L.S_SP_VALID] == 1.0 and s[L.S_INIT] == 1.0 and s[L.S_I_VX] == 0.0
    assert s[L.S_T_RATE] == s[L.S_T_ATT] == s[L.S_T_VEL] == 2.0
    np.testing.assert_allclose(s[L.S_FZ], CP[L.C_MASS] * G)
    np.testing.assert_allclose(s[L.S_W:L.S_W + 4], math.sqrt(CP[L.C_MASS] * G / 4 / CP[L.C_KF]))
    np.testing.assert_array_equal(s[L.S_WSP:L.S_WSP + 4], s[L.S_W:L.S_W + 4])
    s2 = np.zeros(L.STATE_SIZE)
    s2[L.S_VX_SP], s2[L.S_Z_SP], s2[L.S_YAW_SP], s2[L.S_SP_VALID] = 1.5, 2.5, -0.4, 1.0
    cascade.init(CP, s2, 0.0, 1.0, 0.7)
    assert (s2[L.S_VX_SP], s2[L.S_Z_SP], s2[L.S_YAW_SP]) == (1.5, 2.5, -0.4)


def _velocity(vx_sp: float, vy_sp: float, vel: tuple[float, float, float] = (0.0, 0.0, 0.0), z: float = 1.0,
              z_sp: float = 1.0, yaw_sp: float = 0.0) -> np.ndarray:
    s = hovering(CP, z=z_sp, yaw=yaw_sp)
    s[L.S_VX_SP], s[L.S_VY_SP] = vx_sp, vy_sp
    cascade.velocity_loop(CP, s, z, *vel)
    return s


def test_velocity_error_tilts_towards_it() -> None:
    """Small error: acceleration kp e, pitch atan(a_fwd / g) nose down for +x, roll for +y is negative (FLU)."""
    kp = CP[L.C_KP_VXY]
    s = _velocity(0.2, 0.0)
    assert s[L.S_PITCH_SP] == pytest.approx(math.atan2(kp * 0.2, G), rel=1e-12) and s[L.S_ROLL_SP] == 0.0
    np.testing.assert_allclose(s[L.S_I_VX], 0.2 * CP[L.C_P_VEL])  # integrates while unsaturated
    s = _velocity(0.0, 0.2)
    assert s[L.S_ROLL_SP] == pytest.approx(-math.atan2(kp * 0.2, G), rel=1e-12) and s[L.S_PITCH_SP] == 0.0
    s = _velocity(0.0, 0.0, vel=(0.2, 0.0, 0.0))  # moving forward with a zero setpoint: brake (nose up)
    assert s[L.S_PITCH_SP] < 0.0
    # Commanded heading 90 deg: a world-x error is to the drone's right, so it rolls right (positive).
    s = _velocity(0.2, 0.0, yaw_sp=math.pi / 2)
    assert s[L.S_ROLL_SP] == pytest.approx(math.atan2(kp * 0.2, G), rel=1e-9) and abs(s[L.S_PITCH_SP]) < 1e-12


def test_acceleration_and_speed_limits_and_anti_windup() -> None:
    amax, vmax, tilt = CP[L.C_MAX_AXY], CP[L.C_MAX_VXY], CP[L.C_MAX_TILT]
    s = _velocity(3.0, 4.0)  # |e| = 5 m/s: saturated
    a = math.tan(s[L.S_PITCH_SP]) * G
    assert s[L.S_I_VX] == 0.0 and s[L.S_I_VY] == 0.0  # no integration while saturated
    if math.atan2(amax, G) < tilt:
        fwd = amax * 3.0 / 5.0
        assert a == pytest.approx(fwd, rel=1e-9)
    s = _velocity(100.0, 0.0, vel=(vmax - 0.1, 0.0, 0.0))  # the setpoint is capped at max_vel_xy
    small = _velocity(vmax, 0.0, vel=(vmax - 0.1, 0.0, 0.0))
    assert s[L.S_PITCH_SP] == pytest.approx(small[L.S_PITCH_SP], rel=1e-12) and s[L.S_I_VX] == small[L.S_I_VX] > 0
    big = _velocity(0.0, 0.0, vel=(-1e3, 0.0, 0.0))
    assert abs(big[L.S_PITCH_SP]) <= tilt + 1e-12


def test_altitude_hold_and_its_limits() -> None:
    m = CP[L.C_MASS]
    low = _velocity(0.0, 0.0, z=0.9, z_sp=1.0)  # 10 cm low: climb with kp_z * 0.1 -> more force
    vz_sp = CP[L.C_KP_Z] * 0.1
    az = CP[L.C_KP_VZ] * vz_sp
    assert low[L.S_FZ] == pytest.approx(m * (G + min(az, CP[L.C_MAX_AZ])), rel=1e-12)
    np.testing.assert_allclose(low[L.S_I_VZ], vz_sp * CP[L.C_P_VEL])
    far = _velocity(0.0, 0.0, z=-50.0, z_sp=1.0)  # far below: vz setpoint and acceleration capped
    assert far[L.S_FZ] == pytest.approx(m * (G + CP[L.C_MAX_AZ]), rel=1e-12) and far[L.S_I_VZ] == 0.0
    fall = _velocity(0.0, 0.0, vel=(0.0, 0.0, -CP[L.C_MAX_VZ]), z=1.0 + 1e3, z_sp=1.0)  # far above, sinking fast
    assert fall[L.S_FZ] == pytest.approx(m * G, rel=1e-12)  # at the capped descent rate: no more push


def _attitude(roll: float, pitch: float, yaw: float, quat: np.ndarray = LEVEL) -> np.ndarray:
    s = hovering(CP)
    s[L.S_ROLL_SP], s[L.S_PITCH_SP], s[L.S_YAW_SP] = roll, pitch, yaw
    cascade.attitude_loop(CP, s, *quat)
    return s[L.S_P_SP:L.S_R_SP + 1].copy()


def test_attitude_errors_give_proportional_rates_with_limits() -> None:
    kp, kpy = CP[L.C_KP_ATT_RP], CP[L.C_KP_ATT_Y]
    np.testing.assert_allclose(_attitude(0.0, 0.0, 0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(_attitude(0.02, 0.0, 0.0), [2 * kp * math.sin(0.01), 0, 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(_attitude(0.0, -0.02, 0.0), [0, -2 * kp * math.sin(0.01), 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(_attitude(0.0, 0.0, 0.02), [0, 0, 2 * kp * math.sin(min(kpy / kp, 1.0) * 0.01)],
                               rtol=1e-9, atol=1e-12)
    big = _attitude(1.0, -1.0, 3.0)
    assert max(abs(big[0]), abs(big[1])) == pytest.approx(CP[L.C_MAX_RATE_RP])
    assert np.all(np.abs(big[:2]) <= CP[L.C_MAX_RATE_RP])
    assert abs(big[2]) <= CP[L.C_MAX_RATE_Y] + 1e-12
    # Already at the setpoint attitude (roll 0.3, yaw 1.0): no rate demanded.
    q = cascade.qmul(math.cos(0.5), 0.0, 0.0, math.sin(0.5), math.cos(0.15), math.sin(0.15), 0.0, 0.0)
    np.testing.assert_allclose(_attitude(0.3, 0.0, 1.0, np.array(q)), 0.0, atol=1e-12)


def test_upside_down_still_gives_a_finite_rate_demand() -> None:
    flipped = np.array([0.0, 1.0, 0.0, 0.0])  # rolled by 180 deg: thrust axes opposite
    rates = _attitude(0.0, 0.0, 0.0, flipped)
    assert np.all(np.isfinite(rates)) and abs(rates[0]) == pytest.approx(CP[L.C_MAX_RATE_RP])


def test_loops_run_at_their_own_rates_from_simulation_time() -> None:
    s = hovering(CP)
    pos, vel, omega = np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)
    counts = {"vel": 0, "att": 0, "rate": 0}
    last = {"vel": s[L.S_T_VEL], "att": s[L.S_T_ATT], "rate": s[L.S_T_RATE]}
    dt = CP[L.C_P_RATE]
    n = round(0.1 / dt)
    for k in range(n):
        for _ in range(2):  # a second call at the same time (mj_forward) runs nothing more
            cascade.update(CP, s, k * dt, pos, LEVEL, vel, omega)
        for name, idx in (("vel", L.S_T_VEL), ("att", L.S_T_ATT), ("rate", L.S_T_RATE)):
            if s[idx] != last[name]:
                counts[name] += 1
                last[name] = s[idx]
    assert counts["rate"] == n
    assert counts["att"] == round(0.1 / CP[L.C_P_ATT])
    assert counts["vel"] == round(0.1 / CP[L.C_P_VEL]) == s[L.S_NVEL]
    assert s[L.S_T_VEL] == pytest.approx(0.1, abs=1e-9)  # the next velocity update is due at t = 0.1 s


def test_update_initialises_on_the_first_call() -> None:
    s = np.zeros(L.STATE_SIZE)
    yaw = 0.8
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    cascade.update(CP, s, 5.0, np.array([1.0, 2.0, 0.5]), quat, np.zeros(3), np.zeros(3))
    assert s[L.S_INIT] == 1.0 and s[L.S_YAW_SP] == pytest.approx(yaw) and s[L.S_Z_SP] == CP[L.C_DEFAULT_ALT]
    assert s[L.S_NVEL] == 1.0 and s[L.S_T_VEL] == pytest.approx(5.0 + CP[L.C_P_VEL])


def test_rate_loop_integrator_is_clamped_and_derivative_acts_on_the_measurement() -> None:
    s = hovering(CP)
    s[L.S_P_SP] = 1e4
    for _ in range(5):
        cascade.rate_loop(CP, s, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert s[L.S_I_P] == CP[L.C_MAX_RATE_I]
    s = hovering(CP)
    s[L.S_P_SP] = 0.1
    cascade.rate_loop(CP, s, 0.0, 0.0, 0.05, 0.0, 0.0)  # measured p jumped from 0 to 0.05: derivative kick
    assert s[L.S_P_PREV] == 0.05 and s[L.S_I_P] == pytest.approx(0.05 * CP[L.C_P_RATE])
    kp, ki, kd = CP[L.C_KP_RATE], CP[L.C_KI_RATE], CP[L.C_KD_RATE]
    acc = kp * 0.05 + ki * 0.05 * CP[L.C_P_RATE] - kd * 0.05 / CP[L.C_P_RATE]
    want = CP[L.C_JXX] * acc / (4 * CP[L.C_ARM])
    room = min(s[L.S_MT], CP[L.C_KF] * CP[L.C_WMAX] ** 2 - s[L.S_MT])
    assert s[L.S_MR] == pytest.approx(want if abs(want) <= room else math.copysign(room, want), rel=1e-9)


def test_velocity_loop_integrates_and_uses_its_integrators_on_both_axes() -> None:
    kp, ki, dt = CP[L.C_KP_VXY], CP[L.C_KI_VXY], CP[L.C_P_VEL]
    s = hovering(CP, yaw=0.4)
    s[L.S_VX_SP], s[L.S_VY_SP] = 0.1, -0.15
    s[L.S_I_VX], s[L.S_I_VY], s[L.S_I_VZ] = 0.02, -0.03, 0.01
    vel = (0.02, 0.01, -0.01)
    cascade.velocity_loop(CP, s, 1.0, *vel)
    ex, ey = 0.1 - vel[0], -0.15 - vel[1]
    ax, ay = kp * ex + ki * 0.02, kp * ey + ki * -0.03
    c, sn = math.cos(0.4), math.sin(0.4)
    a_fwd, a_left = c * ax + sn * ay, -sn * ax + c * ay
    vz_sp = 0.0
    az = CP[L.C_KP_VZ] * (vz_sp - vel[2]) + CP[L.C_KI_VZ] * 0.01
    gz = G + az
    assert s[L.S_PITCH_SP] == pytest.approx(math.atan2(a_fwd, gz), rel=1e-12)
    assert s[L.S_ROLL_SP] == pytest.approx(-math.atan2(a_left, math.hypot(a_fwd, gz)), rel=1e-12)
    assert s[L.S_FZ] == pytest.approx(CP[L.C_MASS] * gz, rel=1e-12)
    np.testing.assert_allclose([s[L.S_I_VX], s[L.S_I_VY], s[L.S_I_VZ]],
                               [0.02 + ex * dt, -0.03 + ey * dt, 0.01 + (vz_sp - vel[2]) * dt], rtol=1e-12)


def test_speed_and_acceleration_limits_act_on_the_vector() -> None:
    vmax, amax = CP[L.C_MAX_VXY], CP[L.C_MAX_AXY]
    s = _velocity(0.0, 100.0, vel=(0.0, vmax - 0.05, 0.0))  # +y setpoint far above the limit
    ref = _velocity(0.0, vmax, vel=(0.0, vmax - 0.05, 0.0))
    assert s[L.S_ROLL_SP] == pytest.approx(ref[L.S_ROLL_SP], rel=1e-12) and s[L.S_I_VY] == ref[L.S_I_VY] > 0
    d = _velocity(-60.0, 80.0, vel=(0.0, 0.0, 0.0))  # 100 m/s diagonal: capped to vmax along (-0.6, 0.8)
    r = _velocity(-0.6 * vmax, 0.8 * vmax, vel=(0.0, 0.0, 0.0))
    assert d[L.S_ROLL_SP] == pytest.approx(r[L.S_ROLL_SP], rel=1e-12)
    assert d[L.S_PITCH_SP] == pytest.approx(r[L.S_PITCH_SP], rel=1e-12)
    sat = _velocity(0.0, -5.0)  # saturated along -y: |a| = amax, no integration
    a_left = -math.tan(sat[L.S_ROLL_SP]) * G  # roll = -atan(a_left / g) with no forward part
    if math.atan2(amax, G) < CP[L.C_MAX_TILT]:
        assert a_left == pytest.approx(-amax, rel=1e-9)
    assert sat[L.S_I_VY] == 0.0


def test_init_clears_the_whole_controller_memory() -> None:
    s = np.full(L.STATE_SIZE, 7.0)
    s[L.S_SP_VALID] = 1.0
    cascade.init(CP, s, 0.0, 1.0, 0.0)
    for i in range(L.S_I_VX, L.S_MY + 1):
        if i not in (L.S_FZ, L.S_MT):
            assert s[i] == 0.0, i
    assert s[L.S_MT] == pytest.approx(0.25 * CP[L.C_MASS] * G)


def _q(roll: float, pitch: float, yaw: float) -> np.ndarray:
    qy = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    qp = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)
    qr = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    return np.array(cascade.qmul(*cascade.qmul(*qy, *qp), *qr))  # ZYX


@pytest.mark.parametrize(("roll", "pitch", "yaw"), [(0.3, -0.2, 1.0), (-0.4, 0.35, -2.5), (0.1, 0.5, 3.0)])
def test_attitude_at_its_setpoint_demands_nothing_and_either_quaternion_sign_agrees(
        roll: float, pitch: float, yaw: float) -> None:
    q = _q(roll, pitch, yaw)
    np.testing.assert_allclose(_attitude(roll, pitch, yaw, q), 0.0, atol=1e-9)
    off = _q(roll + 0.02, pitch - 0.01, yaw + 0.03)  # a small error: the same rates from q and -q
    np.testing.assert_allclose(_attitude(roll, pitch, yaw, -off), _attitude(roll, pitch, yaw, off), atol=1e-12)
    assert np.abs(_attitude(roll, pitch, yaw, off)).max() > 0.01


def test_small_tilt_error_in_the_body_frame_at_any_heading() -> None:
    kp = CP[L.C_KP_ATT_RP]
    for yaw in (0.0, 1.2, -2.0):
        rates = _attitude(0.02, 0.0, yaw, _q(0.0, 0.0, yaw))  # at the heading, rolled 0.02 short
        np.testing.assert_allclose(rates, [2 * kp * math.sin(0.01), 0.0, 0.0], atol=1e-9)
        rates = _attitude(0.0, 0.02, yaw, _q(0.0, 0.0, yaw))
        np.testing.assert_allclose(rates, [0.0, 2 * kp * math.sin(0.01), 0.0], atol=1e-9)


@pytest.mark.parametrize("yaw", [0.0, 0.9])
def test_upside_down_turns_about_the_body_x_axis(yaw: float) -> None:
    flipped = np.array(cascade.qmul(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2), 0.0, 1.0, 0.0, 0.0))
    rates = _attitude(0.0, 0.0, yaw, flipped)
    assert abs(rates[0]) == pytest.approx(CP[L.C_MAX_RATE_RP]) and abs(rates[1]) < 1e-9


def test_update_runs_the_loops_with_its_arguments_in_order() -> None:
    """update() at a time when every loop is due equals calling the three loops by hand with the unpacked
    state (tilted, moving and rotating, so a swapped argument shows)."""
    pos, vel, omega = np.array([1.0, 2.0, 0.8]), np.array([0.3, -0.4, 0.1]), np.array([0.2, -0.1, 0.05])
    quat = _q(0.1, -0.15, 0.4)
    a = hovering(CP, t=0.0)
    b = a.copy()
    cascade.update(CP, a, 0.0, pos, quat, vel, omega)
    cascade.velocity_loop(CP, b, pos[2], *vel)
    cascade.attitude_loop(CP, b, *quat)
    cascade.rate_loop(CP, b, quat[1], quat[2], *omega)
    for idx in (L.S_T_VEL, L.S_T_ATT, L.S_T_RATE):
        b[idx] = a[idx]
    np.testing.assert_array_equal(a, b)
    assert a[L.S_T_RATE] == pytest.approx(CP[L.C_P_RATE]) and a[L.S_T_ATT] == pytest.approx(CP[L.C_P_ATT])


def test_schedule_holds_with_accumulated_float_time() -> None:
    """MuJoCo's time is a running sum of the timestep: loops still run exactly at their rates."""
    s = hovering(CP)
    pos, vel, omega = np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)
    t, att = 0.0, 0
    last = s[L.S_T_ATT]
    for _ in range(1000):
        cascade.update(CP, s, t, pos, LEVEL, vel, omega)
        if s[L.S_T_ATT] != last:
            att, last = att + 1, s[L.S_T_ATT]
        t += CP[L.C_P_RATE]
    assert att == round(1.0 / CP[L.C_P_ATT]) and s[L.S_NVEL] == round(1.0 / CP[L.C_P_VEL])


def test_heading_gain_above_the_tilt_gain_is_capped_at_it() -> None:
    """kp_att_yaw > kp_att_rp: the heading part is not amplified beyond the tilt gain (weight clipped to 1)."""
    cp = CP.copy()
    cp[L.C_KP_ATT_Y] = 3.0 * cp[L.C_KP_ATT_RP]
    s = hovering(cp)
    s[L.S_YAW_SP] = 0.02
    cascade.attitude_loop(cp, s, *LEVEL)
    assert s[L.S_R_SP] == pytest.approx(min(2 * cp[L.C_KP_ATT_RP] * math.sin(0.01), cp[L.C_MAX_RATE_Y]), rel=1e-9)


def _reference_rates(roll: float, pitch: float, yaw: float, quat: np.ndarray) -> np.ndarray:
    """The attitude loop's documented law written independently with scipy: tilt the current thrust axis onto
    the desired one by the shortest rotation, then turn about it by yaw_w of the remaining heading error;
    rates = 2 kp_rp * vector part of the error quaternion (scalar part >= 0)."""
    from scipy.spatial.transform import Rotation

    cur = Rotation.from_quat([quat[1], quat[2], quat[3], quat[0]])
    des = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    zc, zd = cur.apply([0.0, 0.0, 1.0]), des.apply([0.0, 0.0, 1.0])
    axis = np.cross(zc, zd)
    angle = math.atan2(np.linalg.norm(axis), float(np.dot(zc, zd)))
    n = np.linalg.norm(axis)
    tilt = Rotation.from_rotvec(axis / n * angle) if n > 0 else Rotation.identity()
    reduced = tilt * cur
    phi = (reduced.inv() * des).as_rotvec()[2]  # the remaining rotation is about body z
    w = min(CP[L.C_KP_ATT_Y] / CP[L.C_KP_ATT_RP], 1.0)
    err = (cur.inv() * reduced * Rotation.from_rotvec([0.0, 0.0, w * phi])).as_quat()  # x, y, z, w
    if err[3] < 0:
        err = -err
    return 2.0 * CP[L.C_KP_ATT_RP] * err[:3]


@pytest.mark.parametrize("seed", range(3))
def test_attitude_loop_matches_an_independent_implementation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(50):
        r0, p0, y0 = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-math.pi, math.pi)
        q = _q(r0, p0, y0)
        dr, dp, dy = rng.uniform(-0.06, 0.06, 3)
        got = _attitude(r0 + dr, p0 + dp, y0 + dy, q)
        want = _reference_rates(r0 + dr, p0 + dp, y0 + dy, q)
        assert np.abs(want[:2]).max() < CP[L.C_MAX_RATE_RP] and abs(want[2]) < CP[L.C_MAX_RATE_Y]  # unclipped
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-10)
