"""The flight envelope of an airframe: the controller limits that use what the rotors can really do.

The velocity loop asks for a horizontal acceleration a and tilts the thrust axis by atan(a / g); holding
altitude at tilt theta needs a collective thrust W / cos(theta) (W = m g). The mixer always leaves
``attitude_reserve`` of every rotor's maximum thrust to roll and pitch (``docs/controller.md``), so the
collective can use at most 4 f_max (1 - reserve). Keeping a share ``1 - headroom`` of that for the
altitude loop itself gives the steepest tilt at which the drone still holds its height:

    cos(theta_hold) = W / (headroom * 4 f_max (1 - reserve)),    a_max = g tan(theta_hold).

The tilt limit is set ``tilt_margin`` above theta_hold, so the attitude loop's transients stay below it
(past it the mixer treats the drone as upset and gives roll/pitch priority over the collective). Rotor
drag (RotorS: F = -|omega| c_d v per rotor) costs 4 omega_h c_d v at speed v, so cruising at v needs a
tilt of atan(drag / W): small next to theta_hold at the speeds an arena allows (``cruise_tilt``).

For the RotorS iris (1.52 kg, f_max = 6.0 N): thrust/weight 1.61, theta_hold 43.4 deg, a_max 9.28 m/s^2
(the old hand-set limits were 35 deg and 6.5 m/s^2). :class:`~drone_nav.config.control.ControllerConfig`
takes its defaults from :func:`agile_envelope` of the default airframe; ``ControllerConfig.for_airframe``
derives them for another one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drone_nav.config import base
from drone_nav.config.airframe import AirframeConfig


@dataclass(frozen=True)
class Envelope:
    """Limits derived from an airframe (see the module docstring)."""

    thrust_to_weight: float
    """All four rotors at omega_max over the weight, 1."""
    collective_to_weight: float
    """Collective the mixer can give (attitude reserve kept) over the weight, 1."""
    hold_tilt: float
    """Steepest tilt at which altitude holds with ``headroom`` of the collective, rad."""
    max_acc_xy: float
    """Horizontal acceleration at ``hold_tilt``, g tan(hold_tilt), m/s^2."""
    max_tilt: float
    """Tilt limit: ``hold_tilt`` + the margin, rad."""
    drag_per_speed: float
    """Rotor drag of all four rotors at hover speed per m/s of airspeed, N/(m/s)."""
    weight: float
    """m g of the whole airframe (frame and rotors), N."""

    def cruise_tilt(self, speed: float) -> float:
        """Tilt that balances rotor drag at ``speed`` m/s in steady level flight, rad."""
        return math.atan(self.drag_per_speed * speed / self.weight)


def agile_envelope(airframe: AirframeConfig, gravity: float, attitude_reserve: float, headroom: float = 0.95,
                   tilt_margin: float = math.radians(5.0)) -> Envelope:
    """The envelope of ``airframe`` under ``gravity`` m/s^2 with the mixer's ``attitude_reserve`` (share of
    f_max), keeping ``1 - headroom`` of the collective for altitude control and ``tilt_margin`` rad of tilt
    for transients. Raises :class:`~drone_nav.config.base.ConfigError` when the airframe cannot hover with
    that headroom (usable collective at most the weight)."""
    if not 0.0 < headroom <= 1.0:
        raise base.ConfigError("agile_envelope", "headroom", f"must be in (0, 1], got {headroom!r}")
    if not 0.0 <= attitude_reserve < 0.5:
        raise base.ConfigError("agile_envelope", "attitude_reserve", f"must be in [0, 0.5), got {attitude_reserve!r}")
    if not 0.0 <= tilt_margin < math.radians(30.0):
        raise base.ConfigError("agile_envelope", "tilt_margin", f"must be in [0, 30 deg), got {tilt_margin!r}")
    weight = airframe.total_mass * gravity
    t_max = 4.0 * airframe.max_thrust
    usable = t_max * (1.0 - attitude_reserve)
    if headroom * usable <= weight:
        raise base.ConfigError("AirframeConfig", "max_thrust",
                               f"{headroom:g} x the usable collective ({usable:.2f} N) does not exceed the weight "
                               f"({weight:.2f} N): the airframe cannot hold altitude while tilting")
    hold = math.acos(weight / (headroom * usable))
    omega_h = airframe.hover_omega(gravity)
    return Envelope(thrust_to_weight=t_max / weight, collective_to_weight=usable / weight, hold_tilt=hold,
                    max_acc_xy=gravity * math.tan(hold), max_tilt=hold + tilt_margin,
                    drag_per_speed=4.0 * omega_h * airframe.rotor_drag, weight=weight)
