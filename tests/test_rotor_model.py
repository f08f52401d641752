"""The rotor model (drone_nav.control.rotor): exact first-order lag with its two time constants, thrust, and
the RotorS drag and rolling moment, on synthetic states (pure functions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from controller_params import LEVEL, params

from drone_nav.config import AirframeConfig
from drone_nav.control import layout as L
from drone_nav.control import rotor
from drone_nav.control.step import physics_step

RP, CP = params()
AF = AirframeConfig()


def _state(w: np.ndarray, wsp: np.ndarray, t0: float = 0.0) -> np.ndarray:
    s = np.zeros(L.STATE_SIZE)
    s[L.S_W:L.S_W + 4] = w
    s[L.S_WSP:L.S_WSP + 4] = wsp
    s[L.S_T_MOTOR] = t0
    return s


def test_parameters_reach_the_rotor_block() -> None:
    assert (RP[L.R_KF], RP[L.R_KM], RP[L.R_WMAX]) == (AF.kf, AF.km, AF.omega_max)
    assert (RP[L.R_TAU_UP], RP[L.R_TAU_DOWN]) == (AF.tau_up, AF.tau_down)
    assert (RP[L.R_DRAG], RP[L.R_ROLL]) == (AF.rotor_drag, AF.rolling_moment)
    assert AF.tau_up != AF.tau_down  # the two constants below are told apart


def test_lag_is_the_exact_exponential_with_spin_up_and_spin_down_constants() -> None:
    w0 = np.array([400.0, 600.0, 500.0, 500.0])
    wsp = np.array([700.0, 300.0, 500.0, 800.0])  # up, down, held, up
    dt = 0.004
    s = _state(w0, wsp, t0=1.0)
    rotor.advance(RP, s, 1.0 + dt)
    tau = np.where(wsp > w0, AF.tau_up, AF.tau_down)
    np.testing.assert_allclose(s[L.S_W:L.S_W + 4], wsp + (w0 - wsp) * np.exp(-dt / tau), rtol=1e-12)
    assert s[L.S_T_MOTOR] == 1.0 + dt
    # After one time constant the gap is down to 1/e.
    for i, tau_i in ((0, AF.tau_up), (1, AF.tau_down)):
        s = _state(w0, wsp)
        rotor.advance(RP, s, tau_i)
        np.testing.assert_allclose(s[L.S_W + i] - wsp[i], (w0[i] - wsp[i]) / math.e, rtol=1e-12)


def test_lag_is_exact_in_any_number_of_steps_and_idempotent_at_one_time() -> None:
    w0, wsp = np.full(4, 300.0), np.array([800.0, 100.0, 300.0, 650.0])
    one = _state(w0, wsp)
    rotor.advance(RP, one, 0.01)
    many = _state(w0, wsp)
    for t in np.linspace(0.001, 0.01, 10):
        rotor.advance(RP, many, t)
        rotor.advance(RP, many, t)  # a second call at the same time changes nothing
    np.testing.assert_allclose(many[L.S_W:L.S_W + 4], one[L.S_W:L.S_W + 4], rtol=1e-12)
    back = many.copy()
    rotor.advance(RP, back, 0.005)  # time going backwards: no change of speed
    np.testing.assert_array_equal(back[L.S_W:L.S_W + 4], many[L.S_W:L.S_W + 4])


def _forces(w: np.ndarray, quat: np.ndarray, vel: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = _state(w, w)
    thrust, wrench = np.zeros(4), np.zeros(6)
    rotor.forces(RP, s, quat, vel, omega, thrust, wrench)
    return thrust, wrench


def test_thrust_is_kf_omega_squared() -> None:
    w = np.array([300.0, 450.0, 600.0, 838.0])
    thrust, wrench = _forces(w, LEVEL, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(thrust, AF.kf * w ** 2, rtol=1e-15)
    np.testing.assert_array_equal(wrench, np.zeros(6))  # no air speed: no drag


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_rotor_drag_opposes_the_horizontal_air_speed(yaw: float) -> None:
    """Level flight at (vx, vy): drag -sum|w| c_d v in the world frame whatever the heading, a rolling moment
    -sum|w| c_rm v_perp plus the hub lever arm; a vertical speed makes no rotor drag."""
    w = np.array([500.0, 520.0, 480.0, 510.0])
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    v = np.array([2.0, -1.0, 0.0])
    _, wrench = _forces(w, quat, v, np.zeros(3))
    np.testing.assert_allclose(wrench[:3], -w.sum() * AF.rotor_drag * v, rtol=1e-12, atol=1e-15)
    # Torque about the centre of mass (where MuJoCo applies the wrench), body frame first: each hub
    # r_i = (hx, hy, hz) - com with drag d_i = -|w_i| c_d v_b (xy only).
    c, sn = math.cos(yaw), math.sin(yaw)
    vb = np.array([c * v[0] + sn * v[1], -sn * v[0] + c * v[1], 0.0])
    hub = RP[L.R_HUB:L.R_HUB + 12].reshape(4, 3)
    com = RP[L.R_COM:L.R_COM + 3]
    assert com[2] > 0  # the rotors sit above the frame: the one-body drone's centre of mass is shifted up
    tb = np.zeros(3)
    for i in range(4):
        d = -w[i] * AF.rotor_drag * vb
        tb += np.cross(hub[i] - com, d) - w[i] * AF.rolling_moment * vb
    rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(wrench[3:], rot @ tb, rtol=1e-12, atol=1e-15)
    _, up = _forces(w, quat, np.array([0.0, 0.0, 3.0]), np.zeros(3))
    np.testing.assert_array_equal(up, np.zeros(6))


def test_spinning_drone_feels_drag_against_its_rotation() -> None:
    w = np.full(4, 500.0)
    _, wrench = _forces(w, LEVEL, np.zeros(3), np.array([0.0, 0.0, 2.0]))
    hub = RP[L.R_HUB:L.R_HUB + 12].reshape(4, 3)
    np.testing.assert_allclose(wrench[:3], 0.0, atol=1e-15)  # tangential drags cancel
    want_tz = -(w * AF.rotor_drag * 2.0 * (hub[:, 0] ** 2 + hub[:, 1] ** 2)).sum()
    np.testing.assert_allclose(wrench[5], want_tz, rtol=1e-12)
    _, roll = _forces(w, LEVEL, np.zeros(3), np.array([1.5, 0.0, 0.0]))  # roll rate: hubs move with -z h x wx
    vp_y = -1.5 * hub[:, 2]
    np.testing.assert_allclose(roll[1], (-w * AF.rotor_drag * vp_y).sum(), rtol=1e-12)


def test_physics_step_advances_controls_applies_and_latches_contact() -> None:
    from controller_params import hovering

    s = hovering(CP)
    s[L.S_T_MOTOR] = 0.0
    thrust, wrench = np.zeros(4), np.zeros(6)
    pos, vel, omega = np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)
    physics_step(RP, CP, s, 0.0, pos, LEVEL, vel, omega, 0, thrust, wrench)
    np.testing.assert_allclose(thrust.sum(), CP[L.C_MASS] * CP[L.C_G], rtol=1e-9)  # hover from the start
    assert s[L.S_CONTACT] == 0.0 and s[L.S_NVEL] == 1.0
    physics_step(RP, CP, s, 0.001, pos, LEVEL, vel, omega, 2, thrust, wrench)
    assert s[L.S_CONTACT] == 1.0
    physics_step(RP, CP, s, 0.002, pos, LEVEL, vel, omega, 0, thrust, wrench)
    assert s[L.S_CONTACT] == 1.0  # latched until reset


def _reference_wrench(w: np.ndarray, quat: np.ndarray, vel: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The docstring's model written independently: scipy's rotation, numpy cross products; torque about
    the centre of mass ``com`` (body frame), hub velocities from the body origin's ``vel``."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat([quat[1], quat[2], quat[3], quat[0]]).as_matrix()  # body -> world
    vb = rot.T @ vel
    hub = RP[L.R_HUB:L.R_HUB + 12].reshape(4, 3)
    com = RP[L.R_COM:L.R_COM + 3]
    force, torque = np.zeros(3), np.zeros(3)
    for i in range(4):
        vp = vb + np.cross(omega, hub[i])
        vp[2] = 0.0  # in the rotor plane
        d = -abs(w[i]) * AF.rotor_drag * vp
        force += d
        torque += np.cross(hub[i] - com, d) - abs(w[i]) * AF.rolling_moment * vp
    return np.concatenate([rot @ force, rot @ torque])


@pytest.mark.parametrize("seed", range(4))
def test_drag_wrench_matches_an_independent_implementation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    w = rng.uniform(200.0, 800.0, 4)
    vel, omega = rng.normal(0.0, 3.0, 3), rng.normal(0.0, 2.0, 3)
    thrust, wrench = _forces(w, quat, vel, omega)
    np.testing.assert_allclose(wrench, _reference_wrench(w, quat, vel, omega), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(thrust, AF.kf * w ** 2, rtol=1e-15)


def test_a_held_speed_stays_and_a_single_contact_latches() -> None:
    s = _state(np.array([500.0, 500.0, 300.0, 300.0]), np.array([500.0, 400.0, 300.0, 350.0]))
    rotor.advance(RP, s, 0.0)  # zero elapsed time: nothing moves, the clock is set
    np.testing.assert_array_equal(s[L.S_W:L.S_W + 4], [500.0, 500.0, 300.0, 300.0])
    rotor.advance(RP, s, 0.003)
    assert s[L.S_W] == 500.0 and s[L.S_W + 2] == 300.0  # at their setpoints: held exactly
    from controller_params import hovering

    s = hovering(CP)
    physics_step(RP, CP, s, 0.0, np.array([0.0, 0.0, 1.0]), LEVEL, np.zeros(3), np.zeros(3), 1, np.zeros(4),
                 np.zeros(6))
    assert s[L.S_CONTACT] == 1.0  # one contact is enough
