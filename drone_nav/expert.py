"""A privileged expert pilot: it knows the whole static map and descends its cost-to-go field.

Three laws (:class:`~drone_nav.config.expert.ExpertConfig` ``law``): ``"track"`` plans one smoothed path per
episode from the field, with a speed profile, and tracks it (planning again when the drone strays);
``"trace"`` re-traces a short descent path every step and flies as fast as its turns allow; ``"mintime"``
plans each world's minimum-time flight once (:mod:`drone_nav.mintime`) and tracks it in time, handing over
to the track law off the plan.

It is the teacher of :mod:`drone_nav.rl.imitation` (DAgger), and an upper reference in evaluation
(``python -m drone_nav.eval --baseline expert``). Unlike :class:`~drone_nav.baseline.BaselinePilot`,
which tracks one path planned from the start, it gives a sensible command from *any* state: that is
what DAgger needs, since the student wanders off the expert's path.

See :class:`~drone_nav.config.expert.ExpertConfig` for the rule. Moving cylinders are not in its map:
it reads their positions and velocities each step and refuses traced steps that cross the strip a mover
sweeps around the time the drone gets there. All environments are handled at once: the fields are stacked
(N, 2, ny, nx), padded with ``inf``.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from drone_nav.config.expert import ExpertConfig
from drone_nav.mintime import airframe_jerk, min_time_trajectory
from drone_nav.world.layout import World
from drone_nav.world.solvable import cost_to_go


def _sample(grids: np.ndarray, origin: np.ndarray, resolution: float, env: np.ndarray, pts: np.ndarray,
            outside: float) -> np.ndarray:
    """Cell values of ``grids`` (N, ny, nx) (lower-left corners ``origin`` (N, 2) m, cells ``resolution`` m) of
    environments ``env`` (M,) at points ``pts`` (M, P, 2) m; ``outside`` beyond the grid."""
    cell = np.floor((pts - origin[env][:, None, :]) / resolution).astype(np.int64)
    ix, iy = cell[..., 0], cell[..., 1]
    inside = (ix >= 0) & (ix < grids.shape[2]) & (iy >= 0) & (iy < grids.shape[1])
    envb = np.broadcast_to(env[:, None], ix.shape)
    out = np.full(ix.shape, outside, dtype=np.float32)
    out[inside] = grids[envb[inside], iy[inside], ix[inside]]
    return out


class _Paths:
    """The track law's planned paths of N environments, padded to ``m`` points each."""

    def __init__(self, n: int, m: int) -> None:
        self.pts = np.zeros((n, m, 2))  # m
        self.tangent = np.zeros((n, m, 2))  # unit
        self.speed = np.zeros((n, m))  # m/s, the speed profile
        self.count = np.zeros(n, dtype=np.int64)  # points in use (0: plan at the next step)
        self.near = np.zeros(n, dtype=np.int64)  # index of the drone's nearest point at the last step


class _Flights:
    """The mintime law's planned flights of N environments, sampled every ``MINTIME_DT`` s, padded with their
    last sample, and each episode's clock."""

    def __init__(self, n: int) -> None:
        self.pts = np.zeros((n, 1, 2))  # m
        self.vel = np.zeros((n, 1, 2))  # m/s
        self.acc = np.zeros((n, 1, 2))  # m/s^2
        self.duration = np.zeros(n)  # s, the plan's flight time (its last sample)
        self.count = np.zeros(n, dtype=np.int64)  # samples in use
        self.clock = np.zeros(n)  # s since the episode began
        self.live = np.zeros(n, dtype=bool)  # flying its plan (False: no plan, or strayed: the track law flies)

    def put(self, i: int, pts: np.ndarray, vel: np.ndarray, acc: np.ndarray, duration: float) -> None:
        """Environment ``i`` flies the samples ``pts``, ``vel``, ``acc`` (K, 2) (lasting ``duration`` s) from now."""
        k = len(pts)
        if k > self.pts.shape[1]:  # grow every row, padding with its last sample
            grow = k - self.pts.shape[1]
            self.pts, self.vel, self.acc = (np.concatenate([a, np.repeat(a[:, -1:], grow, axis=1)], axis=1)
                                            for a in (self.pts, self.vel, self.acc))
        for arr, new in ((self.pts, pts), (self.vel, vel), (self.acc, acc)):
            arr[i, :k], arr[i, k:] = new, new[-1]
        self.duration[i], self.count[i], self.clock[i], self.live[i] = duration, k, 0.0, True

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where each plan has its drone ``t`` (N,) s into the episode: position, velocity, acceleration (N, 2);
        past its end, on in a straight line at its last velocity."""
        env = np.arange(len(t))
        k = np.clip(np.rint(t / MINTIME_DT).astype(np.int64), 0, np.maximum(self.count - 1, 0))
        past = np.maximum(t - self.duration, 0.0)[:, None]
        over = past[:, 0] > 0.0
        k = np.where(over, np.maximum(self.count - 1, 0), k)
        acc = np.where(over[:, None], 0.0, self.acc[env, k])
        return self.pts[env, k] + past * self.vel[env, k], self.vel[env, k], acc


MINTIME_DT = 0.01
"""Sampling interval of the mintime law's planned flights, s."""


