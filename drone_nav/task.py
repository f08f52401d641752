"""The paper's task as pure functions over batches: observation, reward terms (Eq. 15-16), termination.

Everything is vectorised over N environments and knows nothing of MuJoCo. Termination and the reward
terms are numba-compiled loops (one pass over the N environments instead of ~40 numpy calls: at N = 1
the numpy calls cost more than the physics, see docs/performance.md); the functions below validate and
convert their inputs and call them.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from drone_nav.config.env import EnvConfig

REWARD_TERMS = ("progress", "energy", "over_speed", "symbol", "soft", "proximity")
"""Names of the reward terms, in Eq. (15) order (each is logged as reward/<name>)."""

OUTCOMES = ("running", "arrived", "collision", "out_of_bounds", "timeout")
"""Episode outcome codes (index = code)."""
RUNNING, ARRIVED, COLLISION, OUT_OF_BOUNDS, TIMEOUT = range(5)
_N_TERMS = len(REWARD_TERMS)


def observation(cfg: EnvConfig, pos: np.ndarray, vel: np.ndarray, goal: np.ndarray,
                ranges: np.ndarray | None) -> np.ndarray:
    """Observation (N, obs_dim) float32.

    Order: goal - pos in x, y (m); velocity x, y (m/s, world frame); in ranger mode then ``n_rays``
    ranges / ray_range in [0, 1] (1 = nothing within range), ray k at angle 2 pi k / n_rays from +x.
    """
    parts = [goal[:, :2] - pos[:, :2], vel[:, :2]]
    if cfg.obs_mode == "ranger":
        if ranges is None:
            raise ValueError("ranger observations need ranges")
        parts.append(ranges)
    return np.concatenate(parts, axis=1).astype(np.float32)


def mirror_permutation(cfg: EnvConfig) -> np.ndarray:
    """(obs_dim,) int: the observation of the world mirrored in the line x = y (the start-goal diagonal of the paper's
    geometry, (0, 0) to (10, 10)) is ``obs[..., perm]``, and the mirrored action is ``action[..., ::-1]``.

    Covers the whole layout :meth:`drone_nav.envs.core.NavCore.observe` builds: goal - pos and velocity (x and y
    swap), the ``n_rays`` ranges, each ``ray_history`` block of range changes and the ``ray_predict`` scan (ray k,
    at angle 2 pi k / n_rays, becomes ray n_rays / 4 - k), the guide (x and y swap) and each tracked mover (dx, dy,
    vx, vy, gap: the pairs swap).

    Raises:
        ValueError: a ranger layout whose ``n_rays`` is not a multiple of 4 (the mirrored rays would fall between
            rays).
    """
    swap = [1, 0, 3, 2]
    if cfg.obs_mode != "ranger":
        return np.asarray(swap)
    n = cfg.n_rays
    if n % 4:
        raise ValueError(f"the x = y mirror maps rays onto rays only when n_rays is a multiple of 4, got {n}")
    rays = (n // 4 - np.arange(n)) % n
    perm = swap + [4 + b * n + int(k) for b in range(cfg.ray_blocks) for k in rays]
    off = 4 + n * cfg.ray_blocks
    if cfg.obs_guide:
        perm += [off + 1, off]
        off += 2
    for m in range(cfg.obs_movers):
        perm += [off + 5 * m + i for i in (1, 0, 3, 2, 4)]
    return np.asarray(perm)


def ray_directions(n_rays: int) -> np.ndarray:
    """Unit horizontal ray directions, (n_rays, 3), from +x counter-clockwise."""
    a = 2.0 * np.pi * np.arange(n_rays) / n_rays
    return np.stack([np.cos(a), np.sin(a), np.zeros(n_rays)], axis=1)


def normalise_ranges(dist: np.ndarray, ray_range: float) -> np.ndarray:
    """Ray distances (m, -1 for a miss) to [0, 1] with misses and far hits at 1."""
    d = np.where(dist < 0.0, ray_range, np.minimum(dist, ray_range))
    return (d / ray_range).astype(np.float32)


def zone_count(pos_xy: np.ndarray, zones: tuple[tuple[float, float, float], ...]) -> np.ndarray:
    """Number of zones (x, y, r) containing each point, (N,) float."""
    p = np.asarray(pos_xy, dtype=np.float64)
    out = np.zeros(len(p))
    _add_zone_counts(p, _zones(tuple(zones)), 1.0, out)
    return out


@functools.lru_cache(maxsize=64)
def _zones(zones: tuple[tuple[float, float, float], ...]) -> np.ndarray:
    """Zones as a (K, 3) float array (cached: configs are frozen)."""
    return np.array(zones, dtype=np.float64).reshape(-1, 3)


@numba.njit(cache=True)
def _add_zone_counts(pos_xy, zones, sign, out):  # pragma: no cover (compiled)
    """out[i] += sign for every zone (K, 3: x, y, r; m) containing point pos_xy[i] (N, >=2; m), inclusive."""
    for i in range(pos_xy.shape[0]):
        for k in range(zones.shape[0]):
            if math.hypot(pos_xy[i, 0] - zones[k, 0], pos_xy[i, 1] - zones[k, 1]) <= zones[k, 2]:
                out[i] += sign


@numba.njit(cache=True)
def _outcome(pos, goal, goal_radius, bounds, contact, steps, vel, max_steps, check_speed, arrive_speed,
             min_alt, max_alt):  # pragma: no cover (compiled)
    """The loop of :func:`outcome`: codes (N,) int64 (``check_speed`` False: ``vel`` unused)."""
    out = np.empty(pos.shape[0], dtype=np.int64)
    for i in range(pos.shape[0]):
        c = TIMEOUT if steps[i] >= max_steps else RUNNING
        dx = goal[i, 0] - pos[i, 0]
        dy = goal[i, 1] - pos[i, 1]
        arrived = math.sqrt(dx * dx + dy * dy) <= goal_radius[i]
        if check_speed:  # arrival means stopping at the goal, not flying through it
            arrived = arrived and math.sqrt(vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]) <= arrive_speed
        if arrived:
            c = ARRIVED
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        if x < bounds[i, 0] or x > bounds[i, 2] or y < bounds[i, 1] or y > bounds[i, 3] or z > max_alt:
            c = OUT_OF_BOUNDS
        if contact[i] or z < min_alt:
            c = COLLISION
        out[i] = c
    return out


def outcome(cfg: EnvConfig, pos: np.ndarray, goal: np.ndarray, goal_radius: np.ndarray, bounds: np.ndarray,
            contact: np.ndarray, steps: np.ndarray, vel: np.ndarray | None = None) -> np.ndarray:
    """Outcome code per env (N,) int: collision beats leaving the arena beats arrival beats timeout.

    ``pos``/``goal`` (N, 3) m, ``goal_radius`` (N,) m, ``bounds`` (N, 4) m, ``contact`` (N,) bool latched
    contact, ``steps`` (N,) control steps taken in the episode, ``vel`` (N, 3) m/s (needed with
    ``cfg.arrive_speed``). Arrival: horizontal distance to the goal <= goal_radius (and, with
    ``arrive_speed``, horizontal speed <= it); out of bounds: x or y outside [bounds] (edges inside) or
    z > max_altitude; collision: contact or z < min_altitude; timeout: steps >= max_episode_steps.
    """
    p = _params(cfg)
    if p.check_speed and vel is None:
        raise ValueError("EnvConfig.arrive_speed is set: outcome() needs the velocities")
    pos = np.asarray(pos, dtype=np.float64)
    return _outcome(pos, np.asarray(goal, dtype=np.float64), np.asarray(goal_radius, dtype=np.float64),
                    np.asarray(bounds, dtype=np.float64), np.asarray(contact, dtype=np.bool_),
                    np.asarray(steps, dtype=np.int64), pos if vel is None else np.asarray(vel, dtype=np.float64),
                    p.max_steps, p.check_speed, p.arrive_speed, p.min_alt, p.max_alt)


@numba.njit(cache=True)
def _raw_terms(dist_prev, dist, u, u_prev, speed, pos_xy, code, clearance, has_clearance, speed_limit, safe_distance,
               interest, keep_out):  # pragma: no cover (compiled)
    """The loop of :func:`reward_terms`: (6, N), rows in :data:`REWARD_TERMS` order (``speed`` the one Eq. 16
    limits)."""
    n = dist.shape[0]
    out = np.zeros((_N_TERMS, n))
    for i in range(n):
        out[0, i] = dist_prev[i] - dist[i]
        out[1, i] = abs(u[i] * u[i] - u_prev[i] * u_prev[i])
        over = speed[i] - speed_limit
        out[2, i] = over if (over > 0.0 or over != over) else 0.0  # max(0, .), NaN kept as numpy does
        c = code[i]
        out[3, i] = 1.0 if c == ARRIVED else (-1.0 if c in (COLLISION, OUT_OF_BOUNDS) else 0.0)
        if has_clearance:
            p = 1.0 - clearance[i] / safe_distance
            out[5, i] = 0.0 if p < 0.0 else (1.0 if p > 1.0 else p)
    soft = out[4]
    _add_zone_counts(pos_xy, interest, 1.0, soft)
    _add_zone_counts(pos_xy, keep_out, -1.0, soft)
    return out


def reward_terms(cfg: EnvConfig, dist_prev: np.ndarray, dist: np.ndarray, u: np.ndarray, u_prev: np.ndarray,
                 pos_xy: np.ndarray, code: np.ndarray, clearance: np.ndarray | None = None,
                 flight_speed: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The raw (unweighted, signed as in the paper) terms of Eq. (15), each (N,).

    ``dist`` distance to the goal (m), ``u`` commanded horizontal speed |U_t| (m/s), ``flight_speed`` (N,) the
    drone's measured horizontal speed (m/s; needed with ``cfg.reward.over_speed_on = "flight"``).
    progress = Dis_{t-1} - Dis_t; energy = |U_t^2 - U_{t-1}^2|; over_speed = max(0, U_t - Max_speed), U_t the
    command's or the flight's speed as ``over_speed_on`` says;
    symbol = +1 arrival, -1 collision or out of bounds, else 0; soft = #points of interest - #keep-out zones;
    proximity = max(0, 1 - clearance / safe_distance), ``clearance`` (N,) m from the footprint's edge to the
    nearest obstacle (0 where not given).
    """
    p = _params(cfg)
    dist = np.asarray(dist, dtype=np.float64)
    has = clearance is not None
    u = np.asarray(u, dtype=np.float64)
    if p.flight_speed and flight_speed is None:
        raise ValueError('RewardConfig.over_speed_on is "flight": reward_terms() needs flight_speed')
    speed = np.asarray(flight_speed, dtype=np.float64) if p.flight_speed else u
    if speed.shape != dist.shape:  # the compiled loop does not check bounds
        name = "flight_speed" if p.flight_speed else "u"
        raise ValueError(f"{name} must have the shape of dist {dist.shape}, got {speed.shape}")
    rows = _raw_terms(np.asarray(dist_prev, dtype=np.float64), dist, u,
                      np.asarray(u_prev, dtype=np.float64), speed, np.asarray(pos_xy, dtype=np.float64),
                      np.asarray(code, dtype=np.int64), np.asarray(clearance, dtype=np.float64) if has else dist,
                      has, p.speed_limit, p.safe_distance, p.interest, p.keep_out)
    return dict(zip(REWARD_TERMS, rows, strict=True))


