"""The paper's task as pure functions over batches: observation, reward terms (Eq. 15-16), termination.

Everything is vectorised over N environments (numpy) and knows nothing of MuJoCo.
"""

from __future__ import annotations

import numpy as np

from drone_nav.config.env import EnvConfig

REWARD_TERMS = ("progress", "energy", "over_speed", "symbol", "soft", "proximity")
"""Names of the reward terms, in Eq. (15) order (each is logged as reward/<name>)."""

OUTCOMES = ("running", "arrived", "collision", "out_of_bounds", "timeout")
"""Episode outcome codes (index = code)."""
RUNNING, ARRIVED, COLLISION, OUT_OF_BOUNDS, TIMEOUT = range(5)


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
    out = np.zeros(len(pos_xy))
    for x, y, r in zones:
        out += np.hypot(pos_xy[:, 0] - x, pos_xy[:, 1] - y) <= r
    return out


def outcome(cfg: EnvConfig, pos: np.ndarray, goal: np.ndarray, goal_radius: np.ndarray, bounds: np.ndarray,
            contact: np.ndarray, steps: np.ndarray, vel: np.ndarray | None = None) -> np.ndarray:
    """Outcome code per env (N,) int: collision beats leaving the arena beats arrival beats timeout.

    ``pos``/``goal`` (N, 3) m, ``goal_radius`` (N,) m, ``bounds`` (N, 4) m, ``contact`` (N,) bool latched
    contact, ``steps`` (N,) control steps taken in the episode, ``vel`` (N, 3) m/s (needed with
    ``cfg.arrive_speed``).
    """
    out = np.full(len(pos), RUNNING, dtype=np.int64)
    out[steps >= cfg.max_episode_steps] = TIMEOUT
    arrived = np.linalg.norm(goal[:, :2] - pos[:, :2], axis=1) <= goal_radius
    if cfg.arrive_speed is not None:  # arrival means stopping at the goal, not flying through it
        if vel is None:
            raise ValueError("EnvConfig.arrive_speed is set: outcome() needs the velocities")
        arrived &= np.linalg.norm(vel[:, :2], axis=1) <= cfg.arrive_speed
    out[arrived] = ARRIVED
    oob = ((pos[:, 0] < bounds[:, 0]) | (pos[:, 0] > bounds[:, 2]) | (pos[:, 1] < bounds[:, 1])
           | (pos[:, 1] > bounds[:, 3]) | (pos[:, 2] > cfg.max_altitude))
    out[oob] = OUT_OF_BOUNDS
    out[contact | (pos[:, 2] < cfg.min_altitude)] = COLLISION
    return out


def reward_terms(cfg: EnvConfig, dist_prev: np.ndarray, dist: np.ndarray, u: np.ndarray, u_prev: np.ndarray,
                 pos_xy: np.ndarray, code: np.ndarray, clearance: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The raw (unweighted, signed as in the paper) terms of Eq. (15), each (N,).

    ``dist`` distance to the goal (m), ``u`` commanded horizontal speed |U_t| (m/s).
    progress = Dis_{t-1} - Dis_t; energy = |U_t^2 - U_{t-1}^2|; over_speed = max(0, U_t - Max_speed);
    symbol = +1 arrival, -1 collision or out of bounds, else 0; soft = #points of interest - #keep-out zones;
    proximity = max(0, 1 - clearance / safe_distance), ``clearance`` (N,) m from the footprint's edge to the
    nearest obstacle (0 where not given).
    """
    symbol = np.where(code == ARRIVED, 1.0, np.where((code == COLLISION) | (code == OUT_OF_BOUNDS), -1.0, 0.0))
    return {
        "progress": dist_prev - dist,
        "energy": np.abs(u * u - u_prev * u_prev),
        "over_speed": np.maximum(0.0, u - cfg.speed_limit),
        "symbol": symbol,
        "soft": zone_count(pos_xy, cfg.points_of_interest) - zone_count(pos_xy, cfg.keep_out),
        "proximity": (np.zeros(len(dist)) if clearance is None
                      else np.clip(1.0 - clearance / cfg.reward.safe_distance, 0.0, 1.0)),
    }


def weighted(cfg: EnvConfig, terms: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each term times its weight, with penalties negative (the summands of the reward)."""
    w = cfg.reward
    sym = terms["symbol"]
    return {
        "progress": w.progress * terms["progress"],
        "energy": -w.energy * terms["energy"],
        "over_speed": -w.over_speed * terms["over_speed"],
        "symbol": np.where(sym > 0, w.arrive * sym, w.collide * sym),
        "soft": w.soft * terms["soft"],
        "proximity": -w.proximity * terms["proximity"],
    }