def mintime_plan(world: World, cfg: ExpertConfig, max_acc: float, max_rate: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """The mintime law's flight of ``world`` from its start at rest: positions (K, 2) m, velocities (K, 2) m/s and
    accelerations (K, 2) m/s^2 every :data:`MINTIME_DT` s, and its duration (s), for a drone of horizontal
    acceleration limit ``max_acc`` m/s^2 and tilt rate ``max_rate`` rad/s (the controller's ``max_acc_xy``,
    ``max_rate_rp``), with ``cfg``'s ``mintime_*`` fractions, margin and ``speed``; None where there is none (moving
    cylinders, meshes, no way, or the solver did not converge). Seconds to a minute per world."""
    if len(world.movers) or len(world.meshes):
        return None
    found = None
    # To half the goal disc's radius, so that a drone a tracking error off its plan still arrives.
    inner = world.replace(goal_radius=0.5 * world.goal_radius)
    for n in (cfg.mintime_intervals, round(1.25 * cfg.mintime_intervals)):  # SLSQP sometimes stalls: retry once
        found = min_time_trajectory(inner, cfg.mintime_acc * max_acc, cfg.speed, cfg.drone_radius + cfg.mintime_margin,
                                    j_max=cfg.mintime_jerk * airframe_jerk(max_acc, max_rate), n=n)
        if found is None or found.converged:
            break
    return (*found.sample(MINTIME_DT), found.time_s) if found is not None and found.converged else None


class ExpertPilot:
    """Cost-to-go pilot for N environments of a :class:`~drone_nav.envs.core.NavCore`
    (see :class:`drone_nav.flights.Pilot`): ``reset(core, ids)`` builds the fields of those
    environments' worlds; calling it gives actions (N, 2) in [-1, 1]."""

    def __init__(self, cfg: ExpertConfig | None = None, cache_size: int = 256) -> None:
        self.cfg = ExpertConfig() if cfg is None else cfg
        self.fields: np.ndarray | None = None  # (N, 2, ny, nx) m: with the margin, without it
        self.origin: np.ndarray | None = None  # (N, 2) m, lower-left corner of cell [0, 0]
        self._cache: dict[int, tuple[World, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.clear: np.ndarray | None = None  # (N, ny, nx) m beyond the footprint to the nearest obstacle
        self.goal_xy: np.ndarray | None = None  # (N, 2) m
        self._path: _Paths | None = None  # the "track" law's planned paths
        self._flight: _Flights | None = None  # the "mintime" law's planned flights
        self._plans: dict[tuple[int, float, float], tuple[World, tuple | None]] = {}  # the mintime law's, per world
        self._kp_vel, self._period = 1.0, 0.02  # the flown drone's velocity loop gain (1/s), control period (s)
        self._cache_size = cache_size
        a = 2.0 * np.pi * np.arange(self.cfg.n_dirs) / self.cfg.n_dirs
        self._dirs = np.stack([np.cos(a), np.sin(a)], axis=1)  # (K, 2)
        self._frac = np.array([0.25, 0.5, 0.75, 1.0])

    # ------------------------------------------------------------------------------------------ fields
    def _world_fields(self, world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        hit = self._cache.get(id(world))
        if hit is not None and hit[0] is world:
            return hit[1], hit[2], hit[3]
        c = self.cfg
        if c.soft_margin > 0:  # one field over the footprint's free space, weighted near the obstacles
            main, grid = cost_to_go(world, c.drone_radius, c.resolution, c.soft_margin, c.soft_weight)
        else:
            main, grid = cost_to_go(world, c.drone_radius + c.margin, c.resolution)
        tight, footprint = cost_to_go(world, c.drone_radius, c.resolution)
        both = np.stack([main, tight]).astype(np.float32)
        clear = (ndimage.distance_transform_edt(~footprint.blocked) * c.resolution).astype(np.float32)
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        self._cache[id(world)] = (world, both, grid.origin, clear)
        return both, grid.origin, clear

    def reset(self, core: object, ids: np.ndarray) -> None:
        """Build (or fetch) the fields of environments ``ids``' current worlds."""
        worlds: list[World] = core.worlds  # type: ignore[attr-defined]
        n = len(worlds)
        ids = np.asarray(ids, dtype=np.int64).ravel()
        if ids.size == 0:
            return
        new = {int(i): self._world_fields(worlds[i]) for i in ids}
        shape = np.max([f.shape for f, _, _ in new.values()], axis=0)  # (2, ny, nx)
        if self.fields is None or self.fields.shape[0] != n:
            self.fields = np.full((n, *shape), np.inf, dtype=np.float32)
            self.clear = np.zeros((n, *shape[1:]), dtype=np.float32)
            self.origin = np.zeros((n, 2))
            self.goal_xy = np.zeros((n, 2))
            self._path = _Paths(n, self.cfg.path_points)
        elif np.any(self.fields.shape[1:] < shape):  # a larger world: pad every field to the new size
            old, old_clear = self.fields, self.clear
            self.fields = np.full((n, *np.maximum(shape, old.shape[1:])), np.inf, dtype=np.float32)
            self.fields[:, :, :old.shape[2], :old.shape[3]] = old
            self.clear = np.zeros((n, *self.fields.shape[2:]), dtype=np.float32)
            self.clear[:, :old_clear.shape[1], :old_clear.shape[2]] = old_clear  # type: ignore[union-attr]
        for i, (f, origin, clear) in new.items():
            self.fields[i] = np.inf
            self.fields[i, :, :f.shape[1], :f.shape[2]] = f
            self.clear[i] = 0.0  # type: ignore[index]
            self.clear[i, :clear.shape[0], :clear.shape[1]] = clear  # type: ignore[index]
            self.origin[i] = origin  # type: ignore[index]
            self.goal_xy[i] = worlds[i].goal[:2]  # type: ignore[index]
        self._path.count[ids] = 0  # type: ignore[union-attr]  # the track law plans at the first step
        ctrl = core.drone_cfg.controller  # type: ignore[attr-defined]
        self._kp_vel, self._period = ctrl.kp_vel_xy, 1.0 / ctrl.velocity_hz
        if self.cfg.law == "mintime":
            if self._flight is None or len(self._flight.count) != n:
                self._flight = _Flights(n)
            for i in ids:
                plan = self._mintime_plan(worlds[i], ctrl.max_acc_xy, ctrl.max_rate_rp)
                if plan is None:
                    self._flight.live[i] = False
                else:
                    self._flight.put(int(i), *plan)

    def _mintime_plan(self, world: World, max_acc: float, max_rate: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """:func:`mintime_plan` of ``world`` for this expert's config, planned once per world and drone (cached)."""
        key = (id(world), max_acc, max_rate)
        hit = self._plans.get(key)
        if hit is not None and hit[0] is world:
            return hit[1]
        plan = mintime_plan(world, self.cfg, max_acc, max_rate)
        if len(self._plans) >= self._cache_size:
            self._plans.pop(next(iter(self._plans)))
        self._plans[key] = (world, plan)
        return plan

    def _lookup(self, which: int, env: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Field ``which`` (0: with the margin, 1: without) of environments ``env`` (M,) at points
        ``pts`` (M, P, 2) m; ``inf`` outside the grid."""
        assert self.fields is not None and self.origin is not None
        return _sample(self.fields[:, which], self.origin, self.cfg.resolution, env, pts, np.inf)

    def _clearance(self, env: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Clearance (m beyond the footprint; 0 inside it or outside the grid) of environments ``env`` (M,)
        at points ``pts`` (M, P, 2) m."""
        assert self.clear is not None and self.origin is not None
        return _sample(self.clear, self.origin, self.cfg.resolution, env, pts, 0.0)

    # ------------------------------------------------------------------------------------------ commands
    def _swept(self, env: np.ndarray, pts: np.ndarray, movers: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(M, P) m: how deep points ``pts`` (M, P, 2) of environments ``env`` (M,) lie inside the strips the
        movers (``movers`` (N, S, 5): x, y, vx, vy, radius) sweep from ``t`` - ``mover_window`` to ``t`` +
        ``mover_window`` s from now (``t`` (M,): when the drone gets there), grown by the footprint and
        ``mover_margin`` (the deepest over the movers; <= 0: outside them all)."""
        c = self.cfg
        mv = movers[env]  # (M, S, 5)
        v = mv[:, None, :, 2:4]
        t0 = np.maximum(t - c.mover_window, 0.0)[:, None, None, None]
        a = mv[:, None, :, :2] + t0 * v  # (M, 1, S, 2): where the strip starts
        ab = (t[:, None, None, None] + c.mover_window - t0) * v  # and its sweep
        ap = pts[:, :, None, :] - a  # (M, P, S, 2)
        u = np.clip(np.sum(ap * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
        dist = np.linalg.norm(ap - u[..., None] * ab, axis=-1)  # (M, P, S)
        reach = mv[:, None, :, 4] + c.drone_radius + c.mover_margin
        depth = np.where(mv[:, None, :, 4] > 0, reach - dist, -np.inf)
        return depth.max(axis=-1) if depth.shape[-1] else np.full(depth.shape[:2], -np.inf)

    def _descend(self, pts: np.ndarray, movers: np.ndarray | None = None, t: np.ndarray | None = None,
                 env: np.ndarray | None = None) -> np.ndarray:
        """Best heading (M, 2) from one point each (M, 2) of environments ``env`` (M,; default: all, in order):
        to the candidate ``step`` m away nearest the goal
        by the field and reached along a free segment (margin field first, then the tight one, both clear of
        the movers' strips around the time ``t`` (N,) s the drone gets there, if ``movers`` (N, S, 5) are
        given; then, inside a strip, the free segment that
        leaves it fastest; then the tight field alone; inside all, towards the nearest free cell; zero where
        nothing is free)."""
        c = self.cfg
        m = len(pts)
        env = np.arange(m) if env is None else env
        heading = np.zeros((m, 2))
        todo = np.ones(m, dtype=bool)
        seg = pts[:, None, None, :] + (c.step * self._frac[None, None, :, None]) * self._dirs[None, :, None, :]
        passes = (((0, "dodge"), (1, "dodge"), (1, "escape"), (1, "")) if movers is not None
                  else ((0, ""), (1, "")))
        for which, how in passes:
            if not todo.any():
                break
            e = np.nonzero(todo)[0]  # rows of pts; env[e] are their environments
            flat = seg[e].reshape(len(e), -1, 2)
            vals = self._lookup(which, env[e], flat)
            if how:
                depth = self._swept(env[e], flat, movers, t[e])  # type: ignore[arg-type,index]
                if how == "dodge":
                    vals[depth > 0.0] = np.inf
            vals = vals.reshape(len(e), c.n_dirs, len(self._frac))
            score = np.where(np.isfinite(vals).all(axis=2), vals[..., -1], np.inf)
            if how == "escape":  # shallowest at the segment's end, among segments free of static obstacles
                end = depth.reshape(len(e), c.n_dirs, len(self._frac))[..., -1]
                score = np.where(np.isfinite(score) & np.isfinite(end), end, np.inf)
            ok = np.isfinite(score).any(axis=1)
            heading[e[ok]] = self._dirs[np.argmin(score[ok], axis=1)]
            todo[e[ok]] = False
        if todo.any():
            e = np.nonzero(todo)[0]
            vals = self._lookup(1, env[e], pts[e, None, :] + c.step * self._dirs[None])
            found = np.isfinite(vals.min(axis=1))
            heading[e[found]] = self._dirs[np.argmin(vals[found], axis=1)]
        return heading

    def _stop_cap(self, arrive_speed: float, to_goal: np.ndarray, flown: np.ndarray | float) -> np.ndarray:
        """(N,) m/s: the speed from which the drone still slows to ``arrive_speed`` at the goal braking at
        ``brake``, v^2 = v_a^2 + 2 brake d, over the distance ``to_goal`` (N, 2) m less what it flies before
        the command takes hold (``flown``, m)."""
        left = np.maximum(np.linalg.norm(to_goal, axis=1) - flown, 0.0)
        return np.sqrt(arrive_speed**2 + 2.0 * self.cfg.brake * left)

    def _trace(self, q: np.ndarray, movers: np.ndarray | None = None, pace: np.ndarray | None = None,
               ahead: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The descent path from points ``q`` (N, 2): its points (N, J + 1, 2) and step headings (N, J, 2);
        with ``movers``, step j is timed at (``ahead`` + j ``step`` / ``pace``) s from now."""
        c = self.cfg
        n = len(q)
        pts = np.empty((n, c.trace_steps + 1, 2))
        dirs = np.empty((n, c.trace_steps, 2))
        pts[:, 0] = q
        for j in range(c.trace_steps):
            t = None if movers is None else ahead + c.step * j / pace  # type: ignore[operator]
            dirs[:, j] = self._descend(pts[:, j], movers, t)
            pts[:, j + 1] = pts[:, j] + c.step * dirs[:, j]
        return pts, dirs

    def _turn_speed(self, vel_xy: np.ndarray, speed_now: np.ndarray, dirs: np.ndarray,
                    ahead: np.ndarray) -> np.ndarray:
        """(N,) m/s: the speed at which every turn of the traced headings ``dirs`` (traced from ``ahead`` (N,)
        s of flight ahead) can be made at ``a_lat``."""
        c = self.cfg
        h = np.where(speed_now[:, None] > 0.5, vel_xy / np.maximum(speed_now, 1e-9)[:, None], dirs[:, 0])
        theta = np.arccos(np.clip(np.einsum("nk,njk->nj", h, dirs), -1.0, 1.0))  # (N, J) turn still to make
        s_ahead = (ahead * speed_now)[:, None] + c.step * np.arange(c.trace_steps)[None, :] + c.step
        v_turn = np.sqrt(c.a_lat * s_ahead / np.maximum(theta, 1e-3)).min(axis=1)
        return np.clip(v_turn, c.min_speed, c.speed)

    def velocity(self, pos_xy: np.ndarray, vel_xy: np.ndarray, goal_xy: np.ndarray,
                 arrive_speed: float | None = None, movers: np.ndarray | None = None,
                 lead: np.ndarray | None = None) -> np.ndarray:
        """Commanded horizontal velocity (N, 2) m/s from positions (N, 2) m and velocities (N, 2) m/s (and the
        moving cylinders (N, S, 5): x, y, vx, vy, radius; see :meth:`NavCore.movers_now`; and the command
        delays (N,) s to lead by, beyond ``predict``).

        Traces the descent path ``trace_steps`` x ``step`` m ahead from the predicted position, aims at the
        point ``carrot_time`` x speed along it, and caps the speed so that every turn of the traced path can
        be made at lateral acceleration ``a_lat``: v <= sqrt(a_lat s / theta) for a turn of theta rad at
        s m ahead.
        """
        c = self.cfg
        n = len(pos_xy)
        ahead = np.full(n, c.predict) if lead is None else c.predict + lead  # (N,) s
        q = pos_xy + ahead[:, None] * vel_xy
        speed_now = np.linalg.norm(vel_xy, axis=1)
        pts, dirs = self._trace(q)
        speed = self._turn_speed(vel_xy, speed_now, dirs, ahead)
        if movers is not None:  # trace again, timing each step at the speed the static path allows
            pts, dirs = self._trace(q, movers, np.maximum(speed, speed_now), ahead)
            speed = self._turn_speed(vel_xy, speed_now, dirs, ahead)
        if arrive_speed is not None:  # stop at the goal: v^2 = v_a^2 + 2 a d over the distance left once the
            # command takes hold (the lead's worth of flight at the present speed is gone by then)
            speed = np.minimum(speed, self._stop_cap(arrive_speed, goal_xy - pos_xy, ahead * speed_now))
        k = np.clip(np.round(c.carrot_time * np.maximum(speed, speed_now) / c.step).astype(np.int64),
                    1, c.trace_steps)
        if c.guard_horizon > 0.0:
            speed = self._guard(pos_xy, vel_xy, pts, k, speed, ahead)
        u = self._aim(pts, k, pos_xy)
        moving = np.any(dirs != 0.0, axis=(1, 2))
        return np.where(moving[:, None], u * speed[:, None], 0.0)

    @staticmethod
    def _aim(pts: np.ndarray, k: np.ndarray, pos_xy: np.ndarray) -> np.ndarray:
        """(N, 2): unit vectors from ``pos_xy`` (N, 2) to point ``k`` (N,) of the traced paths ``pts`` (N, J + 1, 2)
        (zero where they coincide)."""
        d = pts[np.arange(len(pts)), k] - pos_xy
        norm = np.linalg.norm(d, axis=1)
        return np.where(norm[:, None] > 1e-6, d / np.maximum(norm, 1e-9)[:, None], 0.0)

    def _guard(self, pos_xy: np.ndarray, vel_xy: np.ndarray, pts: np.ndarray, k: np.ndarray, speed: np.ndarray,
               ahead: np.ndarray) -> np.ndarray:
        """(N,) m/s: ``speed`` x the largest of ``guard_scales`` that the look-ahead guard lets through (see
        :class:`ExpertConfig`). Each is flown forward ``guard_horizon`` s: from the drone's position ``pos_xy`` and
        velocity ``vel_xy`` (N, 2), after its command delay (``ahead`` less ``predict``, s) at the present velocity,
        aiming along the traced paths ``pts`` (N, J + 1, 2) ``k`` (N,) points ahead of the nearest one (the law's
        aim), through a first-order velocity loop of time constant 1 / kp_vel_xy, in steps of the control period.
        The fastest that keeps ``guard_clearance`` (or the clearance now, where that is less) wins; where none
        does, the one that comes least close."""
        c = self.cfg
        n = len(pos_xy)
        scales = np.asarray(c.guard_scales)
        m = len(scales)
        env = np.repeat(np.arange(n), m)  # (N M,): environment of each (drone, scale) pair
        cap = (speed[:, None] * scales[None, :]).reshape(-1)
        delay = np.maximum(ahead - c.predict, 0.0)
        p = np.repeat(pos_xy + delay[:, None] * vel_xy, m, axis=0)
        v = np.repeat(vel_xy, m, axis=0)
        paths, offset = pts[env], k[env]
        blend = 1.0 - np.exp(-self._kp_vel * self._period)
        least = np.full(n * m, np.inf)
        for _ in range(max(1, round(c.guard_horizon / self._period))):
            near = np.argmin(np.sum((paths - p[:, None, :]) ** 2, axis=2), axis=1)
            aim = self._aim(paths, np.minimum(near + offset, c.trace_steps), p)
            v = v + blend * (aim * cap[:, None] - v)
            p = p + self._period * v
            least = np.minimum(least, self._clearance(env, p[:, None, :])[:, 0])
        least = least.reshape(n, m)
        now = self._clearance(np.arange(n), pos_xy[:, None, :])[:, 0]
        safe = least >= np.minimum(c.guard_clearance, now)[:, None]
        pick = np.where(safe.any(axis=1), np.argmax(safe, axis=1), np.argmax(least, axis=1))
        return speed * scales[pick]

    # ------------------------------------------------------------------------------------------ track law
    def _plan(self, env: np.ndarray, start: np.ndarray, speed0: np.ndarray) -> None:
        """Plan the paths of environments ``env`` (M,) from ``start`` (M, 2) m, flown at ``speed0`` (M,) m/s now."""
        c = self.cfg
        paths = self._path
        assert paths is not None and self.goal_xy is not None
        m, n_pts = len(env), c.path_points
        # 1. The descent path, `step` m at a time, until within step / 2 of the goal point (it stays there); enough
        # steps for n_pts points of path_step m.
        n_raw = int(np.ceil(n_pts * c.path_step / c.step)) + 1
        raw = np.empty((m, n_raw + 1, 2))
        raw[:, 0] = start
        goal = self.goal_xy[env]
        for j in range(n_raw):
            heading = self._descend(raw[:, j], env=env)
            there = np.linalg.norm(raw[:, j] - goal, axis=1) <= 0.5 * c.step
            raw[:, j + 1] = raw[:, j] + np.where(there[:, None], 0.0, c.step * heading)
        # 2. Resampled every path_step m.
        arc = np.concatenate([np.zeros((m, 1)), np.cumsum(np.linalg.norm(np.diff(raw, axis=1), axis=-1), axis=1)],
                             axis=1)
        length = arc[:, -1]
        count = np.clip((length / c.path_step).astype(np.int64) + 1, 2, n_pts)
        at = np.minimum(np.arange(n_pts)[None, :] * c.path_step, length[:, None])
        pts = np.stack([np.stack([np.interp(at[i], arc[i], raw[i, :, d]) for d in range(2)], axis=-1)
                        for i in range(m)])
        # 3. Elastic band: each pass moves every inner point halfway to its neighbours' midpoint (shorter, smoother),
        # then away from obstacles nearer than band_clearance; a move that would bring the point nearer than
        # band_floor (or than it already was) is refused. The first and last points stay.
        floor = np.minimum(self._clearance(env, pts), c.band_floor)[:, 1:-1]
        fixed = np.arange(n_pts)[None, 1:-1] >= (count[:, None] - 1)
        ex, ey = np.array([c.resolution, 0.0]), np.array([0.0, c.resolution])
        for _ in range(c.band_iterations):
            cand = 0.5 * pts[:, 1:-1] + 0.25 * (pts[:, :-2] + pts[:, 2:])
            grad = np.stack([self._clearance(env, cand + ex) - self._clearance(env, cand - ex),
                             self._clearance(env, cand + ey) - self._clearance(env, cand - ey)], -1)
            norm = np.linalg.norm(grad, axis=-1, keepdims=True)
            deficit = np.clip(c.band_clearance - self._clearance(env, cand), 0.0, None)[..., None]
            cand = cand + 0.5 * deficit * np.where(norm > 1e-6, grad / np.maximum(norm, 1e-9), 0.0)
            ok = (self._clearance(env, cand) >= floor) & ~fixed
            pts[:, 1:-1] = np.where(ok[..., None], cand, pts[:, 1:-1])
        # 4. Tangents, curvature (turn between the chords `curvature_window` points either side, smoothed), and the
        # speed profile: v <= sqrt(a_lat / curvature), speeding up at a_acc from the present speed, slowing at decel.
        w, idx = c.curvature_window, np.arange(n_pts)
        ahead, behind = pts[:, np.minimum(idx + w, n_pts - 1)], pts[:, np.maximum(idx - w, 0)]
        chord = ahead - behind
        norm = np.linalg.norm(chord, axis=-1, keepdims=True)
        tangent = np.where(norm > 1e-9, chord / np.maximum(norm, 1e-9), 0.0)
        t1, t2 = pts - behind, ahead - pts
        turn = np.abs(np.arctan2(t1[..., 0] * t2[..., 1] - t1[..., 1] * t2[..., 0], np.einsum("nmk,nmk->nm", t1, t2)))
        span = 0.5 * (np.linalg.norm(t1, axis=-1) + np.linalg.norm(t2, axis=-1))
        curv = np.where((span > 1e-6) & (idx[None] < count[:, None] - 1), turn / np.maximum(span, 1e-6), 0.0)
        if c.curvature_smooth > 0:
            kernel = np.ones(2 * c.curvature_smooth + 1) / (2 * c.curvature_smooth + 1)
            curv = np.stack([np.convolve(k, kernel, mode="same") for k in curv])
        v = np.minimum(np.sqrt(c.a_lat / np.maximum(curv, 1e-6)), c.speed)
        gap = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
        v[:, 0] = np.minimum(v[:, 0], np.maximum(speed0, c.min_speed))
        for j in range(1, n_pts):
            v[:, j] = np.minimum(v[:, j], np.sqrt(v[:, j - 1] ** 2 + 2.0 * c.a_acc * gap[:, j - 1]))
        for j in range(n_pts - 2, -1, -1):
            v[:, j] = np.minimum(v[:, j], np.sqrt(v[:, j + 1] ** 2 + 2.0 * c.decel * gap[:, j]))
        paths.pts[env], paths.tangent[env], paths.speed[env] = pts, tangent, np.maximum(v, c.min_speed)
        paths.count[env], paths.near[env] = count, 0

    def track_velocity(self, pos_xy: np.ndarray, vel_xy: np.ndarray, arrive_speed: float | None = None,
                       lead: np.ndarray | None = None, ids: np.ndarray | None = None) -> np.ndarray:
        """The track law's horizontal velocity command (M, 2) m/s from positions (M, 2) m and velocities (M, 2) m/s
        of environments ``ids`` (M,; default: all, in order) (and command delays (M,) s to lead by): plans where
        there is no path yet, or the drone is more than ``replan_error`` from its path, or at its path's end short
        of the goal; then the profile's speed along the tangent ``lead_time`` (+ delay) s of flight ahead of the
        nearest path point, plus ``k_cross`` x the cross-track error back towards the path."""
        c = self.cfg
        paths = self._path
        assert paths is not None and self.goal_xy is not None
        env = np.arange(len(pos_xy)) if ids is None else np.asarray(ids, dtype=np.int64)
        speed_now = np.linalg.norm(vel_xy, axis=1)
        last = np.maximum(paths.count[env] - 1, 0)
        window = np.minimum(np.clip(paths.near[env][:, None] + np.arange(-5, 60)[None, :], 0, None), last[:, None])
        dist = np.linalg.norm(paths.pts[env[:, None], window] - pos_xy[:, None], axis=-1)
        near = window[np.arange(len(env)), np.argmin(dist, axis=1)]
        off = np.linalg.norm(pos_xy - paths.pts[env, near], axis=1)
        goal = self.goal_xy[env]
        short = (near >= last) & (np.linalg.norm(pos_xy - goal, axis=1) > c.step)
        replan = (paths.count[env] == 0) | (off > c.replan_error) | short
        if replan.any():
            self._plan(env[replan], pos_xy[replan], speed_now[replan])
            near = np.where(replan, 0, near)
            last = np.maximum(paths.count[env] - 1, 0)
        paths.near[env] = near
        ahead = c.lead_time if lead is None else c.lead_time + lead
        k = np.minimum(near + np.round(ahead * speed_now / c.path_step).astype(np.int64), last)
        tangent = paths.tangent[env, k]
        normal = np.stack([-paths.tangent[env, near, 1], paths.tangent[env, near, 0]], axis=1)
        cross = np.einsum("nk,nk->n", pos_xy - paths.pts[env, near], normal)
        speed = paths.speed[env, k]
        if arrive_speed is not None:  # stop at the goal, as the trace law does
            speed = np.minimum(speed, self._stop_cap(arrive_speed, goal - pos_xy, ahead * speed_now))
        return speed[:, None] * tangent - c.k_cross * cross[:, None] * normal

    # ------------------------------------------------------------------------------------------ mintime law
    def mintime_velocity(self, pos_xy: np.ndarray, vel_xy: np.ndarray, arrive_speed: float | None = None,
                         lead: np.ndarray | None = None) -> np.ndarray:
        """The mintime law's horizontal velocity command (N, 2) m/s from positions (N, 2) m and velocities (N, 2)
        m/s (and command delays (N,) s to lead by); advances each episode's clock by one control period.

        The acceleration asked is the plan's ``mintime_delay`` s ahead plus ``mintime_kp`` x the position error and
        ``mintime_kv`` x the velocity error against where the plan is now (with a command delay d the plan's clock
        starts when the first command lands, and the state is extrapolated d ahead), and the command is the velocity the
        drone's velocity loop (gain kp_vel_xy) turns into that acceleration: v + a / kp_vel_xy. Past the plan's end (it
        ends at half the goal disc's radius) the command is straight at the goal at the plan's last speed. Environments
        without a plan, or whose drone is more than ``mintime_stray`` from where its plan has it (then for the rest of
        the episode), fly the track law."""
        c = self.cfg
        fl = self._flight
        assert fl is not None and self.goal_xy is not None
        # With a command delay d the plan's clock starts when the first command lands: the command given at the
        # episode's time t lands at plan time t, and is compared with the state extrapolated to then.
        d = (np.zeros(len(pos_xy)) if lead is None else lead)[:, None]
        _, _, a_now = fl.at(np.maximum(fl.clock - d[:, 0], 0.0))  # the drone's acceleration, as the plan has it
        vel_at = vel_xy + d * a_now
        pos_at = pos_xy + d * vel_xy + 0.5 * d * d * a_now
        p, v, _ = fl.at(fl.clock)
        _, _, a = fl.at(fl.clock + c.mintime_delay)
        err = p - pos_at
        over = fl.clock >= fl.duration  # past the plan's end (inside the goal disc's inner half): straight at the goal
        strayed = fl.live & ~over & (np.linalg.norm(err, axis=1) > c.mintime_stray)
        if strayed.any():
            fl.live[strayed] = False
            self._path.count[strayed] = 0  # type: ignore[union-attr]  # the track law plans from here
        fl.clock += self._period
        want = a + c.mintime_kv * (v - vel_at) + c.mintime_kp * err
        cmd = vel_at + want / self._kp_vel
        if over.any():
            to_goal = self.goal_xy[over] - pos_xy[over]
            cmd[over] = to_goal / np.maximum(np.linalg.norm(to_goal, axis=1), 1e-9)[:, None] * \
                np.linalg.norm(v[over], axis=1)[:, None]
        if arrive_speed is not None:  # stop at the goal, as the other laws do (the drone then falls behind its
            # plan and the track law takes over)
            speed = np.linalg.norm(cmd, axis=1)
            cap = self._stop_cap(arrive_speed, self.goal_xy - pos_xy, d[:, 0] * np.linalg.norm(vel_xy, axis=1))
            cmd *= np.minimum(1.0, cap / np.maximum(speed, 1e-9))[:, None]
        off_plan = ~fl.live
        if off_plan.any():
            ids = np.flatnonzero(off_plan)
            cmd[off_plan] = self.track_velocity(pos_xy[off_plan], vel_xy[off_plan], arrive_speed,
                                                None if lead is None else lead[off_plan], ids)
        return cmd

    def __call__(self, core: object, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 2) in [-1, 1] for :func:`drone_nav.flights.fly`."""
        if self.fields is None:
            raise RuntimeError("ExpertPilot: call reset(core, ids) before asking for actions")
        env_cfg = core.env_cfg  # type: ignore[attr-defined]
        pos = core.sim.pos[:, :2]  # type: ignore[attr-defined]
        movers = core.movers_now()  # type: ignore[attr-defined]
        aware = self.cfg.mover_window > 0 and movers.shape[1] > 0 and bool(np.any(movers[..., 4] > 0))
        perturb = core.perturb  # type: ignore[attr-defined]
        lead = None
        if self.cfg.lead_latency and perturb is not None and np.any(perturb.k_act > 0):
            lead = perturb.k_act * perturb.dt  # (N,) s: each environment's command delay
        if self.cfg.law == "mintime" and not aware:
            v = self.mintime_velocity(pos, core.sim.vel[:, :2], env_cfg.arrive_speed, lead)  # type: ignore[attr-defined]
        elif self.cfg.law == "track" and not aware:
            v = self.track_velocity(pos, core.sim.vel[:, :2], env_cfg.arrive_speed, lead)  # type: ignore[attr-defined]
        else:
            v = self.velocity(pos, core.sim.vel[:, :2], core.goal[:, :2],  # type: ignore[attr-defined]
                              env_cfg.arrive_speed, movers if aware else None, lead)
        return np.clip(v / env_cfg.max_command_speed, -1.0, 1.0)
