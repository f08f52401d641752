"""The agile envelope (issue 13): limits derived from the airframe, and the step responses they give."""

from __future__ import annotations

import dataclasses
import math

import pytest

from drone_nav.airframe import build_airframe_model
from drone_nav.analysis import along, fly_step_response, step_metrics, tracking_metrics
from drone_nav.config import AirframeConfig, ConfigError, ControllerConfig, DroneConfig
from drone_nav.config.control import LEGACY_ENVELOPE
from drone_nav.config.envelope import agile_envelope


def test_iris_envelope_from_thrust_to_weight() -> None:
    af = AirframeConfig()
    env = agile_envelope(af, 9.81, 0.1)
    # 4 x 8.54858e-6 x 838^2 = 24.01 N over 1.52 kg x 9.81 = 14.91 N.
    assert env.thrust_to_weight == pytest.approx(24.0128 / 14.9112, rel=1e-4)
    assert env.collective_to_weight == pytest.approx(0.9 * env.thrust_to_weight)
    # cos(theta) = W / (0.95 * 0.9 * T_max): 43.4 deg, a = g tan(theta) = 9.28 m/s^2.
    assert math.degrees(env.hold_tilt) == pytest.approx(43.42, abs=0.01)
    assert env.max_acc_xy == pytest.approx(9.81 * math.tan(env.hold_tilt))
    assert env.max_acc_xy == pytest.approx(9.285, abs=0.005)
    assert math.degrees(env.max_tilt - env.hold_tilt) == pytest.approx(5.0)
    # Rotor drag at hover speed: 4 omega_h c_d per m/s; cruising at 10 m/s needs ~8 deg of tilt, far below the limit.
    assert env.drag_per_speed == pytest.approx(4 * af.hover_omega(9.81) * af.rotor_drag)
    assert math.degrees(env.cruise_tilt(10.0)) == pytest.approx(8.13, abs=0.01)


def test_controller_defaults_are_the_derived_envelope() -> None:
    c = ControllerConfig()
    env = c.envelope(AirframeConfig())
    assert c.max_acc_xy == pytest.approx(env.max_acc_xy, abs=0.005)
    assert c.max_tilt == pytest.approx(env.max_tilt, abs=1e-4)
    assert c.max_acc_xy > LEGACY_ENVELOPE["max_acc_xy"] and c.max_tilt > LEGACY_ENVELOPE["max_tilt"]


def test_heavier_airframe_gets_a_tighter_envelope_and_a_too_heavy_one_is_refused() -> None:
    light = ControllerConfig.for_airframe(AirframeConfig())
    heavy = ControllerConfig.for_airframe(AirframeConfig(mass=2.0))
    assert heavy.max_acc_xy < light.max_acc_xy and heavy.max_tilt < light.max_tilt
    # 4 x 6.0 N x 0.9 x 0.95 = 20.5 N usable: a 2.1 kg frame (2.12 kg in all, 20.8 N) cannot tilt and hold.
    with pytest.raises(ConfigError, match="cannot hold altitude"):
        ControllerConfig.for_airframe(AirframeConfig(mass=2.1))
    assert ControllerConfig.for_airframe(AirframeConfig(), kp_att_rp=3.0).kp_att_rp == 3.0


def test_legacy_envelope_for_configs_without_a_controller_table() -> None:
    legacy = ControllerConfig.from_dict(None)
    assert legacy.max_acc_xy == 6.5 and math.degrees(legacy.max_tilt) == pytest.approx(35.0)
    assert ControllerConfig.from_dict({}) == ControllerConfig()
    assert ControllerConfig.from_dict(ControllerConfig().to_dict()) == ControllerConfig()
    with pytest.raises(ConfigError, match="unknown field"):
        ControllerConfig.from_dict({"max_acc": 3.0})


STEPS = [("accelerate along x", 0.0, 10.0, 0.0), ("accelerate diagonally", 0.0, 10.0, math.pi / 4),
         ("brake along x", 10.0, 0.0, 0.0), ("brake diagonally", 10.0, 0.0, -3 * math.pi / 4)]


@pytest.mark.parametrize(("name", "v0", "v1", "heading"), STEPS, ids=[s[0] for s in STEPS])
def test_10ms_steps_within_the_envelope_targets(name: str, v0: float, v1: float, heading: float) -> None:
    """0 -> 10 m/s and 10 -> 0 m/s, along an axis and a diagonal: 10-90 % rise <= 1.2 s, overshoot <= 5 %,
    altitude within 0.15 m (issue 13). The legacy envelope needs >= 1.3 s to accelerate (tested below)."""
    cfg = DroneConfig()
    r = fly_step_response(cfg, v1, 4.0, hover_time=5.0 if v0 else 1.0, heading=heading, v_start=v0)
    m = step_metrics(r.t, along(r, heading), v1)
    assert m["rise_time"] <= 1.2
    assert m["overshoot"] <= 0.05
    assert m["steady_state_error"] <= 0.03
    assert tracking_metrics(r, z_ref=1.0)["altitude_deviation"] <= 0.15


def test_legacy_envelope_is_slower() -> None:
    cfg = DroneConfig(controller=ControllerConfig.from_dict(None))
    r = fly_step_response(cfg, 10.0, 4.0, model=build_airframe_model(cfg))
    new = fly_step_response(DroneConfig(), 10.0, 4.0)
    legacy_rise = step_metrics(r.t, r.vel[:, 0], 10.0)["rise_time"]
    assert legacy_rise > 1.25
    assert step_metrics(new.t, new.vel[:, 0], 10.0)["rise_time"] < legacy_rise - 0.25


def test_small_steps_do_not_overshoot_much() -> None:
    """The re-tuned loop (lower velocity I gain) keeps 1 and 3 m/s steps within 10 % overshoot."""
    cfg = DroneConfig()
    for v in (1.0, 3.0):
        r = fly_step_response(cfg, v, 3.0)
        assert step_metrics(r.t, r.vel[:, 0], v)["overshoot"] < 0.10
    hot = DroneConfig(controller=dataclasses.replace(ControllerConfig(), ki_vel_xy=2.0))
    r = fly_step_response(hot, 1.0, 3.0)
    assert step_metrics(r.t, r.vel[:, 0], 1.0)["overshoot"] > 0.10  # the figure this test guards