@numba.njit(cache=True)
def _weighted(progress, energy, over_speed, symbol, soft, proximity, w):  # pragma: no cover (compiled)
    """The loop of :func:`weighted_sum`: (7, N), the weighted terms then their sum; ``w`` as _Params.weights."""
    n = progress.shape[0]
    out = np.empty((_N_TERMS + 1, n))  # the terms, then their sum
    for i in range(n):
        out[0, i] = w[0] * progress[i]
        out[1, i] = -w[1] * energy[i]
        out[2, i] = -w[2] * over_speed[i]
        out[3, i] = w[3] * symbol[i] if symbol[i] > 0 else w[4] * symbol[i]
        out[4, i] = w[5] * soft[i]
        out[5, i] = -w[6] * proximity[i]
        out[6, i] = out[0, i] + out[1, i] + out[2, i] + out[3, i] + out[4, i] + out[5, i]
    return out


class _Params:
    """The numbers of an EnvConfig the compiled loops read, as scalars and arrays."""

    def __init__(self, cfg: EnvConfig) -> None:
        w = cfg.reward
        self.cfg = cfg
        self.max_steps = cfg.max_episode_steps
        self.check_speed = cfg.arrive_speed is not None
        self.arrive_speed = cfg.arrive_speed if self.check_speed else 0.0
        self.min_alt, self.max_alt = cfg.min_altitude, cfg.max_altitude
        self.speed_limit, self.safe_distance = cfg.speed_limit, w.safe_distance
        self.flight_speed = w.over_speed_on == "flight"  # Eq. (16) on the measured speed, not the command's
        self.interest, self.keep_out = _zones(cfg.points_of_interest), _zones(cfg.keep_out)
        self.weights = np.array([w.progress, w.energy, w.over_speed, w.arrive, w.collide, w.soft, w.proximity])
        # For _step, one array (each scalar argument of a compiled call costs about as much as a numpy call).
        self.packed = np.concatenate([[self.max_steps, self.check_speed, self.arrive_speed, self.min_alt,
                                       self.max_alt, self.speed_limit, self.safe_distance, self.flight_speed],
                                      self.weights])


