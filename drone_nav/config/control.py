"""Gains and rates of the cascaded low-level controller (paper Figure 6)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from drone_nav.config import base
from drone_nav.config.airframe import AirframeConfig
from drone_nav.config.envelope import Envelope, agile_envelope

ATTITUDE_RESERVE = 0.1
"""Default share of a rotor's maximum thrust always left to roll/pitch (``ControllerConfig.attitude_reserve``)."""
GRAVITY = 9.81
"""m/s^2, the default ``SimConfig.gravity`` (the envelope of the default airframe is derived under it)."""
_IRIS = agile_envelope(AirframeConfig(), GRAVITY, ATTITUDE_RESERVE)

LEGACY_ENVELOPE: dict[str, float] = {"max_acc_xy": 6.5, "max_tilt": math.radians(35.0), "kp_att_rp": 9.0,
                                     "kp_vel_xy": 3.2, "ki_vel_xy": 1.5, "max_rate_rp": math.radians(220.0)}
"""The hand-set limits and attitude gain every run before the agile envelope used (issue 13). Presets measured
under them pin them in a ``[controller]`` table; checkpoints that carry no controller config were trained with
them, and are flown with them."""


@dataclass(frozen=True)
class ControllerConfig:
    """Cascaded velocity -> attitude -> rate controller with the Eq. (10) mixer.

    Gains are normalised by the nominal airframe (rate gains act on angular acceleration, so the
    moments are J * gain * error), so they carry over to other airframes of similar bandwidth.
    """

    rate_hz: float = 1000.0
    """Body-rate PID loop rate, Hz."""
    attitude_hz: float = 250.0
    """Attitude P loop rate, Hz."""
    velocity_hz: float = 50.0
    """Velocity loop (and altitude hold) rate, Hz."""

    max_vel_xy: float = 15.0
    """Limit on the horizontal velocity setpoint's norm, m/s."""
    kp_vel_xy: float = 2.8
    """Horizontal velocity P gain: acceleration setpoint per velocity error, 1/s (3.2 before the agile
    envelope)."""
    ki_vel_xy: float = 0.6
    """Horizontal velocity I gain, 1/s^2 (cancels rotor drag at cruise; 1.5 before, which under the agile
    envelope overshot a 3 m/s diagonal command by 18 %)."""
    max_acc_xy: float = round(_IRIS.max_acc_xy, 2)
    """Limit on the horizontal acceleration setpoint, m/s^2 (default: the iris's envelope, 9.28;
    :mod:`drone_nav.config.envelope`)."""
    max_tilt: float = round(_IRIS.max_tilt, 4)
    """Maximum tilt (roll and pitch setpoints each; past it the mixer treats the drone as upset), rad
    (default: the envelope's hold tilt + 5 deg, 48.4 deg)."""
    kp_z: float = 2.5
    """Altitude P gain: vertical velocity setpoint per altitude error, 1/s."""
    max_vz: float = 2.0
    """Limit on the vertical velocity setpoint, m/s."""
    kp_vz: float = 6.0
    """Vertical velocity P gain, 1/s."""
    ki_vz: float = 3.0
    """Vertical velocity I gain (absorbs mass and thrust-model error), 1/s^2."""
    max_acc_z: float = 4.0
    """Limit on the vertical acceleration setpoint, m/s^2."""

    kp_att_rp: float = 7.0
    """Roll/pitch attitude P gain: rate setpoint per attitude error, 1/s (7 with the 120 deg/s rate limit: a
    10 m/s step at the envelope's limits loses < 0.15 m of altitude, ``docs/controller.md``; 9 before)."""
    kp_att_yaw: float = 2.5
    """Yaw attitude P gain, 1/s."""
    max_rate_rp: float = math.radians(120.0)
    """Limit on roll/pitch rate setpoints, rad/s (220 deg/s before: tilting to 43 deg that fast overshoots
    the tilt and the collective saturates)."""
    max_rate_yaw: float = math.radians(60.0)
    """Limit on the yaw rate setpoint, rad/s."""

    kp_rate: tuple[float, float, float] = (28.0, 28.0, 12.0)
    """Rate P gains (roll, pitch, yaw): angular acceleration per rate error, 1/s."""
    ki_rate: tuple[float, float, float] = (20.0, 20.0, 2.0)
    """Rate I gains, 1/s^2."""
    kd_rate: tuple[float, float, float] = (0.4, 0.4, 0.0)
    """Rate D gains (on the measured rate), dimensionless."""
    max_rate_integral: float = 0.5
    """Clamp on each rate integrator, rad/s * s."""

    attitude_reserve: float = ATTITUDE_RESERVE
    """Share of a rotor's maximum thrust always left to roll/pitch when the collective saturates, 1."""
    default_altitude: float = 1.0
    """Altitude setpoint until one is commanded, m."""

    def __post_init__(self) -> None:
        base.positive(self, "rate_hz", "attitude_hz", "velocity_hz")
        base.non_negative(self, "kp_vel_xy", "ki_vel_xy", "kp_z", "kp_vz", "ki_vz", "kp_att_rp", "kp_att_yaw")
        base.positive(self, "max_vel_xy", "max_acc_xy", "max_vz", "max_acc_z", "max_rate_rp", "max_rate_yaw")
        base.non_negative(self, "kp_rate", "ki_rate", "kd_rate", "max_rate_integral")
        base.finite(self, "default_altitude")
        base.in_range(self, "max_tilt", 1e-3, math.radians(80.0))
        base.in_range(self, "attitude_reserve", 0.0, 0.5)
        for f in ("kp_rate", "ki_rate", "kd_rate"):
            if len(getattr(self, f)) != 3:
                raise base.ConfigError(self, f, "needs 3 values (roll, pitch, yaw)")
        base.divides(self, "attitude_hz", self.attitude_hz, self.rate_hz, "rate_hz")
        base.divides(self, "velocity_hz", self.velocity_hz, self.attitude_hz, "attitude_hz")

    def check_physics_rate(self, physics_hz: float) -> None:
        """Raise :class:`ConfigError` unless ``physics_hz`` is a multiple of every loop rate."""
        for f in ("rate_hz", "attitude_hz", "velocity_hz"):
            base.divides(self, f, getattr(self, f), physics_hz, "the physics rate 1/SimConfig.timestep")

    @classmethod
    def for_airframe(cls, airframe: AirframeConfig, gravity: float = GRAVITY, headroom: float = 0.95,
                     tilt_margin: float = math.radians(5.0), **fields: Any) -> ControllerConfig:
        """Defaults with ``max_acc_xy`` and ``max_tilt`` derived from ``airframe`` (:func:`agile_envelope`, with
        this config's ``attitude_reserve``); ``fields`` override any field."""
        reserve = fields.get("attitude_reserve", ATTITUDE_RESERVE)
        env = agile_envelope(airframe, gravity, reserve, headroom, tilt_margin)
        return cls(**{"max_acc_xy": env.max_acc_xy, "max_tilt": env.max_tilt, **fields})

    def envelope(self, airframe: AirframeConfig, gravity: float = GRAVITY) -> Envelope:
        """The envelope of ``airframe`` under this config's attitude reserve (default headroom and margin)."""
        return agile_envelope(airframe, gravity, self.attitude_reserve)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ControllerConfig:
        """From a (partial) plain dict over the defaults (lists become tuples); ``None``: the
        :data:`LEGACY_ENVELOPE` a config without a controller table was trained with. Raises
        :class:`~drone_nav.config.base.ConfigError` on an unknown key."""
        if d is None:
            d = LEGACY_ENVELOPE
        base.reject_unknown(cls, d)
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
