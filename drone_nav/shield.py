"""The safety shield: a velocity-obstacle layer between a pilot and the drone (issue 13 point 4).

A learned student avoids the posts by its range rays, but a single scan shows where a mover is, not where it goes:
every student trained so far flies 4 movers at 2 m/s about as well as a teacher blind to their motion, and now and
then it clips a post in a layout unlike its training worlds (train/README.md). :class:`SafetyShield` wraps any pilot
(:class:`drone_nav.flights.Pilot`) and checks each command against what the drone itself can sense: the static posts
along its range rays (:meth:`drone_nav.envs.core.NavCore.static_scan`: the C-space scan, the movers left out) and the
position, velocity and radius of each mover within ``ShieldConfig.sensing_range``, what an on-board tracker reports.
The drone's flight under the command is predicted (the velocity loop's demand, capped at ``max_acc_xy``, followed by
the acceleration with a lag; the movers at their present velocities): ``horizon`` s against the movers,
``post_horizon`` s against the posts. Where it
keeps ``mover_margin`` clear of every mover and short of every post the command passes unchanged; where not, the
shield flies the candidate command nearest to it (in m/s) whose prediction keeps clear of both, as velocity-obstacle
avoidance does (Fiorini & Shiller 1998; ORCA's "closest safe velocity to the preferred one"). Where no candidate is
clear of both it flies the one whose worst predicted gap, to a mover or a post, is largest.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drone_nav import task
from drone_nav.config.control import ControllerConfig
from drone_nav.config.shield import ShieldConfig
from drone_nav.flights import Pilot

SUBSTEP = 0.02
"""s, the integration step of the shield's prediction (one control period)."""


