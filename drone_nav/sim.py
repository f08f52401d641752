"""Simulations: a compiled model plus state, stepped with the native controller inside ``mj_step``.

:class:`Simulation` holds one ``MjData``; :class:`BatchSimulation` steps N simulations together with
``mujoco.batch`` (GIL released, all cores). Both read state by name (:mod:`drone_nav.names`) and
write setpoints into the controller state (``userdata``, see :mod:`drone_nav.control.layout`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco.batch import Batch

from drone_nav import names
from drone_nav.config import DroneConfig
from drone_nav.control import layout as L
from drone_nav.control import native


class SetpointError(ValueError):
    """A setpoint is NaN, infinite or of the wrong shape."""


def _check_finite(what: str, value: np.ndarray) -> None:
    if not np.isfinite(value).all():
        raise SetpointError(f"{what} must be finite, got {value!r}")


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` rad about world z, (4,)."""
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])


class _Addresses:
    """Indices of the drone's state in a compiled model, resolved by name once."""

    def __init__(self, model: mujoco.MjModel) -> None:
        jnt = model.joint(names.JOINT)
        self.qpos = int(jnt.qposadr[0])
        self.qvel = int(jnt.dofadr[0])
        self.body = model.body(names.BODY).id
        self.ctrl = np.array([model.actuator(n).id for n in names.THRUST_ACTUATORS])


