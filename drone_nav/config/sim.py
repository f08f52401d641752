"""Physics settings."""

from __future__ import annotations

from dataclasses import dataclass

from drone_nav.config import base


@dataclass(frozen=True)
class SimConfig:
    """MuJoCo physics settings shared by every simulation."""

    timestep: float = 0.001
    """Physics step, s (1 kHz, the rate-loop period)."""
    gravity: float = 9.81
    """Gravitational acceleration magnitude, m/s^2 (acts along -z)."""
    integrator: str = "euler"
    """MuJoCo integrator: 'euler', 'implicitfast' or 'rk4'."""

    def __post_init__(self) -> None:
        base.positive(self, "timestep", "gravity")
        base.one_of(self, "integrator", ("euler", "implicitfast", "rk4"))

    @property
    def physics_hz(self) -> float:
        """Physics rate, Hz."""
        return 1.0 / self.timestep
