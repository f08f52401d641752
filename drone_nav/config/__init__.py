"""Typed, frozen configs with units. Build a fresh one per use; never share a mutable default."""

from __future__ import annotations

from dataclasses import dataclass, field

from drone_nav.config.airframe import CORRECTED_INERTIA, PAPER_INERTIA, AirframeConfig, corrected_inertia
from drone_nav.config.base import ConfigError
from drone_nav.config.control import ControllerConfig
from drone_nav.config.sim import SimConfig


@dataclass(frozen=True)
class DroneConfig:
    """Physics, airframe and low-level controller of one simulated quadrotor."""

    sim: SimConfig = field(default_factory=SimConfig)
    """Physics settings."""
    airframe: AirframeConfig = field(default_factory=AirframeConfig)
    """Mass properties and rotor model."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    """Cascaded controller gains and rates."""

    def __post_init__(self) -> None:
        self.controller.check_physics_rate(self.sim.physics_hz)


__all__ = [
    "CORRECTED_INERTIA",
    "PAPER_INERTIA",
    "AirframeConfig",
    "ConfigError",
    "ControllerConfig",
    "DroneConfig",
    "SimConfig",
    "corrected_inertia",
]
