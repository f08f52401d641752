"""The rotor and controller parameter vectors exactly as the physics callback reads them (from a compiled model),
and a fresh controller state, for the pure-function tests of drone_nav.control (no simulation)."""

from __future__ import annotations

import numpy as np

from drone_nav.airframe import build_airframe_model
from drone_nav.config import DroneConfig
from drone_nav.control import cascade
from drone_nav.control import layout as L

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def params(cfg: DroneConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rp (ROTOR_SIZE,), cp (CTRL_SIZE,)) written by ``write_params`` into a compiled model."""
    model = build_airframe_model(DroneConfig() if cfg is None else cfg)
    a0, a1 = int(model.numeric_adr[0]), int(model.numeric_adr[1])
    return (model.numeric_data[a0:a0 + L.ROTOR_SIZE].copy(), model.numeric_data[a1:a1 + L.CTRL_SIZE].copy())


def hovering(cp: np.ndarray, t: float = 0.0, z: float = 1.0, yaw: float = 0.0) -> np.ndarray:
    """A controller state just initialised at time ``t`` (s): hover thrust, setpoints z, heading ``yaw``."""
    s = np.zeros(L.STATE_SIZE)
    s[L.S_Z_SP], s[L.S_YAW_SP], s[L.S_SP_VALID] = z, yaw, 1.0
    cascade.init(cp, s, t, z, yaw)
    return s


def thrusts(cp: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Per-rotor thrust (4,) N of the rotor-speed setpoints in ``s``."""
    return cp[L.C_KF] * s[L.S_WSP:L.S_WSP + 4] ** 2


def moments(rp: np.ndarray, cp: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Body moments (3,) N m of rotor thrusts ``f`` (4,) N: r x (0, 0, f) at each hub plus the yaw reaction
    km f (sign by spin direction), from the hub positions and spins the physics uses."""
    hub = rp[L.R_HUB:L.R_HUB + 12].reshape(4, 3)
    spin = rp[L.R_SPIN:L.R_SPIN + 4]
    return np.array([np.sum(hub[:, 1] * f), np.sum(-hub[:, 0] * f), cp[L.C_KM] * np.sum(spin * f)])
