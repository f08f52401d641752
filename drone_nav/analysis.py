"""Step-response measurement of the low-level controller: fly a velocity step, measure it.

Used by the controller tests (``tests/test_controller.py``) and the tuning script
(``eval/tune_controller.py``), so the figures they report are computed in one place.

* :func:`fly_step_response` flies one drone (native controller in ``mj_step``): it hovers at ``z``
  for ``hover_time`` s, then commands ``v_target`` m/s along world x and records every physics step.
* :func:`step_metrics` is pure numpy: rise time, overshoot and steady-state error of a recorded
  step response.
* :func:`tracking_metrics` adds the figures of the other axes (altitude and heading deviation).
* :func:`accel_time_bound` is the flight time of an acceleration-limited point mass over a path length:
  the evaluation's second time bound (``docs/eval.md``).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from drone_nav.airframe import build_airframe_model
from drone_nav.config import DroneConfig
from drone_nav.control.cascade import yaw_of
from drone_nav.mintime import accel_time_bound  # noqa: F401 (re-exported: the bound lives with the reference)
from drone_nav.sim import Simulation


class StepResponse(NamedTuple):
    """A recorded flight, one sample per physics step after the step command."""

    t: np.ndarray
    """(n,) s, time since the step command (first sample is one physics step after it)."""
    pos: np.ndarray
    """(n, 3) m, world frame."""
    vel: np.ndarray
    """(n, 3) m/s, world frame."""
    yaw: np.ndarray
    """(n,) rad, heading about world z."""
    rotor_speeds: np.ndarray
    """(n, 4) rad/s, motor-model state, Eq. (10) rotor order."""


def along(resp: StepResponse, heading: float) -> np.ndarray:
    """Velocity (n,) m/s of a recorded flight along the horizontal direction ``heading`` (rad from world x)."""
    return resp.vel[:, 0] * np.cos(heading) + resp.vel[:, 1] * np.sin(heading)


def _crossing_time(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """First time ``x`` reaches ``level`` (x increasing towards it), linearly interpolated; NaN if never."""
    above = np.nonzero(x >= level)[0]
    if above.size == 0:
        return float("nan")
    i = int(above[0])
    if i == 0:
        return float(t[0])
    x0, x1 = x[i - 1], x[i]
    frac = 0.0 if x1 == x0 else (level - x0) / (x1 - x0)
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def step_metrics(t: np.ndarray, v: np.ndarray, target: float, settle_window: float = 0.5) -> dict[str, float]:
    """Rise time, overshoot and steady-state error of a step response.

    Args:
        t: (n,) s, sample times (increasing), starting at the step command.
        v: (n,) response (e.g. m/s), starting from its pre-step value ``v[0]``.
        target: value commanded by the step (same unit as ``v``); must differ from ``v[0]``.
        settle_window: the steady state is the mean of ``v`` over the last ``settle_window`` s.

    Returns:
        ``rise_time`` (s): time from 10 % to 90 % of the change ``target - v[0]`` (NaN if 90 % is
        never reached); ``overshoot`` (fraction of the change, >= 0): how far the response passes the
        target; ``steady_state_error`` (fraction of ``|target|``, or of the change if target is 0):
        ``|mean(v over the window) - target|``.
    """
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    if t.ndim != 1 or t.shape != v.shape or t.size < 2:
        raise ValueError(f"t and v must be 1-D of the same length >= 2, got {t.shape} and {v.shape}")
    v0 = float(v[0])
    change = float(target) - v0
    if change == 0.0:
        raise ValueError("target equals the initial value: no step to measure")
    # Normalise so the response rises from 0 to 1.
    x = (v - v0) / change
    t10 = _crossing_time(t, x, 0.1)
    t90 = _crossing_time(t, x, 0.9)
    overshoot = max(0.0, float(np.max(x)) - 1.0)
    window = t >= t[-1] - settle_window
    steady = float(np.mean(v[window]))
    scale = abs(float(target)) if target != 0.0 else abs(change)
    return {
        "rise_time": t90 - t10,
        "overshoot": overshoot,
        "steady_state_error": abs(steady - float(target)) / scale,
    }


def tracking_metrics(resp: StepResponse, z_ref: float, yaw_ref: float = 0.0) -> dict[str, float]:
    """Largest deviations of the axes a horizontal velocity step should leave alone.

    Returns ``altitude_deviation`` (m): max |z - z_ref|; ``yaw_deviation`` (rad): max |yaw - yaw_ref|
    (wrapped to [-pi, pi]); ``lateral_velocity`` (m/s): max |v_y|.
    """
    dyaw = np.angle(np.exp(1j * (resp.yaw - yaw_ref)))
    return {
        "altitude_deviation": float(np.max(np.abs(resp.pos[:, 2] - z_ref))),
        "yaw_deviation": float(np.max(np.abs(dyaw))),
        "lateral_velocity": float(np.max(np.abs(resp.vel[:, 1]))),
    }


def fly_step_response(
    cfg: DroneConfig | None,
    v_target: float,
    duration: float,
    *,
    hover_time: float = 1.0,
    z: float = 1.0,
    yaw: float = 0.0,
    model: mujoco.MjModel | None = None,
    heading: float = 0.0,
    v_start: float = 0.0,
) -> StepResponse:
    """Fly at ``v_start`` m/s (0: hover) at ``z`` m for ``hover_time`` s, then command ``v_target`` m/s for
    ``duration`` s, both along the horizontal direction ``heading`` (rad from world x).

    The drone starts at rest at (0, 0, ``z``) with heading ``yaw`` (rad); altitude and heading setpoints
    stay at ``z`` and ``yaw``. ``model`` defaults to :func:`drone_nav.airframe.build_airframe_model`
    of ``cfg`` (default config if None) and must have been built from ``cfg``. Runs the native
    controller (installs it). ``v_target = 0`` with ``hover_time = 0`` records a plain hover; a braking
    step is ``v_start`` > 0 (with a ``hover_time`` long enough to reach it), ``v_target = 0``. Use
    :func:`along` for the velocity along ``heading``.
    """
    cfg = DroneConfig() if cfg is None else cfg
    model = build_airframe_model(cfg) if model is None else model
    sim = Simulation(model, cfg)
    sim.reset(pos=(0.0, 0.0, z), yaw=yaw)
    dt = cfg.sim.timestep
    c, s = np.cos(heading), np.sin(heading)
    if v_start:
        sim.set_setpoint(v_start * c, v_start * s, z=z, yaw=yaw)
    sim.step(round(hover_time / dt))
    sim.set_setpoint(v_target * c, v_target * s, z=z, yaw=yaw)
    t0 = sim.time
    n = round(duration / dt)
    t = np.empty(n)
    pos = np.empty((n, 3))
    vel = np.empty((n, 3))
    quat = np.empty((n, 4))
    rotor = np.empty((n, 4))
    for k in range(n):
        sim.step(1)
        t[k] = sim.time - t0
        pos[k] = sim.pos
        vel[k] = sim.vel
        quat[k] = sim.quat
        rotor[k] = sim.rotor_speeds
    heading = np.array([yaw_of(*q) for q in quat])
    return StepResponse(t=t, pos=pos, vel=vel, yaw=heading, rotor_speeds=rotor)
