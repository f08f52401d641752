"""The task over N simulations: the engine under both the gymnasium and the TorchRL environments.

``NavCore`` owns a :class:`~drone_nav.sim.BatchSimulation`, one world per environment (from a
:class:`~drone_nav.envs.sources.WorldSource`, with its :class:`~drone_nav.envs.sources.Curriculum`),
per-environment random generators, and the episode bookkeeping; observations, rewards and termination
come from :mod:`drone_nav.task`. Where the worlds come from is :mod:`drone_nav.envs.sources`.
Environment i draws its start perturbations (and its worlds, for a generating source) from
``SeedSequence(seed).spawn(N)[i]``, so a given seed gives the same episodes whatever N and whichever
wrapper.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from drone_nav import names, task
from drone_nav.config import DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.envs.geodesic import FieldStack, GeodesicField
from drone_nav.envs.sources import (  # noqa: F401 -- the sources, re-exported where they used to live
    Curriculum,
    FixedWorld,
    GeneratedWorlds,
    MixedWorlds,
    WorldList,
    WorldSource,
    as_source,
)
from drone_nav.sim import BatchSimulation
from drone_nav.world.build import build_model, cylinder_geometry, mover_positions
from drone_nav.world.layout import World


class ActionError(ValueError):
    """An action is NaN, infinite or of the wrong shape."""


REFERENCE_CLEARANCE = 0.05
"""m beyond the footprint: a ``spread_reference`` start keeps its start noise only this clear of every obstacle."""
_PLANS: dict[tuple[int, float, float, float], tuple[World, tuple | None]] = {}
"""``spread_reference``: the minimum-time plans of the last few worlds (by identity, speed and drone limits), so
that environments built again on one world in one process (the gym and TorchRL wrappers, tests) plan once."""
GUIDE_RADIUS = 0.5
"""m: how far out the ``obs_guide`` direction compares the geodesic field."""
GUIDE_HEADINGS = 32
"""Headings the ``obs_guide`` direction compares."""
GUIDE_SOFTNESS = 0.05
"""m: temperature of the soft minimum over those headings' field values."""
_GUIDE_DIRS = np.stack([np.cos(2 * np.pi * np.arange(GUIDE_HEADINGS) / GUIDE_HEADINGS),
                        np.sin(2 * np.pi * np.arange(GUIDE_HEADINGS) / GUIDE_HEADINGS)], axis=1)