_PARAMS: dict[int, _Params] = {}


def _params(cfg: EnvConfig) -> _Params:
    """:class:`_Params` of ``cfg``, cached by identity (hashing a config costs more than a step's task)."""
    hit = _PARAMS.get(id(cfg))
    if hit is None or hit.cfg is not cfg:
        if len(_PARAMS) >= 64:
            _PARAMS.pop(next(iter(_PARAMS)))
        hit = _PARAMS[id(cfg)] = _Params(cfg)
    return hit


def weighted(cfg: EnvConfig, terms: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each term times its weight, with penalties negative (the summands of the reward):
    progress * w.progress, -energy * w.energy, -over_speed * w.over_speed, symbol * (w.arrive if > 0 else
    w.collide), soft * w.soft, -proximity * w.proximity."""
    return weighted_sum(cfg, terms)[0]


def weighted_sum(cfg: EnvConfig, terms: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:func:`weighted` and the reward, their sum (N,) (summed in :data:`REWARD_TERMS` order)."""
    rows = _weighted(*(np.asarray(terms[k], dtype=np.float64) for k in REWARD_TERMS), _params(cfg).weights)
    return dict(zip(REWARD_TERMS, rows[:-1], strict=True)), rows[-1]


_NONE = np.zeros(0)
"""Stands for an absent optional array in a compiled call."""


@numba.njit(cache=True)
def _norm_xy(a):  # pragma: no cover (compiled)
    """The horizontal norm of each row of ``a`` (N, >= 2): (N,)."""
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = math.sqrt(a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1])
    return out


