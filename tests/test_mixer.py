"""The rate loop's mixer (Eq. 10) and its saturation priority, on synthetic states (pure functions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from controller_params import hovering, moments, params, thrusts

from drone_nav.control import cascade
from drone_nav.control import layout as L

RP, CP = params()
FMAX = CP[L.C_KF] * CP[L.C_WMAX] ** 2
RESERVE = CP[L.C_ATT_RESERVE] * FMAX
J = CP[L.C_JXX:L.C_JZZ + 1]


def _rates(p_sp: float, q_sp: float, r_sp: float, fz: float | None = None, quat: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """One rate-loop call from hover at zero measured rates; returns (state, commanded moments J * alpha)."""
    s = hovering(CP)
    s[L.S_P_SP], s[L.S_Q_SP], s[L.S_R_SP] = p_sp, q_sp, r_sp
    if fz is not None:
        s[L.S_FZ] = fz
    q = np.array([1.0, 0.0, 0.0, 0.0]) if quat is None else quat
    cascade.rate_loop(CP, s, q[1], q[2], 0.0, 0.0, 0.0)
    dt = CP[L.C_P_RATE]
    err = np.array([p_sp, q_sp, r_sp])
    acc = CP[L.C_KP_RATE:L.C_KP_RATE + 3] * err + CP[L.C_KI_RATE:L.C_KI_RATE + 3] * np.clip(
        err * dt, -CP[L.C_MAX_RATE_I], CP[L.C_MAX_RATE_I])
    return s, J * acc


def test_hub_layout_and_spins_are_eq_10() -> None:
    hub = RP[L.R_HUB:L.R_HUB + 12].reshape(4, 3)
    np.testing.assert_array_equal(np.sign(hub[:, :2]), [[1, 1], [1, -1], [-1, -1], [-1, 1]])  # FL, FR, RR, RL
    np.testing.assert_array_equal(RP[L.R_SPIN:L.R_SPIN + 4], cascade.MIX_Y)
    np.testing.assert_array_equal(cascade.MIX_R, np.sign(hub[:, 1]))  # roll: the +y (left) rotors push up
    np.testing.assert_array_equal(cascade.MIX_P, -np.sign(hub[:, 0]))  # pitch (nose down +): the rear rotors


@pytest.mark.parametrize(("axis", "rate"), [(0, 0.4), (0, -0.4), (1, 0.3), (1, -0.3), (2, 0.05), (2, -0.05)])
def test_each_axis_gets_exactly_its_moment(axis: int, rate: float) -> None:
    """Unsaturated: the rotor speeds produce the commanded moment on one axis and none on the others, with the
    collective unchanged (the per-rotor signs of Eq. 10 and the 4 a / 4 km scaling)."""
    sp = [0.0, 0.0, 0.0]
    sp[axis] = rate
    s, want = _rates(*sp)
    f = thrusts(CP, s)
    assert np.all(f > 0.0) and np.all(f < FMAX)
    np.testing.assert_allclose(moments(RP, CP, f), want, rtol=1e-9, atol=1e-12)
    assert want[axis] != 0.0 and np.sign(want[axis]) == np.sign(rate)
    np.testing.assert_allclose(f.sum(), CP[L.C_MASS] * CP[L.C_G], rtol=1e-12)  # hover collective kept
    np.testing.assert_allclose([s[L.S_MR], s[L.S_MP], s[L.S_MY]],
                               [want[0] / (4 * CP[L.C_ARM]), want[1] / (4 * CP[L.C_ARM]), want[2] / (4 * CP[L.C_KM])])


def test_yaw_gives_way_first() -> None:
    """A roll demand that fits plus a yaw demand that does not: roll is kept exactly, yaw scaled to the largest
    value that fits, every rotor inside [0, f_max], the collective kept."""
    s, want = _rates(0.5, 0.0, 60.0)
    f = thrusts(CP, s)
    got = moments(RP, CP, f)
    assert np.all(f >= -1e-12) and np.all(f <= FMAX * (1 + 1e-12))
    np.testing.assert_allclose(got[0], want[0], rtol=1e-9)
    assert 0.0 < got[2] < want[2]
    np.testing.assert_allclose(f.sum(), CP[L.C_MASS] * CP[L.C_G], rtol=1e-9)
    base = s[L.S_MT] + np.array(cascade.MIX_R) * s[L.S_MR] + np.array(cascade.MIX_P) * s[L.S_MP]
    room = np.where(np.array(cascade.MIX_Y) > 0, FMAX - base, base)  # the limiting rotor touches a bound
    lam = s[L.S_MY] / (want[2] / (4 * CP[L.C_KM]))
    assert 0.0 < lam < 1.0
    np.testing.assert_allclose(s[L.S_MY], room.min(), rtol=1e-9)


def test_roll_and_pitch_are_scaled_together_and_the_collective_holds() -> None:
    """Roll + pitch beyond the room around the collective: both scaled by the same factor (direction kept), the
    collective (altitude) untouched, yaw gets nothing, rotors inside [0, f_max]."""
    s, want = _rates(40.0, -25.0, 3.0)
    f = thrusts(CP, s)
    got = moments(RP, CP, f)
    mt = s[L.S_MT]
    np.testing.assert_allclose(mt, 0.25 * CP[L.C_MASS] * CP[L.C_G], rtol=1e-12)
    np.testing.assert_allclose(f.sum(), 4 * mt, rtol=1e-9)
    ratio = got[:2] / want[:2]
    assert 0.0 < ratio[0] < 1.0
    np.testing.assert_allclose(ratio[1], ratio[0], rtol=1e-9)
    np.testing.assert_allclose(abs(s[L.S_MR]) + abs(s[L.S_MP]), min(mt, FMAX - mt), rtol=1e-9)
    assert abs(got[2]) < 1e-12 and np.all(f >= -1e-12) and np.all(f <= FMAX * (1 + 1e-12))


@pytest.mark.parametrize(("fz", "mt"), [(1e3, FMAX - RESERVE), (0.0, RESERVE), (-5.0, RESERVE)])
def test_collective_is_kept_inside_the_attitude_reserve(fz: float, mt: float) -> None:
    s, _ = _rates(0.0, 0.0, 0.0, fz=fz)
    np.testing.assert_allclose(s[L.S_MT], mt, rtol=1e-12)
    np.testing.assert_allclose(thrusts(CP, s), mt, rtol=1e-9)


def test_collective_compensates_tilt_up_to_the_limit() -> None:
    fz = CP[L.C_MASS] * CP[L.C_G]
    for tilt in (0.2, 0.5):  # roll by `tilt` rad: vertical force kept, fz / cos(tilt)
        q = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
        s, _ = _rates(0.0, 0.0, 0.0, fz=fz, quat=q)
        np.testing.assert_allclose(4 * s[L.S_MT], fz / math.cos(tilt), rtol=1e-9)
    lim = CP[L.C_MAX_TILT]
    q = np.array([math.cos(0.5 * (lim + 0.3)), math.sin(0.5 * (lim + 0.3)), 0.0, 0.0])  # past the tilt limit
    s, _ = _rates(0.0, 0.0, 0.0, fz=fz, quat=q)
    np.testing.assert_allclose(4 * s[L.S_MT], min(fz / math.cos(lim), 4 * (FMAX - RESERVE)), rtol=1e-9)


def test_upset_gives_roll_and_pitch_priority_over_the_collective() -> None:
    """Tilted past the limit with a large roll demand: the reserve grows to |MR| + |MP| (at most f_max / 2), so
    the collective yields and roll keeps more authority than when level."""
    lim = CP[L.C_MAX_TILT]
    tilted = np.array([math.cos(0.5 * (lim + 0.2)), math.sin(0.5 * (lim + 0.2)), 0.0, 0.0])
    hi = 4 * (FMAX - RESERVE)  # a collective at its top
    level, _ = _rates(-30.0, 0.0, 0.0, fz=hi)
    upset, want = _rates(-30.0, 0.0, 0.0, fz=hi, quat=tilted)
    assert abs(upset[L.S_MR]) > abs(level[L.S_MR])
    need = abs(want[0] / (4 * CP[L.C_ARM]))
    reserve = max(RESERVE, min(need, 0.5 * FMAX))
    np.testing.assert_allclose(upset[L.S_MT], FMAX - reserve, rtol=1e-9)
    np.testing.assert_allclose(level[L.S_MT], FMAX - RESERVE, rtol=1e-9)


def test_rotor_speed_setpoints_stay_in_range() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        s, _ = _rates(*rng.normal(0.0, 30.0, 3), fz=rng.uniform(-10.0, 60.0))
        w = s[L.S_WSP:L.S_WSP + 4]
        assert np.all(w >= 0.0) and np.all(w <= CP[L.C_WMAX])


def test_gyroscopic_terms_and_tilt_compensation_in_both_axes() -> None:
    """With the drone already rotating (p, q, r) the moments include omega x J omega; the collective is divided
    by R33 = 1 - 2 (qx^2 + qy^2) of a combined roll and pitch."""
    s = hovering(CP)
    sp = np.array([0.3, -0.2, 0.0])
    om = np.array([0.25, 0.15, -0.004])
    s[L.S_P_SP:L.S_R_SP + 1] = sp
    s[L.S_P_PREV:L.S_R_PREV + 1] = om  # no derivative kick
    q = np.array(cascade.qmul(math.cos(0.1), math.sin(0.1), 0.0, 0.0, math.cos(0.15), 0.0, math.sin(0.15), 0.0))
    cascade.rate_loop(CP, s, q[1], q[2], *om)
    dt = CP[L.C_P_RATE]
    e = sp - om
    acc = CP[L.C_KP_RATE:L.C_KP_RATE + 3] * e + CP[L.C_KI_RATE:L.C_KI_RATE + 3] * e * dt
    want = J * acc + np.cross(om, J * om)
    got = moments(RP, CP, thrusts(CP, s))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    r33 = 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)
    np.testing.assert_allclose(thrusts(CP, s).sum(), CP[L.C_MASS] * CP[L.C_G] / r33, rtol=1e-9)


def test_derivative_acts_on_each_axis_measurement() -> None:
    s = hovering(CP)
    prev = np.array([0.1, -0.2, 0.003])
    now = np.array([0.102, -0.203, 0.0025])
    s[L.S_P_PREV:L.S_R_PREV + 1] = prev
    cascade.rate_loop(CP, s, 0.0, 0.0, *now)
    np.testing.assert_array_equal(s[L.S_P_PREV:L.S_R_PREV + 1], now)
    dt = CP[L.C_P_RATE]
    e = -now
    acc = (CP[L.C_KP_RATE:L.C_KP_RATE + 3] * e + CP[L.C_KI_RATE:L.C_KI_RATE + 3] * e * dt
           - CP[L.C_KD_RATE:L.C_KD_RATE + 3] * (now - prev) / dt)
    want = J * acc + np.cross(now, J * now)
    np.testing.assert_allclose([s[L.S_MR], s[L.S_MP]], want[:2] / (4 * CP[L.C_ARM]), rtol=1e-9)
    np.testing.assert_allclose(s[L.S_MY], want[2] / (4 * CP[L.C_KM]), rtol=1e-9)


def test_just_below_the_tilt_limit_is_not_an_upset() -> None:
    lim = CP[L.C_MAX_TILT]
    for tilt in (lim - 0.05, lim - 0.01):
        q = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
        s, _ = _rates(-30.0, 0.0, 0.0, fz=4 * (FMAX - RESERVE), quat=q)
        np.testing.assert_allclose(s[L.S_MT], FMAX - RESERVE, rtol=1e-9)
    # Past the limit with roll and pitch demands: the reserve is |MR| + |MP| of the demand.
    q = np.array([math.cos(0.5 * (lim + 0.2)), 0.0, math.sin(0.5 * (lim + 0.2)), 0.0])
    s, want = _rates(-3.0, 2.0, 0.0, fz=4 * (FMAX - RESERVE), quat=q)
    need = abs(want[0]) / (4 * CP[L.C_ARM]) + abs(want[1]) / (4 * CP[L.C_ARM])
    np.testing.assert_allclose(s[L.S_MT], FMAX - max(RESERVE, min(need, 0.5 * FMAX)), rtol=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_yaw_is_scaled_by_the_largest_factor_that_fits(seed: int) -> None:
    """Random demands: every rotor within [0, f_max]; yaw keeps its sign and, when cut, is cut only as far as
    needed (some rotor then sits exactly on 0 or f_max); roll/pitch are never cut for yaw's sake."""
    rng = np.random.default_rng(seed)
    cut = 0
    for _ in range(300):
        sp = rng.normal(0.0, [3.0, 3.0, 40.0])
        s, want = _rates(*sp, fz=rng.uniform(0.0, 4 * FMAX))
        f = thrusts(CP, s)
        assert np.all(f >= 0.0) and np.all(f <= FMAX * (1 + 1e-12))
        # What the rotors really produce is what the mixer kept (nothing is lost to the speed clip).
        kept = np.array([4 * CP[L.C_ARM] * s[L.S_MR], 4 * CP[L.C_ARM] * s[L.S_MP], 4 * CP[L.C_KM] * s[L.S_MY]])
        np.testing.assert_allclose(moments(RP, CP, f), kept, rtol=1e-7, atol=1e-9)
        my_want = want[2] / (4 * CP[L.C_KM])
        assert s[L.S_MY] * my_want >= 0.0 and abs(s[L.S_MY]) <= abs(my_want) + 1e-12
        if abs(s[L.S_MY]) < abs(my_want) - 1e-9:
            cut += 1
            gap = np.minimum(f, FMAX - f).min()
            assert gap < 1e-9 * FMAX, (sp, f)
    assert cut > 50  # the property was exercised