class Simulation:
    """One drone simulation (``MjData``) with the controller in the physics callback.

    ``cfg`` must be the config the model was built with (it sets the control period).
    """

    def __init__(self, model: mujoco.MjModel, cfg: DroneConfig | None = None) -> None:
        self.cfg = DroneConfig() if cfg is None else cfg
        self.model = model
        self.data = mujoco.MjData(model)
        self.adr = _Addresses(model)
        native.install()
        self.reset()

    @property
    def physics_steps_per_control(self) -> int:
        """Physics steps per velocity-loop (policy) period."""
        return round(self.cfg.sim.physics_hz / self.cfg.controller.velocity_hz)

    @property
    def control_period(self) -> float:
        """Velocity-loop (policy) period, s."""
        return 1.0 / self.cfg.controller.velocity_hz

    # ---- state ---------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """Controller state vector (``userdata``), (STATE_SIZE,) live view."""
        return self.data.userdata

    @property
    def time(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    @property
    def pos(self) -> np.ndarray:
        """Position of the drone's centre, world frame, (3,) m (copy)."""
        return self.data.qpos[self.adr.qpos:self.adr.qpos + 3].copy()

    @property
    def quat(self) -> np.ndarray:
        """Attitude quaternion (w, x, y, z), body to world, (4,) (copy)."""
        return self.data.qpos[self.adr.qpos + 3:self.adr.qpos + 7].copy()

    @property
    def vel(self) -> np.ndarray:
        """Linear velocity, world frame, (3,) m/s (copy)."""
        return self.data.qvel[self.adr.qvel:self.adr.qvel + 3].copy()

    @property
    def omega(self) -> np.ndarray:
        """Angular velocity, body frame, (3,) rad/s (copy)."""
        return self.data.qvel[self.adr.qvel + 3:self.adr.qvel + 6].copy()

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Rotor speeds (motor-model state), (4,) rad/s, Eq. (10) order (copy)."""
        return self.data.userdata[L.S_W:L.S_W + 4].copy()

    @property
    def thrusts(self) -> np.ndarray:
        """Rotor thrusts applied in the last step, (4,) N (copy)."""
        return self.data.ctrl[self.adr.ctrl].copy()

    @property
    def contact(self) -> bool:
        """Whether the drone touched anything since the last reset (latched at 1 kHz)."""
        return bool(self.data.userdata[L.S_CONTACT])

    def sensor(self, name: str) -> np.ndarray:
        """Sensor reading by name (see :mod:`drone_nav.names`), copy."""
        return self.data.sensor(name).data.copy()

    # ---- commands ------------------------------------------------------------------------------
    def set_setpoint(self, vx: float, vy: float, z: float | None = None, yaw: float | None = None) -> None:
        """Command horizontal velocity (m/s, world frame), and optionally altitude (m) and heading (rad)."""
        s = self.data.userdata
        sp = np.array([vx, vy, s[L.S_Z_SP] if z is None else z, s[L.S_YAW_SP] if yaw is None else yaw], float)
        _check_finite("setpoint (vx, vy, z, yaw)", sp)
        s[L.S_VX_SP:L.S_YAW_SP + 1] = sp
        s[L.S_SP_VALID] = 1.0

    def reset(self, pos: Sequence[float] = (0.0, 0.0, 1.0), yaw: float = 0.0, z_sp: float | None = None) -> None:
        """Reset to rest at ``pos`` (m) and heading ``yaw`` (rad), hovering at ``z_sp`` (default pos z)."""
        p = np.asarray(pos, float)
        _check_finite("reset position", p)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.adr.qpos:self.adr.qpos + 3] = p
        self.data.qpos[self.adr.qpos + 3:self.adr.qpos + 7] = yaw_quat(yaw)
        s = self.data.userdata
        s[L.S_Z_SP] = p[2] if z_sp is None else z_sp
        s[L.S_YAW_SP] = yaw
        s[L.S_SP_VALID] = 1.0
        # Derived quantities for the reset state; mj_forward runs the controller's t = 0 tick, so keep
        # the controller state as it was: the first mj_step then acts on any setpoint written until
        # then, exactly as BatchSimulation.reset (which does not forward).
        saved = s.copy()
        mujoco.mj_forward(self.model, self.data)
        s[:] = saved

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps (the controller runs inside each)."""
        mujoco.mj_step(self.model, self.data, nstep)

    def step_control(self, n: int = 1) -> None:
        """Advance ``n`` control periods (``physics_steps_per_control`` physics steps each)."""
        mujoco.mj_step(self.model, self.data, n * self.physics_steps_per_control)


class BatchSimulation:
    """N simulations of one model stepped together by ``mujoco.batch`` with the native controller.

    State arrays (``qpos``, ``qvel``, ``userdata``) are live ``(N, ...)`` views of the batch rows.
    Per-simulation model fields (a different world in each) come from :meth:`expand`.
    """

    def __init__(self, model: mujoco.MjModel, nsim: int, nthread: int = 0, cfg: DroneConfig | None = None) -> None:
        if nsim < 1:
            raise ValueError(f"nsim must be >= 1, got {nsim}")
        self.cfg = DroneConfig() if cfg is None else cfg
        self.model = model
        self.nsim = nsim
        native.install()
        self.batch = Batch(model, nsim, nthread)
        self.adr = _Addresses(model)
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.userdata = self.batch.bind("userdata")
        self.time = self.batch.bind("time")
        self._nstep = round(self.cfg.sim.physics_hz / self.cfg.controller.velocity_hz)
        self.reset()

    @property
    def physics_steps_per_control(self) -> int:
        """Physics steps per velocity-loop (policy) period."""
        return self._nstep

    @property
    def pos(self) -> np.ndarray:
        """Positions, (N, 3) m world frame (view)."""
        return self.qpos[:, self.adr.qpos:self.adr.qpos + 3]

    @property
    def quat(self) -> np.ndarray:
        """Attitudes (w, x, y, z), (N, 4) (view)."""
        return self.qpos[:, self.adr.qpos + 3:self.adr.qpos + 7]

    @property
    def vel(self) -> np.ndarray:
        """Linear velocities, (N, 3) m/s world frame (view)."""
        return self.qvel[:, self.adr.qvel:self.adr.qvel + 3]

    @property
    def omega(self) -> np.ndarray:
        """Body rates, (N, 3) rad/s (view)."""
        return self.qvel[:, self.adr.qvel + 3:self.adr.qvel + 6]

    @property
    def rotor_speeds(self) -> np.ndarray:
        """Rotor speeds, (N, 4) rad/s (view)."""
        return self.userdata[:, L.S_W:L.S_W + 4]

    @property
    def contact(self) -> np.ndarray:
        """Latched contact flags since each simulation's last reset, (N,) bool."""
        return self.userdata[:, L.S_CONTACT] != 0.0

    def set_setpoints(self, vxy: np.ndarray, z: np.ndarray | None = None, ids: np.ndarray | None = None) -> None:
        """Command horizontal velocities ``vxy`` (n, 2) m/s (and altitudes ``z`` (n,) m) for ``ids``."""
        sel = slice(None) if ids is None else np.asarray(ids)
        vxy = np.asarray(vxy, float)
        _check_finite("velocity setpoints", vxy)
        self.userdata[sel, L.S_VX_SP:L.S_VY_SP + 1] = vxy
        if z is not None:
            z = np.asarray(z, float)
            _check_finite("altitude setpoints", z)
            self.userdata[sel, L.S_Z_SP] = z
        self.userdata[sel, L.S_SP_VALID] = 1.0

    def reset(self, ids: np.ndarray | None = None, pos: np.ndarray | None = None,
              yaw: np.ndarray | None = None, vel: np.ndarray | None = None) -> None:
        """Reset simulations ``ids`` (default all) to ``pos`` (n, 3) m with heading ``yaw`` (n,) rad, level, at rest or
        moving at ``vel`` (n, 3) m/s world frame (the rotors at hover speed and the controller's state fresh either
        way)."""
        idx = np.arange(self.nsim) if ids is None else np.asarray(ids, dtype=np.int64)
        if idx.size == 0:
            return
        n = idx.size
        p = np.tile([0.0, 0.0, 1.0], (n, 1)) if pos is None else np.asarray(pos, float).reshape(n, 3)
        y = np.zeros(n) if yaw is None else np.asarray(yaw, float).reshape(n)
        _check_finite("reset positions", p)
        _check_finite("reset yaw", y)
        v = None if vel is None else np.asarray(vel, float).reshape(n, 3)
        if v is not None:
            _check_finite("reset velocities", v)
        self.batch.reset(idx, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self.qpos[idx, self.adr.qpos:self.adr.qpos + 3] = p
        if v is not None:
            self.qvel[idx, self.adr.qvel:self.adr.qvel + 3] = v
        self.qpos[idx, self.adr.qpos + 3] = np.cos(0.5 * y)
        self.qpos[idx, self.adr.qpos + 6] = np.sin(0.5 * y)
        self.userdata[idx, L.S_Z_SP] = p[:, 2]
        self.userdata[idx, L.S_YAW_SP] = y
        self.userdata[idx, L.S_SP_VALID] = 1.0

    def step_control(self, n: int = 1) -> None:
        """Advance every simulation ``n`` control periods."""
        self.batch.step(nstep=n * self._nstep)

    def expand(self, field: str) -> np.ndarray:
        """Per-simulation values of a model field, (N, ...) live (call :meth:`set_const` after geometry edits)."""
        return self.batch.expand(field)

    def set_const(self, ids: np.ndarray | None = None) -> None:
        """Recompute derived model constants after editing expanded fields."""
        self.batch.set_const(ids)
