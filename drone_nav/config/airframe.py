"""The quadrotor airframe and rotor model (paper Table 1 = the RotorS *iris*)."""

from __future__ import annotations

from dataclasses import dataclass

from drone_nav.config import base

PAPER_INERTIA: tuple[float, float, float] = (0.0347563, 0.0458929, 0.0977)
"""Ixx, Iyy, Izz of the paper's Table 1, kg m^2. Ixx + Iyy < Izz: not a physical rigid body."""


def corrected_inertia(inertia: tuple[float, float, float]) -> tuple[float, float, float]:
    """Smallest (Euclidean) change of ``inertia`` that satisfies Ixx + Iyy >= Izz.

    The deficit d = Izz - Ixx - Iyy is removed by moving along the normal of the plane
    Ixx + Iyy - Izz = 0: Ixx += d/3, Iyy += d/3, Izz -= d/3 (rounded to 1e-7 kg m^2, the
    precision of Table 1, with Izz set to Ixx + Iyy so the rounded triple stays valid).
    An inertia that already satisfies the inequality is returned unchanged.
    """
    ixx, iyy, izz = inertia
    deficit = izz - ixx - iyy
    if deficit <= 0.0:
        return inertia
    ixx_c = round(ixx + deficit / 3.0, 7)
    iyy_c = round(iyy + deficit / 3.0, 7)
    return (ixx_c, iyy_c, round(ixx_c + iyy_c, 7))


CORRECTED_INERTIA: tuple[float, float, float] = corrected_inertia(PAPER_INERTIA)
"""(0.0404399, 0.0515765, 0.0920164) kg m^2: the values the MJCF and the compiled model carry."""


@dataclass(frozen=True)
class AirframeConfig:
    """Mass properties, geometry and rotor model of the quadrotor (X configuration)."""

    mass: float = 1.5
    """Frame (base) mass, kg; the four rotors add ``4 * rotor_mass``."""
    inertia: tuple[float, float, float] = CORRECTED_INERTIA
    """Frame principal inertia (Ixx, Iyy, Izz) about its centre of mass, kg m^2 (must satisfy Ixx+Iyy>=Izz)."""
    body_size: tuple[float, float, float] = (0.47, 0.47, 0.11)
    """Collision box of the frame (width x, width y, height z), m."""
    wheel_base: float = 0.511
    """Distance between diagonally opposite rotor hubs, m."""
    rotor_mass: float = 0.005
    """Mass of one rotor, kg."""
    rotor_radius: float = 0.1
    """Rotor radius, m (blade length 0.2 m)."""
    rotor_height: float = 0.023
    """Height of the rotor plane above the frame's centre of mass, m (RotorS iris)."""
    kf: float = 8.54858e-6
    """Thrust coefficient: thrust = kf * omega^2, N/(rad/s)^2."""
    km: float = 0.016
    """Moment constant: yaw reaction torque = km * thrust, m."""
    omega_max: float = 838.0
    """Maximum rotor speed, rad/s (minimum is 0)."""
    tau_up: float = 0.0125
    """Motor time constant while spinning up, s."""
    tau_down: float = 0.025
    """Motor time constant while spinning down, s."""
    rotor_drag: float = 8.06428e-5
    """Rotor drag: F = -|omega| * rotor_drag * v_perp, N/((rad/s)(m/s))."""
    rolling_moment: float = 1e-6
    """Rolling moment: M = -|omega| * rolling_moment * v_perp, N m/((rad/s)(m/s))."""

    def __post_init__(self) -> None:
        base.positive(self, "mass", "inertia", "body_size", "wheel_base", "rotor_mass", "rotor_radius")
        base.positive(self, "kf", "km", "omega_max", "tau_up", "tau_down")
        base.non_negative(self, "rotor_drag", "rolling_moment", "rotor_height")
        if len(self.inertia) != 3:
            raise base.ConfigError(self, "inertia", f"needs 3 values (Ixx, Iyy, Izz), got {self.inertia!r}")
        if len(self.body_size) != 3:
            raise base.ConfigError(self, "body_size", f"needs 3 values, got {self.body_size!r}")
        ixx, iyy, izz = self.inertia
        for a, b, c, names in ((ixx, iyy, izz, "Ixx+Iyy>=Izz"), (iyy, izz, ixx, "Iyy+Izz>=Ixx"),
                               (izz, ixx, iyy, "Izz+Ixx>=Iyy")):
            if a + b < c:
                raise base.ConfigError(
                    self, "inertia",
                    f"{self.inertia!r} violates the triangle inequality {names}; "
                    f"use drone_nav.config.airframe.corrected_inertia() for the smallest valid change",
                )

    @property
    def arm(self) -> float:
        """Hub distance from the centre, m (half the wheel base)."""
        return 0.5 * self.wheel_base

    @property
    def arm_xy(self) -> float:
        """Hub offset along body x and y, m (X configuration: arm / sqrt 2)."""
        return self.arm / 2.0**0.5

    @property
    def total_mass(self) -> float:
        """Frame plus rotors, kg."""
        return self.mass + 4.0 * self.rotor_mass

    @property
    def max_thrust(self) -> float:
        """Thrust of one rotor at ``omega_max``, N."""
        return self.kf * self.omega_max**2

    @property
    def footprint_radius(self) -> float:
        """Radius of the circle (about the centre, xy) that contains the frame and rotors, m."""
        half_diag = 0.5 * (self.body_size[0] ** 2 + self.body_size[1] ** 2) ** 0.5
        return max(half_diag, self.arm + self.rotor_radius)

    def hover_omega(self, gravity: float, mass: float | None = None) -> float:
        """Rotor speed at which four rotors carry ``mass`` (default total mass), rad/s."""
        m = self.total_mass if mass is None else mass
        return (m * gravity / (4.0 * self.kf)) ** 0.5