class SafetyShield:
    """``pilot``'s commands, replaced where they would fly into a mover or a post (see the module docstring).

    ``commands`` counts the commands checked (drones × control steps: all of them with ``guard_posts``, else those
    with a mover in range), ``shielded`` those replaced, ``for_posts`` those replaced only for a post, since
    construction.
    """

    def __init__(self, pilot: Pilot, cfg: ShieldConfig | None = None) -> None:
        self.pilot = pilot
        self.cfg = cfg or ShieldConfig()
        c = self.cfg
        ang = np.arange(c.directions) * (2.0 * np.pi / c.directions)
        self._headings = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (D, 2)
        self._t = np.arange(1, int(np.floor(max(c.horizon, c.post_horizon) / c.step + 1e-9)) + 1) * c.step  # (T,) s
        self._n_movers = int(np.sum(self._t <= c.horizon + 1e-9))  # the first predicted points checked for movers
        self._n_posts = int(np.sum(self._t <= c.post_horizon + 1e-9))  # and for posts
        self.commands = 0
        self.shielded = 0
        self.for_posts = 0
        self._held: np.ndarray | None = None  # (N, 2) m/s: each drone's replacement at the last step (nan: none)
        self._last_vel: np.ndarray | None = None  # (N, 2) m/s: each drone's velocity at the last step (nan: none)
        self._acc: np.ndarray | None = None  # (N, 2) m/s^2: its acceleration since then (0 after a reset)

    def __getattr__(self, name: str) -> Any:
        """The wrapped pilot's attributes (``env_cfg``, ``drone_cfg``, ``world`` of a policy)."""
        if name == "pilot":  # not yet set (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.pilot, name)

    def reset(self, core: Any, ids: np.ndarray) -> None:
        """Reset the wrapped pilot's drones ``ids``; refuses a ``core`` with MuJoCo's rays (the shield checks the
        posts along the analytic rays, :meth:`~drone_nav.envs.core.NavCore.static_scan`) and one whose velocity loop
        it cannot model."""
        if core.env_cfg.ray_inflate <= 0:
            raise ValueError("SafetyShield needs the analytic rays (EnvConfig.ray_inflate > 0), got "
                             f"ray_inflate = {core.env_cfg.ray_inflate}")
        if self.cfg.response is None and core.drone_cfg.controller.kp_vel_xy <= 0:
            raise ValueError("SafetyShield predicts the velocity loop with 1 / kp_vel_xy, but kp_vel_xy = 0: set "
                             "ShieldConfig.response")
        self._state(core.nsim)
        self._held[ids] = np.nan  # type: ignore[index]
        self._last_vel[ids] = np.nan  # type: ignore[index]
        self.pilot.reset(core, ids)

    def __call__(self, core: Any, obs: np.ndarray) -> np.ndarray:
        """The pilot's actions (N, 2) for ``obs``, shielded."""
        action = np.asarray(self.pilot(core, obs), dtype=np.float64)
        self._state(len(action))
        vel = core.sim.vel[:, :2]
        self._acc = np.nan_to_num((vel - self._last_vel) * core.drone_cfg.controller.velocity_hz)
        self._last_vel = vel.copy()
        movers = core.movers_now()  # (N, S, 5): x, y, vx, vy, radius
        pos = core.sim.pos[:, :2]
        seen = (movers[..., 4] > 0) & (
            np.linalg.norm(movers[..., :2] - pos[:, None], axis=-1) - movers[..., 4] < self.cfg.sensing_range)
        rows = np.arange(len(action)) if self.cfg.guard_posts else np.flatnonzero(seen.any(axis=1))
        if not rows.size:
            self._held[:] = np.nan  # type: ignore[index]
            return action
        vmax = core.env_cfg.max_command_speed
        out = action.copy()
        self._held[np.setdiff1d(np.arange(len(action)), rows)] = np.nan  # type: ignore[index]
        out[rows] = self._shield(core, rows, action[rows] * vmax, movers[rows], seen[rows]) / vmax
        return out

    def predict(self, core: Any, command: np.ndarray) -> np.ndarray:
        """(N, T, 2) m: where each of ``core``'s drones will be at the shield's predicted times (every ``step`` s up
        to the longer horizon) if it flies ``command`` (N, 2) m/s from now, as the shield predicts it (its
        acceleration now estimated from the velocities it saw at the last two steps)."""
        self._state(core.nsim)
        disp = self._displacements(core.sim.vel[:, :2], self._acc, np.asarray(command, dtype=float)[:, None],  # type: ignore[arg-type]
                                   core.drone_cfg.controller, len(self._t))
        return core.sim.pos[:, None, :2] + disp[:, 0]

    @property
    def times(self) -> np.ndarray:
        """(T,) s: the predicted times."""
        return self._t.copy()

    def _state(self, n: int) -> None:
        """Per-drone state for ``n`` drones, made afresh if there is none for as many (the first flight)."""
        if self._held is None or len(self._held) != n:
            self._held = np.full((n, 2), np.nan)
            self._last_vel = np.full((n, 2), np.nan)
            self._acc = np.zeros((n, 2))

    def candidates(self, command: np.ndarray, vmax: float) -> np.ndarray:
        """(M, C, 2) m/s: each row's command (first), hovering (second), then every heading at every candidate
        speed, clipped per axis to ``vmax``."""
        c = self.cfg
        m = len(command)
        speed = np.linalg.norm(command, axis=-1)
        speeds = np.concatenate([np.broadcast_to(np.asarray(c.speeds, dtype=float), (m, len(c.speeds))),
                                 speed[:, None] * np.asarray(c.speed_fractions, dtype=float)], axis=1)  # (M, K)
        ring = (speeds[:, None, :, None] * self._headings[None, :, None, :]).reshape(m, -1, 2)
        cand = np.concatenate([command[:, None], np.zeros((m, 1, 2)), ring], axis=1)
        return np.clip(cand, -vmax, vmax)

    def _predict(self, core: Any, rows: np.ndarray, cand: np.ndarray, movers: np.ndarray, seen: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """For drones ``rows`` flying candidate commands ``cand`` (M, C, 2) m/s: the predicted displacements
        (M, C, T, 2) m, and each candidate's least gap (M, C) m within ``horizon`` to the ``seen`` (M, S) movers
        ``movers`` (M, S, 5) beyond the footprint, their radius and ``mover_margin`` (inf: none seen). With no
        mover seen, T covers ``post_horizon`` only."""
        points = len(self._t) if seen.any() else self._n_posts
        disp = self._displacements(core.sim.vel[rows, :2], self._acc[rows], cand,  # type: ignore[index]
                                   core.drone_cfg.controller, points)
        if not seen.any():
            return disp, np.full(cand.shape[:2], np.inf)
        tm = self._t[:self._n_movers]
        ahead = movers[:, None, :, :2] + tm[None, :, None, None] * movers[:, None, :, 2:4]  # (M, T', S, 2)
        rel = core.sim.pos[rows, None, None, None, :2] + disp[:, :, :self._n_movers, None, :] - ahead[:, None]
        reach = movers[..., 4] + core.drone_cfg.airframe.footprint_radius + self.cfg.mover_margin  # (M, S)
        gap = np.sqrt(np.einsum("mctsd,mctsd->mcts", rel, rel)) - reach[:, None, None, :]
        return disp, np.where(seen[:, None, None, :], gap, np.inf).min(axis=(2, 3))

    def _displacements(self, vel: np.ndarray, acc: np.ndarray, cand: np.ndarray, controller: ControllerConfig,
                       points: int) -> np.ndarray:
        """(M, C, points, 2) m: where the drone, flying at ``vel`` (M, 2) m/s and accelerating at ``acc`` (M, 2)
        m/s^2 now, has moved at the first ``points`` predicted times under each candidate command ``cand`` (M, C, 2)
        m/s. The velocity
        loop of ``controller`` demands (c - v) / ``response``, capped at its ``max_acc_xy``; the acceleration
        follows the demand with the lag ``tilt_response`` (attitude loop and rotors); integrated in :data:`SUBSTEP`
        s steps."""
        c = self.cfg
        response = 1.0 / controller.kp_vel_xy if c.response is None else c.response
        max_acc = controller.max_acc_xy
        v = np.broadcast_to(vel[:, None, :], cand.shape).copy()
        a = np.broadcast_to(acc[:, None, :], cand.shape).copy()
        p = np.zeros_like(v)
        out = np.empty((*cand.shape[:2], points, 2))
        every = max(1, round(c.step / SUBSTEP))
        dt = c.step / every
        follow = min(1.0, dt / c.tilt_response) if c.tilt_response > 0 else 1.0
        for k in range(points * every):
            demand = (cand - v) / response
            norm = np.linalg.norm(demand, axis=-1, keepdims=True)
            demand *= np.minimum(1.0, max_acc / np.maximum(norm, 1e-12))
            a += follow * (demand - a)
            p += (v + 0.5 * dt * a) * dt
            v += a * dt
            if (k + 1) % every == 0:
                out[:, :, (k + 1) // every - 1] = p
        return out

    def _shield(self, core: Any, rows: np.ndarray, command: np.ndarray, movers: np.ndarray,
                seen: np.ndarray) -> np.ndarray:
        """Commands (M, 2) m/s for drones ``rows``: ``command`` where it keeps clear of the ``seen`` (M, S) movers
        ``movers`` (M, S, 5) and (``guard_posts``) of the posts, else the nearest candidate that does (module
        docstring)."""
        self.commands += len(rows)
        n_rays = core.env_cfg.n_rays
        disp, clear = self._predict(core, rows, command[:, None], movers, seen)
        need = clear[:, 0] <= 0.0
        scan = None
        if self.cfg.guard_posts:
            scan = core.static_scan()[rows]
            posts = self._post_slack(scan, disp, n_rays)[:, 0] <= self.cfg.static_margin
            self.for_posts += int((posts & ~need).sum())
            need |= posts
        self._held[rows[~need]] = np.nan  # type: ignore[index]
        need = np.flatnonzero(need)
        if not need.size:
            return command
        self.shielded += need.size
        out = command.copy()
        scan = core.static_scan()[rows[need]] if scan is None else scan[need]
        rows, command, movers, seen = rows[need], command[need], movers[need], seen[need]
        cand = self.candidates(command, core.env_cfg.max_command_speed)  # (M', C, 2), the command first
        disp, clear = self._predict(core, rows, cand, movers, seen)
        slack = self._post_slack(scan, disp, n_rays) - self.cfg.static_margin  # (M', C) m, > 0: clear of the posts
        cost = np.linalg.norm(cand - command[:, None], axis=-1)
        held = self._held[rows]  # type: ignore[index]
        if self.cfg.consistency > 0:  # a dodge begun is kept: a step away from it costs as much as from the command
            cost = cost + self.cfg.consistency * np.nan_to_num(np.linalg.norm(cand - held[:, None], axis=-1))
        ok = (clear > 0.0) & (slack > 0.0)
        nearest = np.where(ok, cost, np.inf).argmin(axis=1)
        least_bad = np.minimum(clear, slack).argmax(axis=1)  # nothing clear of both: the least violation
        out[need] = cand[np.arange(len(rows)), np.where(ok.any(axis=1), nearest, least_bad)]
        self._held[rows] = out[need]  # type: ignore[index]
        return out

    def _post_slack(self, scan: np.ndarray, disp: np.ndarray, n_rays: int) -> np.ndarray:
        """(M, C) m: how far short of the posts every predicted displacement ``disp`` (M, C, T, 2) m within
        ``post_horizon`` stays, at worst, along the ray nearest its direction of the static scan ``scan``
        (M, n_rays) m (inf: no post along any of them); clear of the posts where > ``static_margin``."""
        disp = disp[:, :, :self._n_posts]
        dirs = task.ray_directions(n_rays)[:, :2]
        dist = np.linalg.norm(disp, axis=-1)  # (M, C, T)
        nearest = np.einsum("mctd,rd->mctr", disp, dirs).argmax(axis=-1)  # the ray nearest each direction
        along = scan[np.arange(len(scan))[:, None, None], nearest]  # (M, C, T) m
        return (along - dist).min(axis=-1)