class NavCore:
    """N environments of the paper's task stepped together (all arrays have leading dimension N)."""

    def __init__(self, worlds: World | WorldSource | Sequence[World], nsim: int = 1, *,
                 env_cfg: EnvConfig | None = None, drone_cfg: DroneConfig | None = None,
                 nthread: int = 0, seed: int = 0) -> None:
        self.env_cfg = EnvConfig() if env_cfg is None else env_cfg
        self.drone_cfg = DroneConfig() if drone_cfg is None else drone_cfg
        self.source = as_source(worlds)
        self.nsim = nsim
        self.seed(seed)
        first = self.source.sample(np.random.default_rng(seed))
        n_movers = max(int(getattr(self.source, "max_movers", 0)), len(first.movers))
        self.wm = build_model(first, self.drone_cfg, n_slots=max(self.source.max_cylinders, first.n_cylinders),
                              n_mover_slots=n_movers)
        if not self.env_cfg.sensors:
            self.wm.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
        self.sim = BatchSimulation(self.wm.model, nsim, nthread, self.drone_cfg)
        self.worlds: list[World] = [first] * nsim
        if self.source.dynamic:
            self._geom_pos = self.sim.expand("geom_pos")
            self._geom_size = self.sim.expand("geom_size")
            self._site_pos = self.sim.expand("site_pos")
        # Moving cylinders: (N, slots, 4) x, y, vx, vy and (N, slots) radius (0: unused), mocap positions.
        self._movers = np.zeros((nsim, n_movers, 4))
        self._mover_r = np.zeros((nsim, n_movers))
        self._mover_top = np.zeros((nsim, n_movers))
        self._mocap = self.sim.batch.bind("mocap_pos") if n_movers else None
        # Cylinder slots per environment (x, y, radius, top), for the proximity term and analytic rays;
        # parked slots have radius -1 (see _circles).
        self._check_rays(first)
        self._cyl = np.tile(self._slots(first), (nsim, 1, 1))
        self._footprint = self.drone_cfg.airframe.footprint_radius
        self.goal = np.tile(first.goal, (nsim, 1))
        self.goal_radius = np.full(nsim, first.goal_radius)
        self.bounds = np.tile(first.bounds, (nsim, 1))
        self.steps = np.zeros(nsim, dtype=np.int64)
        # Curriculum (a source with levels): each environment's band, and how its last episode ended.
        self.curriculum = Curriculum(self.source, nsim)
        self.dist_prev = np.zeros(nsim)
        self.u_prev = np.zeros(nsim)
        self.episode_return = np.zeros(nsim)
        self.perturb = None
        if self.env_cfg.randomization.enabled:
            from drone_nav.envs.robust import Perturbations

            self.perturb = Perturbations(self.env_cfg.randomization, self.sim, self.env_cfg.obs_dim,
                                         1.0 / self.drone_cfg.controller.velocity_hz,
                                         self.env_cfg.n_rays if self.env_cfg.obs_mode == "ranger" else 0)
        # Range history (EnvConfig.ray_history): the scans of the last ray_history * history_stride steps.
        depth = self.env_cfg.ray_history * self.env_cfg.history_stride
        self._scans = np.ones((nsim, depth, self.env_cfg.n_rays), dtype=np.float32)
        self._rays = task.ray_directions(self.env_cfg.n_rays)
        self._rays_xy = np.ascontiguousarray(self._rays[:, :2])  # for the analytic rays
        self._ray_groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
        self._ray_groups[names.OBSTACLE_GROUP] = 1
        # Geodesic distance fields (progress_distance = 'geodesic', spread_starts): one per world, cached.
        self._geo_cache: dict[int, tuple[World, GeodesicField, np.ndarray]] = {}
        self._geo: FieldStack | None = None
        self._flown: tuple[World, np.ndarray] | None = None
        """``EnvConfig.spread_flown``: the static world and its spread-start cells with the flown band added."""
        if self.env_cfg.uses_geodesic:
            geo, _ = self._geodesic(first)
            self._geo = FieldStack([geo] * nsim)
        self._reference: tuple[World, np.ndarray, np.ndarray] | None = None
        """``EnvConfig.spread_reference``: the static world, and its fast flight's start states (positions (K, 2) m,
        velocities (K, 2) m/s), once switched on (:meth:`set_reference`)."""
        self._reference_on = False
        if self.env_cfg.spread_reference > 0:
            if self.source.dynamic:
                raise ValueError("EnvConfig.spread_reference needs one static world (this env samples its worlds, and "
                                 "each would need its own minimum-time plan); set it to 0")
            if not self.env_cfg.spread_reference_after_solve:
                self.set_reference(True)

    def _geodesic(self, world: World) -> tuple[GeodesicField, np.ndarray]:
        """The world's geodesic field and the cells a spread-out start may use (cached by identity)."""
        hit = self._geo_cache.get(id(world))
        if hit is not None and hit[0] is world:
            return hit[1], hit[2]
        cfg = self.env_cfg
        geo = GeodesicField(world, self.drone_cfg.airframe.footprint_radius, soft_margin=cfg.geodesic_margin,
                            soft_weight=cfg.geodesic_weight)
        d_start = float(geo(world.start[None, :2])[0])
        cells = np.zeros((0, 2))
        if cfg.spread_starts > 0:
            way = geo.descent(world.start[:2]) if np.isfinite(cfg.spread_width) else None
            if way is not None and cfg.spread_plain_way and cfg.geodesic_margin > 0 and cfg.geodesic_weight > 0:
                plain = GeodesicField(world, self.drone_cfg.airframe.footprint_radius)
                assert plain.values.shape == geo.values.shape, "the plain and soft fields share the planner's grid"
                way = np.concatenate([way, plain.descent(world.start[:2])])
            cells = geo.start_cells(cfg.spread_clearance, d_start, world.goal_radius + 0.5, way, cfg.spread_width)
        if len(self._geo_cache) >= 256:
            self._geo_cache.pop(next(iter(self._geo_cache)))
        self._geo_cache[id(world)] = (world, geo, cells)
        return geo, cells

    def set_reference(self, on: bool) -> bool:
        """``EnvConfig.spread_reference``: from the next reset on, take that share of the spread-out starts from the
        world's fast flight (on; planned at the first call, seconds to a minute) or none (off). Returns whether such
        starts are on (False where the world has no plan)."""
        if not self.env_cfg.spread_reference > 0:
            raise ValueError("set_reference needs EnvConfig.spread_reference > 0")
        if on and self._reference is None:
            self._reference = self._reference_states(self.worlds[0])
        self._reference_on = bool(on) and self._reference is not None
        return self._reference_on

    def _reference_states(self, world: World) -> tuple[World, np.ndarray, np.ndarray] | None:
        """The ``spread_reference`` start states of ``world``: its expert's minimum-time plan every 10 ms, but those
        within ``goal_radius`` + 0.5 m of the goal (as the way's starts); None (with a warning) where it has none."""
        import warnings

        from drone_nav.config.expert import ExpertConfig
        from drone_nav.expert import mintime_plan

        ctrl = self.drone_cfg.controller
        key = (id(world), self.env_cfg.speed_limit, ctrl.max_acc_xy, ctrl.max_rate_rp)
        hit = _PLANS.get(key)
        if hit is not None and hit[0] is world:
            plan = hit[1]
        else:
            plan = mintime_plan(world, ExpertConfig(speed=self.env_cfg.speed_limit), ctrl.max_acc_xy,
                                ctrl.max_rate_rp)
            if len(_PLANS) >= 16:
                _PLANS.pop(next(iter(_PLANS)))
            _PLANS[key] = (world, plan)
        if plan is None:
            warnings.warn(f"EnvConfig.spread_reference: world {world.name!r} has no minimum-time plan (moving "
                          "cylinders, meshes, no way, or the solver did not converge): its spread-out starts lie "
                          "along the way alone", stacklevel=3)
            return None
        pos, vel = plan[0], plan[1]
        far = np.linalg.norm(pos - world.goal[:2], axis=1) > world.goal_radius + 0.5
        return world, np.ascontiguousarray(pos[far]), np.ascontiguousarray(vel[far])

    def set_flown(self, xy: np.ndarray | None) -> int:
        """``EnvConfig.spread_flown``: from the next reset on, spread-out starts may also lie within
        ``spread_width`` of the points ``xy`` (M, 2) m (the failed evaluation flights of this env's static
        world), at the same clearance as those along the way and however far from the goal (a flight from the
        start got there); None or no point: the way's alone. Returns how many start cells the flights add."""
        cfg = self.env_cfg
        if not cfg.spread_flown:
            raise ValueError("set_flown needs EnvConfig.spread_flown = true")
        if self.source.dynamic:
            raise ValueError("set_flown needs one static world (this env samples its worlds)")
        world = self.worlds[0]
        geo, cells = self._geodesic(world)
        pts = np.zeros((0, 2)) if xy is None else np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        ny, nx = geo.values.shape
        ij = np.floor((pts - geo.origin) / geo.resolution).astype(np.int64)
        ij = ij[(ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)]
        if len(ij) == 0:
            self._flown = None
            return 0
        near = np.unique(ij[:, ::-1], axis=0)  # (iy, ix)
        flown = geo.start_cells(cfg.spread_clearance, np.inf, world.goal_radius + 0.5, near, cfg.spread_width)
        both = np.unique(np.concatenate([cells, flown]), axis=0)
        self._flown = (world, both)
        return len(both) - len(cells)

    def goal_distance(self, pos: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """(M,) m from positions ``pos`` (M, >=2) of environments ``ids`` (M,; default all) to their goals:
        straight, or through free space (``EnvConfig.progress_distance``): the Dis_t of the progress term."""
        if self.env_cfg.progress_distance == "geodesic":
            assert self._geo is not None
            return self._geo.lookup(np.arange(self.nsim) if ids is None else ids, pos[:, :2])
        goal = self.goal if ids is None else self.goal[ids]
        dx, dy = goal[:, 0] - pos[:, 0], goal[:, 1] - pos[:, 1]
        return np.sqrt(dx * dx + dy * dy)  # = np.linalg.norm(goal[:, :2] - pos[:, :2], axis=1), fewer calls

    def seed(self, seed: int) -> None:
        """Re-seed every environment's generator: env i uses ``SeedSequence(seed).spawn(N)[i]``; the sensor
        noise stream uses the next one (so a reseeded evaluation under noise repeats exactly)."""
        streams = np.random.SeedSequence(seed).spawn(self.nsim + 1)
        self.rngs = [np.random.default_rng(s) for s in streams[:-1]]
        self._noise_rng = np.random.default_rng(streams[-1])

    @property
    def obs_dim(self) -> int:
        """Observation size."""
        return self.env_cfg.obs_dim

    def _slots(self, world: World) -> np.ndarray:
        pos, size = cylinder_geometry(world, self.wm.n_slots)
        parked = pos[:, 2] < 0
        return np.column_stack([pos[:, :2], np.where(parked, -1.0, size[:, 0]), np.where(parked, -1.0, 2 * pos[:, 2])])

    def movers_now(self) -> np.ndarray:
        """The moving cylinders now, (N, slots, 5): x, y (m), vx, vy (m/s), radius (m; 0 = unused slot)."""
        return np.concatenate([self._movers, self._mover_r[..., None]], axis=-1)

    def _circles(self, grow: float = 0.0) -> np.ndarray:
        """Every cylinder now, static then moving, (N, slots, 4): x, y, radius + ``grow`` (-1: unused slot),
        top height, m."""
        circles = self._cyl
        if self._movers.shape[1]:
            movers = np.stack([self._movers[..., 0], self._movers[..., 1], self._mover_r, self._mover_top], axis=-1)
            circles = np.concatenate([circles, movers], axis=1)
        else:
            circles = circles.copy()
        circles[..., 2] = np.where(circles[..., 2] > 0, circles[..., 2] + grow, -1.0)
        return circles

    def _check_rays(self, world: World) -> None:
        if self.env_cfg.ray_inflate > 0 and self.env_cfg.obs_mode == "ranger" and world.meshes:
            raise ValueError(f"world {world.name!r} has mesh obstacles, but EnvConfig.ray_inflate > 0 models "
                             "cylinders only: use ray_inflate = 0 (MuJoCo rays) for mesh worlds")

    def clearance(self) -> np.ndarray:
        """Horizontal distance from each drone's footprint edge to the nearest (static or moving) cylinder
        surface, (N,) m."""
        c = self._circles()
        p = self.sim.pos[:, None, :2]
        d = np.where(c[..., 2] > 0, np.hypot(p[..., 0] - c[..., 0], p[..., 1] - c[..., 1]) - c[..., 2], np.inf)
        return d.min(axis=1) - self._footprint if d.shape[1] else np.full(self.nsim, np.inf)

    def _load_movers(self, ids: np.ndarray) -> None:
        for i in ids:
            mv = self.worlds[i].movers
            k = len(mv)
            self._movers[i] = 0.0
            self._mover_r[i] = 0.0
            self._movers[i, :k] = mv[:, [0, 1, 4, 5]]
            self._mover_r[i, :k] = mv[:, 2]
            self._mover_top[i] = 0.0
            self._mover_top[i, :k] = mv[:, 3]
            self._mocap[i, self.wm.mover_mocap] = mover_positions(mv, self._movers.shape[1])

    def _move_movers(self, dt: float) -> None:
        """Advance the moving cylinders by ``dt`` s; they bounce off the arena bounds (reflected velocity)."""
        m = self._movers
        m[..., :2] += dt * m[..., 2:]
        for axis, (lo, hi) in enumerate(((0, 2), (1, 3))):
            low = self.bounds[:, lo, None] + self._mover_r
            high = self.bounds[:, hi, None] - self._mover_r
            out = (m[..., axis] < low) | (m[..., axis] > high)
            m[..., axis] = np.clip(m[..., axis], low, high)
            m[..., 2 + axis] = np.where(out, -m[..., 2 + axis], m[..., 2 + axis])
        active = self._mover_r > 0
        xy = self._mocap[:, self.wm.mover_mocap, :2]
        self._mocap[:, self.wm.mover_mocap, :2] = np.where(active[..., None], m[..., :2], xy)

    def _set_world(self, i: int, world: World) -> None:
        self._check_rays(world)
        self.worlds[i] = world
        self._cyl[i] = self._slots(world)
        self.goal[i] = world.goal
        self.goal_radius[i] = world.goal_radius
        self.bounds[i] = world.bounds
        if self.source.dynamic:
            pos, size = cylinder_geometry(world, self.wm.n_slots)
            self._geom_pos[i, self.wm.cylinder_geoms] = pos
            self._geom_size[i, self.wm.cylinder_geoms] = size
            self._site_pos[i, self.wm.goal_site] = world.goal
            self._site_pos[i, self.wm.start_site, :2] = world.start[:2]

    def reset(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Start new episodes in environments ``ids`` (default all); returns all observations (N, obs_dim)."""
        idx = np.arange(self.nsim) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
        if idx.size == 0:
            return self._policy_obs()
        cfg = self.env_cfg
        starts = np.empty((idx.size, 3))
        vels = np.zeros((idx.size, 3))
        self.curriculum.climb(idx, self.rngs)
        for j, i in enumerate(idx):
            rng = self.rngs[i]
            if self.source.dynamic:
                self._set_world(int(i), self.curriculum.sample(int(i), rng))
            w = self.worlds[i]
            noise = rng.uniform(-cfg.start_noise, cfg.start_noise, 2) if cfg.start_noise > 0 else np.zeros(2)
            starts[j] = w.start + np.array([noise[0], noise[1], 0.0])
            if self._geo is not None:
                geo, cells = self._geodesic(w)
                if self._flown is not None and self._flown[0] is w:
                    cells = self._flown[1]
                if self.source.dynamic:
                    self._geo.set(int(i), geo)
                if cfg.spread_starts > 0 and len(cells) and rng.random() < cfg.spread_starts:
                    ref = self._reference if self._reference_on else None
                    if ref is not None and ref[0] is w and rng.random() < cfg.spread_reference:
                        k = int(rng.integers(len(ref[1])))
                        xy = ref[1][k] + noise  # the plan keeps ~0.1 m clear; with its noise a start may not
                        clear = float(w.clearance(xy, walls=True)[0]) - self._footprint >= REFERENCE_CLEARANCE
                        starts[j, :2] = xy if clear else ref[1][k]
                        vels[j, :2] = ref[2][k] * rng.uniform(cfg.spread_reference_slowest, 1.0)
                    else:
                        cell = cells[int(rng.integers(len(cells)))]
                        res = geo.resolution
                        starts[j, :2] = cell + rng.uniform(-0.5 * res, 0.5 * res, 2)
            if cfg.altitude is not None:
                starts[j, 2] = cfg.altitude
        if self.perturb is not None:
            self.perturb.reset(idx, self.rngs)
        if self.source.dynamic or (self.perturb is not None and self.perturb.cfg.physical):
            self.sim.set_const(idx)
        self.sim.reset(idx, pos=starts, vel=vels)
        if self._mocap is not None:
            self._load_movers(idx)
        self.steps[idx] = 0
        self.u_prev[idx] = np.hypot(vels[:, 0], vels[:, 1])  # U_{t-1}: 0 at rest, a moving start's as if commanded
        self.episode_return[idx] = 0.0
        self.dist_prev[idx] = self.goal_distance(starts, idx)
        fresh = np.zeros(self.nsim, dtype=bool)
        fresh[idx] = True
        return self._policy_obs(fresh)

    @property
    def levels(self) -> int:
        """Curriculum bands of the source (0: none)."""
        return self.curriculum.levels

    @property
    def level(self) -> np.ndarray:
        """(N,) each environment's curriculum band."""
        return self.curriculum.level

    @property
    def n_cylinders(self) -> np.ndarray:
        """(N,) cylinders of each environment's current world."""
        return np.array([w.n_cylinders for w in self.worlds], dtype=np.int64)

    def _policy_obs(self, fresh: np.ndarray | None = None) -> np.ndarray:
        """The policy's observations after a step (``fresh`` None) or a reset of the ``fresh`` environments:
        true observations, the range history advanced (a reset one starts as if all had stood still),
        then the configured noise, latency and sensor rates."""
        obs = self.observe(fresh)
        if self._scans.shape[1] and fresh is None:
            self._scans = np.roll(self._scans, 1, axis=1)
            self._scans[:, 0] = obs[:, 4:4 + self.env_cfg.n_rays]
        if self.perturb is None:
            return obs
        return self.perturb.observe(obs, self._noise_rng, fresh)

    def ranges(self) -> np.ndarray:
        """Normalised horizontal ranges from each drone, (N, n_rays) in [0, 1]."""
        if self.env_cfg.ray_inflate > 0:
            return task.normalise_ranges(self._inflated_ranges(), self.env_cfg.ray_range)
        pnt = np.repeat(self.sim.pos[:, None, :], self._rays.shape[0], axis=1)
        dist, _ = self.sim.batch.ray(pnt, self._rays, geomgroup=self._ray_groups, flg_static=True)
        return task.normalise_ranges(dist, self.env_cfg.ray_range)

    def _inflated_ranges(self, ahead: float = 0.0, movers: bool = True) -> np.ndarray:
        """Distances (N, n_rays) m to the cylinders (static and, with ``movers``, moving) grown by ``ray_inflate``,
        every moving one shifted by its velocity times ``ahead`` s; -1: none."""
        from drone_nav.envs.rays import circle_ray_distances

        circles = self._circles(self.env_cfg.ray_inflate)  # a copy: static slots, then the movers'
        if not movers:
            circles = circles[:, :self._cyl.shape[1]]
        elif ahead and self._movers.shape[1]:
            circles[:, self._cyl.shape[1]:, :2] += ahead * self._movers[..., 2:4]
        return circle_ray_distances(self.sim.pos, self._rays_xy, np.ascontiguousarray(circles), self.env_cfg.ray_range)

    def static_scan(self) -> np.ndarray:
        """Distances (N, n_rays) m along the range rays (:func:`drone_nav.task.ray_directions`) to the static
        cylinders grown by ``ray_inflate``, the movers left out; inf where none lies within ``ray_range``. Needs the
        analytic rays (``ray_inflate`` > 0)."""
        if self.env_cfg.ray_inflate <= 0:
            raise ValueError("static_scan needs the analytic rays (EnvConfig.ray_inflate > 0), got ray_inflate = "
                             f"{self.env_cfg.ray_inflate}")
        dist = self._inflated_ranges(movers=False)
        return np.where(dist < 0, np.inf, dist)

    def predicted_ranges(self) -> np.ndarray:
        """(N, n_rays) in [0, 1], the ``ray_predict`` observation: the ranges with every moving cylinder shifted by
        its velocity times ``ray_predict`` s (the static ones where they are)."""
        return task.normalise_ranges(self._inflated_ranges(self.env_cfg.ray_predict), self.env_cfg.ray_range)

    def observe(self, fresh: np.ndarray | None = None) -> np.ndarray:
        """True observations (N, obs_dim) float32 (see :func:`drone_nav.task.observation`; with
        ``ray_history``, the range changes against the stored scans, which for the ``fresh`` (N,) bool
        environments are first set to the present scan; with ``ray_predict``, the predicted scan after them);
        what the policy gets from :meth:`reset` / :meth:`step` adds the configured noise, latency and sensor
        rates."""
        cfg = self.env_cfg
        ranges = self.ranges() if cfg.obs_mode == "ranger" else None
        obs = task.observation(cfg, self.sim.pos, self.sim.vel, self.goal, ranges)
        parts = [obs]
        if self._scans.shape[1]:
            if fresh is not None:
                self._scans[fresh] = ranges[fresh, None, :]  # type: ignore[index]
            # _scans[:, k - 1] is the scan of k steps ago (pushed after each step's observation).
            then = self._scans[:, cfg.history_stride - 1::cfg.history_stride]  # (N, ray_history, n_rays)
            parts.append((ranges[:, None, :] - then).reshape(len(obs), -1))  # type: ignore[index]
        if cfg.ray_predict:  # without mover slots the predicted scan is the present one
            parts.append(self.predicted_ranges() if self._movers.shape[1] else ranges)
        if cfg.obs_guide:
            parts.append(self.guide())
        if cfg.obs_movers:
            parts.append(self.tracked_movers())
        return obs if len(parts) == 1 else np.concatenate(parts, axis=1).astype(np.float32)

    def guide(self) -> np.ndarray:
        """(N, 2) the ``obs_guide`` observation: the unit direction in which each environment's geodesic field falls
        fastest from its drone, found among :data:`GUIDE_HEADINGS` headings :data:`GUIDE_RADIUS` m out (a soft
        minimum over them, temperature :data:`GUIDE_SOFTNESS` m, so that it turns smoothly; the 8-connected grid
        distance's own gradient only points in 16 directions); (0, 0) where the field is flat."""
        assert self._geo is not None
        n, k = self.nsim, len(_GUIDE_DIRS)
        xy = self.sim.pos[:, None, :2] + GUIDE_RADIUS * _GUIDE_DIRS[None]  # (N, K, 2)
        f = self._geo.lookup(np.repeat(np.arange(n), k), xy.reshape(-1, 2)).reshape(n, k)
        w = np.exp(-(f - f.min(axis=1, keepdims=True)) / GUIDE_SOFTNESS)
        g = w @ _GUIDE_DIRS
        norm = np.linalg.norm(g, axis=1, keepdims=True)
        flat = np.ptp(f, axis=1, keepdims=True) < 1e-9
        return np.where(flat | (norm < 1e-9), 0.0, g / np.maximum(norm, 1e-9)).astype(np.float32)

    def _mover_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each drone's view of each mover slot: centre offsets (N, S, 2) m, centre distances (N, S) m and
        footprint-to-surface gaps (N, S) m (unused slots included: mask them with ``_mover_r > 0``)."""
        rel = self._movers[..., :2] - self.sim.pos[:, None, :2]
        centre = np.hypot(rel[..., 0], rel[..., 1])
        return rel, centre, centre - self._mover_r - self._footprint

    def mover_gap(self) -> np.ndarray:
        """(N,) m, each drone's horizontal gap from its footprint edge to the nearest moving cylinder's surface
        (inf in a world without movers). Privileged (the expert's view, not an observation)."""
        if not self._movers.shape[1]:
            return np.full(self.nsim, np.inf)
        _, _, gap = self._mover_geometry()
        return np.where(self._mover_r > 0, gap, np.inf).min(axis=1)

    def tracked_movers(self) -> np.ndarray:
        """(N, 5 ``obs_movers``) float32, the ``obs_movers`` observation (see :class:`EnvConfig`): the moving
        cylinders whose centres are within ``ray_range``, nearest surface first, as (dx, dy) / ray_range,
        (vx, vy) / max_command_speed and gap / ray_range; empty slots (0, 0, 0, 0, 1)."""
        cfg = self.env_cfg
        k, rng = cfg.obs_movers, cfg.ray_range
        out = np.zeros((self.nsim, k, 5), dtype=np.float32)
        out[..., 4] = 1.0
        if self._movers.shape[1]:
            rel, centre, gap = self._mover_geometry()
            seen = (self._mover_r > 0) & (centre <= rng)
            gap = np.where(seen, gap, np.inf)
            order = np.argsort(gap, axis=1, kind="stable")[:, :k]  # (N, min(k, S))
            pick = np.take_along_axis(seen, order, axis=1)
            rows = np.arange(self.nsim)[:, None]
            vals = np.concatenate([rel[rows, order] / rng,
                                   np.clip(self._movers[rows, order, 2:4] / cfg.max_command_speed, -1.0, 1.0),
                                   np.clip(gap[rows, order] / rng, 0.0, 1.0)[..., None]], axis=-1)
            m = order.shape[1]
            out[:, :m] = np.where(pick[..., None], vals, out[:, :m])
        return out.reshape(self.nsim, 5 * k)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """Apply actions (N, 2) in [-1, 1] (clipped) for one control period.

        Returns observations (N, obs_dim), rewards (N,), weighted reward terms {name: (N,)} and the
        outcome codes (N,) (:data:`drone_nav.task.OUTCOMES`). Raises :class:`ActionError` on NaN/inf.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.nsim, 2):
            raise ActionError(f"actions must have shape ({self.nsim}, 2), got {a.shape}")
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.all(np.isfinite(a), axis=1)).ravel().tolist()
            raise ActionError(f"actions must be finite; environments {bad} got {a[bad].tolist()}")
        # = np.clip(a, -1, 1) for finite a, without np.clip's Python-level dispatch (N = 1 is call-bound).
        cmd = np.minimum(np.maximum(a, -1.0), 1.0)
        cmd *= self.env_cfg.max_command_speed
        self.sim.set_setpoints(cmd if self.perturb is None else self.perturb.command(cmd))
        if self._mocap is not None:  # the movers jump once per control period (kinematic, 50 Hz)
            self._move_movers(1.0 / self.drone_cfg.controller.velocity_hz)
        self.sim.step_control(1)
        if self.perturb is not None:
            self.perturb.advance()
        self.steps += 1
        pos = self.sim.pos
        geodesic = self.goal_distance(pos) if self.env_cfg.progress_distance == "geodesic" else None
        clear = self.clearance() if self.env_cfg.reward.proximity > 0 else None
        # task.outcome, |cmd|, goal_distance (straight), task.reward_terms, task.weighted_sum: one compiled call.
        code, dist, u, terms, reward = task.step_terms(
            self.env_cfg, cmd, pos, self.sim.vel, self.goal, self.goal_radius, self.bounds, self.sim.contact,
            self.steps, self.dist_prev, self.u_prev, dist=geodesic, clearance=clear)
        if code.any():
            self.curriculum.record(code)
        self.dist_prev = dist
        self.u_prev = u
        self.episode_return += reward
        return self._policy_obs(), reward, terms, code
