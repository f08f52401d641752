"""Sim-to-real perturbations for :class:`~drone_nav.envs.core.NavCore`: domain randomisation, sensor noise,
observation/action latency and asynchronous sensors (``EnvConfig.randomization``).

Physical parameters are per-simulation model fields of the batch (``Batch.expand``): the frame's
``body_mass`` and ``body_inertia`` and the rotor block of ``numeric_data`` (kf, km, motor time
constants, drag); the controller block keeps its nominal values, as a real controller would.
Latency is whole control periods (ring buffers of observations and commands); asynchronous sensors
hold their last reading between updates, with a random phase per episode.
"""

from __future__ import annotations

import numpy as np

from drone_nav import names
from drone_nav.config.env import RandomizationConfig
from drone_nav.control import layout as L


class Perturbations:
    """State of the perturbations of N environments (all arrays lead with N)."""

    def __init__(self, cfg: RandomizationConfig, sim: object, obs_dim: int, control_period: float,
                 n_ranges: int | None = None) -> None:
        self.cfg = cfg
        self.dt = control_period
        # The range block that gets range noise: the present scan (the rest of the vector, any range
        # history, is left as the environment computed it).
        self.ranges = slice(4, obs_dim if n_ranges is None else 4 + n_ranges)
        n = sim.nsim  # type: ignore[attr-defined]
        model = sim.model  # type: ignore[attr-defined]
        self.body = model.body(names.BODY).id
        self.rotor_adr = int(model.numeric_adr[0])
        self.nominal_mass = float(model.body_mass[self.body])
        self.nominal_inertia = model.body_inertia[self.body].copy()
        self.nominal_rotor = model.numeric_data[self.rotor_adr:self.rotor_adr + L.ROTOR_SIZE].copy()
        if cfg.physical:
            self.mass = sim.expand("body_mass")  # type: ignore[attr-defined]
            self.inertia = sim.expand("body_inertia")  # type: ignore[attr-defined]
            self.numeric = sim.expand("numeric_data")  # type: ignore[attr-defined]
        self.k_obs = np.zeros(n, dtype=np.int64)
        self.k_act = np.zeros(n, dtype=np.int64)
        self.hist = max(self._steps(cfg.obs_latency[1]), self._steps(cfg.action_latency[1])) + 1
        self.obs_buf = np.zeros((n, self.hist, obs_dim), dtype=np.float32)
        self.act_buf = np.zeros((n, self.hist, 2))
        self.t = np.zeros(n, dtype=np.int64)  # steps since reset
        self.periods = np.array([max(1, round(1.0 / (r * control_period)))
                                 for r in (cfg.pos_rate, cfg.vel_rate, cfg.range_rate)])
        self.phase = np.zeros((n, 3), dtype=np.int64)
        self.held = np.zeros((n, obs_dim), dtype=np.float32)

    def _steps(self, latency: float) -> int:
        return round(latency / self.dt)

    def reset(self, ids: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Draw each environment's perturbations for its new episode (before the simulation reset)."""
        c = self.cfg
        for i in ids:
            rng = rngs[i]
            if c.physical:
                self.mass[i, self.body] = self.nominal_mass * rng.uniform(1 - c.mass, 1 + c.mass)
                j = self.nominal_inertia * rng.uniform(1 - c.inertia, 1 + c.inertia, 3)
                j[2] = min(j[2], j[0] + j[1])  # keep a physical rigid body (Ixx + Iyy >= Izz)
                self.inertia[i, self.body] = j
                r = self.nominal_rotor.copy()
                r[L.R_KF] *= rng.uniform(1 - c.kf, 1 + c.kf)
                r[L.R_KM] *= rng.uniform(1 - c.km, 1 + c.km)
                tau = rng.uniform(1 - c.motor_tau, 1 + c.motor_tau)
                r[L.R_TAU_UP] *= tau
                r[L.R_TAU_DOWN] *= tau
                drag = rng.uniform(1 - c.rotor_drag, 1 + c.rotor_drag)
                r[L.R_DRAG] *= drag
                r[L.R_ROLL] *= drag
                self.numeric[i, self.rotor_adr:self.rotor_adr + L.ROTOR_SIZE] = r
            self.k_obs[i] = self._steps(rng.uniform(*c.obs_latency))
            self.k_act[i] = self._steps(rng.uniform(*c.action_latency))
            self.phase[i] = [int(rng.integers(p)) for p in self.periods]
        self.t[ids] = 0
        self.act_buf[ids] = 0.0

    def command(self, cmd: np.ndarray) -> np.ndarray:
        """The commands (N, 2) that reach the controller now, given the policy's commands ``cmd``."""
        self.act_buf = np.roll(self.act_buf, 1, axis=1)
        self.act_buf[:, 0] = cmd
        return self.act_buf[np.arange(len(cmd)), self.k_act]  # zeros (hover) until the buffer fills

    def observe(self, obs: np.ndarray, rng: np.random.Generator, fresh: np.ndarray | None = None) -> np.ndarray:
        """What the policy sees (N, D) given the true observations ``obs``: held, noisy and delayed.

        Called after each control step (``fresh`` None: every environment's sensors and buffers
        advance), or after a reset with ``fresh`` marking the environments that restarted: only those
        restart their sensors and buffers from ``obs``; the others are returned as they were.
        """
        c = self.cfg
        n = len(obs)
        o = obs.copy()
        if c.noise_pos > 0:
            o[:, :2] += rng.normal(0.0, c.noise_pos, (n, 2))
        if c.noise_vel > 0:
            o[:, 2:4] += rng.normal(0.0, c.noise_vel, (n, 2))
        r = self.ranges
        if c.noise_range > 0 and r.stop > 4:
            o[:, r] = np.clip(o[:, r] + rng.normal(0.0, c.noise_range, (n, r.stop - 4)), 0.0, 1.0)
        if fresh is not None:
            self.held[fresh] = o[fresh]
            self.obs_buf[fresh] = self.held[fresh, None, :]
        else:
            # Asynchronous sensors: a group refreshes only on its own ticks.
            tick = (self.t[:, None] + self.phase) % self.periods[None, :] == 0  # (N, 3)
            for g, sl in enumerate((slice(0, 2), slice(2, 4), slice(4, None))):
                rows = tick[:, g]
                self.held[rows, sl] = o[rows, sl]
            self.obs_buf = np.roll(self.obs_buf, 1, axis=1)
            self.obs_buf[:, 0] = self.held
        return self.obs_buf[np.arange(n), np.minimum(self.k_obs, self.hist - 1)].copy()

    def advance(self) -> None:
        """One control period passed."""
        self.t += 1