@numba.njit(cache=True)
def _step(cmd, pos, vel, goal, goal_radius, bounds, contact, steps, dist_prev, dist, u_prev, clearance, packed,
          interest, keep_out):  # pragma: no cover (compiled)
    """The loop of :func:`step_terms` (``dist``/``clearance`` of size 0: not given; ``packed`` as _Params)."""
    n = pos.shape[0]
    u = _norm_xy(cmd)
    if dist.shape[0] == 0:  # not given: straight-line distance to the goal
        dist = np.empty(n)
        for i in range(n):
            dx = goal[i, 0] - pos[i, 0]
            dy = goal[i, 1] - pos[i, 1]
            dist[i] = math.sqrt(dx * dx + dy * dy)
    code = _outcome(pos, goal, goal_radius, bounds, contact, steps, vel, packed[0], packed[1] != 0.0, packed[2],
                    packed[3], packed[4])
    speed = _norm_xy(vel) if packed[7] != 0.0 else u  # Eq. (16) on the drone's measured horizontal speed, or |U_t|
    raw = _raw_terms(dist_prev, dist, u, u_prev, speed, pos, code, clearance, clearance.shape[0] != 0, packed[5],
                     packed[6], interest, keep_out)
    return code, dist, u, _weighted(raw[0], raw[1], raw[2], raw[3], raw[4], raw[5], packed[8:])


def step_terms(cfg: EnvConfig, cmd: np.ndarray, pos: np.ndarray, vel: np.ndarray, goal: np.ndarray,
               goal_radius: np.ndarray, bounds: np.ndarray, contact: np.ndarray, steps: np.ndarray,
               dist_prev: np.ndarray, u_prev: np.ndarray, dist: np.ndarray | None = None,
               clearance: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """One control step's task in one compiled call: :func:`outcome`, the commanded speed |U_t| = |cmd|, the
    distance to the goal (straight unless ``dist`` (N,) m is given), :func:`reward_terms` and
    :func:`weighted_sum`.

    ``cmd`` (N, 2) m/s the commanded horizontal velocity; the other arguments as there (float64, int64 and
    bool arrays, ``pos``/``vel`` (N, 3)). Returns the outcome codes (N,), Dis_t (N,) m, |U_t| (N,) m/s, the
    weighted terms {name: (N,)} and the reward (N,).
    """
    p = _params(cfg)
    code, d, u, rows = _step(cmd, pos, vel, goal, goal_radius, bounds, contact, steps, dist_prev,
                             _NONE if dist is None else dist, u_prev, _NONE if clearance is None else clearance,
                             p.packed, p.interest, p.keep_out)
    return code, d, u, dict(zip(REWARD_TERMS, rows[:-1], strict=True)), rows[-1]
