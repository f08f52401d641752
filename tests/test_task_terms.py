"""The task's pure functions (drone_nav.task): observation, ranges, zones, outcome priority, and the exact value
of each reward term and its weight. Only the terms named here are checked, so new terms can be added."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drone_nav import task
from drone_nav.config.base import ConfigError
from drone_nav.config.env import EnvConfig, RewardConfig

CFG = EnvConfig()


def test_observation_layout_and_dtype() -> None:
    pos = np.array([[1.0, 2.0, 1.0], [-3.0, 0.5, 2.0]])
    vel = np.array([[0.5, -0.25, 9.0], [1.0, 2.0, -9.0]])
    goal = np.array([[10.0, 10.0, 1.0], [0.0, 0.0, 1.0]])
    obs = task.observation(CFG, pos, vel, goal, None)
    assert obs.dtype == np.float32 and obs.shape == (2, 4)
    np.testing.assert_array_equal(obs, np.array([[9.0, 8.0, 0.5, -0.25], [3.0, -0.5, 1.0, 2.0]], np.float32))
    ranger = EnvConfig(obs_mode="ranger", n_rays=3)
    ranges = np.array([[0.1, 0.5, 1.0], [1.0, 1.0, 0.0]], np.float32)
    out = task.observation(ranger, pos, vel, goal, ranges)
    np.testing.assert_array_equal(out[:, 4:], ranges)
    np.testing.assert_array_equal(out[:, :4], obs)
    with pytest.raises(ValueError, match=r"^ranger observations need ranges$"):
        task.observation(ranger, pos, vel, goal, None)


def test_ray_directions_start_at_x_counter_clockwise() -> None:
    d = task.ray_directions(4)
    np.testing.assert_allclose(d, [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-15)
    d = task.ray_directions(36)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_allclose(math.atan2(d[1, 1], d[1, 0]), 2 * math.pi / 36)


def test_normalised_ranges_cap_misses_and_far_hits_at_one() -> None:
    r = task.normalise_ranges(np.array([[-1.0, 0.0, 2.5, 5.0, 7.0]]), 5.0)
    assert r.dtype == np.float32
    np.testing.assert_allclose(r, [[1.0, 0.0, 0.5, 1.0, 1.0]])


def test_zone_count_counts_each_containing_zone_inclusive() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [1.0001, 0.0]])
    zones = ((0.0, 0.0, 1.0), (2.0, 0.0, 1.0))
    np.testing.assert_array_equal(task.zone_count(pts, zones), [1, 2, 1, 1])
    np.testing.assert_array_equal(task.zone_count(pts, ()), [0, 0, 0, 0])


def _outcome(cfg: EnvConfig, pos: list[float], contact: bool = False, steps: int = 0,
             vel: list[float] | None = None) -> int:
    p = np.array([pos], dtype=float)
    bounds = np.array([[-2.0, -2.0, 14.0, 14.0]])
    return int(task.outcome(cfg, p, np.array([[10.0, 10.0, 1.0]]), np.array([0.5]), bounds, np.array([contact]),
                            np.array([steps]), None if vel is None else np.array([vel]))[0])


def test_outcome_codes_and_their_priority() -> None:
    c = CFG
    T = c.max_episode_steps
    assert _outcome(c, [5, 5, 1]) == task.RUNNING
    assert _outcome(c, [5, 5, 1], steps=T - 1) == task.RUNNING
    assert _outcome(c, [5, 5, 1], steps=T) == task.TIMEOUT
    assert _outcome(c, [10.5, 10, 1]) == task.ARRIVED  # on the goal circle: arrived (inclusive)
    assert _outcome(c, [10.51, 10, 1]) == task.RUNNING
    assert _outcome(c, [10, 10, 1], steps=T) == task.ARRIVED  # arrival beats timeout
    for p in ([-2.01, 5, 1], [14.01, 5, 1], [5, -2.01, 1], [5, 14.01, 1], [5, 5, c.max_altitude + 0.01]):
        assert _outcome(c, p) == task.OUT_OF_BOUNDS, p
    for p in ([-2.0, 5, 1], [14.0, 5, 1], [5, -2.0, 1], [5, 14.0, 1], [5, 5, c.max_altitude]):
        assert _outcome(c, p) == task.RUNNING, p  # the arena's edges are inside
    assert _outcome(c, [5, 5, 1], contact=True) == task.COLLISION
    assert _outcome(c, [5, 5, c.min_altitude - 0.01]) == task.COLLISION  # too low counts as hitting the floor
    assert _outcome(c, [5, 5, c.min_altitude]) == task.RUNNING
    assert _outcome(c, [15, 5, 1], contact=True) == task.COLLISION  # collision beats leaving
    assert _outcome(c, [10, 10, 1], contact=True) == task.COLLISION  # and arrival
    assert task.OUTCOMES[task.ARRIVED] == "arrived" and task.OUTCOMES[task.TIMEOUT] == "timeout"


def test_arrival_with_arrive_speed_means_stopping() -> None:
    c = EnvConfig(arrive_speed=0.5)
    assert _outcome(c, [10, 10, 1], vel=[0.3, 0.4, 5.0]) == task.ARRIVED  # |v_xy| = 0.5: inclusive
    assert _outcome(c, [10, 10, 1], vel=[0.4, 0.4, 0.0]) == task.RUNNING
    with pytest.raises(ValueError, match=r"^EnvConfig\.arrive_speed is set: outcome\(\) needs the velocities$"):
        _outcome(c, [10, 10, 1])
    assert _outcome(c, [5, 5, 1], vel=[0.0, 0.0, 0.0]) == task.RUNNING  # slow but far: not arrived


def _terms(cfg: EnvConfig, **kw: object) -> dict[str, np.ndarray]:
    args = {"dist_prev": np.array([5.0, 5.0]), "dist": np.array([4.5, 5.2]), "u": np.array([3.0, 12.0]),
            "u_prev": np.array([1.0, 13.0]), "pos_xy": np.array([[0.0, 0.0], [5.0, 5.0]]),
            "code": np.array([task.RUNNING, task.RUNNING])}
    args.update(kw)
    return task.reward_terms(cfg, **args)  # type: ignore[arg-type]


def test_reward_term_values() -> None:
    c = EnvConfig(speed_limit=10.0, keep_out=((0.0, 0.0, 1.0),), points_of_interest=((5.0, 5.0, 1.0), (5, 5.5, 1)))
    t = _terms(c)
    np.testing.assert_allclose(t["progress"], [0.5, -0.2])              # Dis_{t-1} - Dis_t
    np.testing.assert_allclose(t["energy"], [9.0 - 1.0, 169.0 - 144.0])  # |U_t^2 - U_{t-1}^2|, not |U_t - U_{t-1}|
    np.testing.assert_allclose(t["over_speed"], [0.0, 2.0])              # max(0, U_t - Max_speed)
    np.testing.assert_allclose(t["soft"], [-1.0, 2.0])                   # points of interest - keep-out zones
    np.testing.assert_allclose(t["proximity"], [0.0, 0.0])               # no clearance given
    np.testing.assert_allclose(t["symbol"], [0.0, 0.0])
    codes = np.array([task.ARRIVED, task.COLLISION])
    np.testing.assert_allclose(_terms(c, code=codes)["symbol"], [1.0, -1.0])
    codes = np.array([task.OUT_OF_BOUNDS, task.TIMEOUT])
    np.testing.assert_allclose(_terms(c, code=codes)["symbol"], [-1.0, 0.0])  # a timeout is neither
    safe = c.reward.safe_distance
    t = _terms(c, clearance=np.array([0.25 * safe, 2.0 * safe]))
    np.testing.assert_allclose(t["proximity"], [0.75, 0.0])
    np.testing.assert_allclose(_terms(c, clearance=np.array([-1.0, safe]))["proximity"], [1.0, 0.0])  # clipped


def test_over_speed_on_the_flight_limits_the_measured_speed_not_the_command() -> None:
    """over_speed_on = "flight": Eq. (16) on the drone's own horizontal speed; the energy term stays on the command."""
    c = EnvConfig(speed_limit=10.0, reward=RewardConfig(over_speed_on="flight"))
    flight = np.array([10.5, 9.0])  # commands 3 and 12 m/s (as in _terms): the first drone is faster than told
    t = _terms(c, flight_speed=flight)
    np.testing.assert_allclose(t["over_speed"], [0.5, 0.0])
    np.testing.assert_allclose(t["energy"], [9.0 - 1.0, 169.0 - 144.0])
    np.testing.assert_allclose(_terms(EnvConfig(speed_limit=10.0), flight_speed=flight)["over_speed"], [0.0, 2.0])
    with pytest.raises(ValueError, match="needs flight_speed"):
        _terms(c)
    with pytest.raises(ValueError, match=r"flight_speed must have the shape of dist \(2,\), got \(3,\)"):
        _terms(c, flight_speed=np.ones(3))
    with pytest.raises(ConfigError, match="over_speed_on"):
        RewardConfig(over_speed_on="measured")


def test_weighted_terms_sign_and_scale() -> None:
    w = RewardConfig(progress=1.5, energy=0.01, over_speed=0.3, collide=4.0, arrive=25.0, soft=0.2, proximity=0.7)
    c = EnvConfig(reward=w)
    raw = {**_terms(c),  # whatever other terms the task has, then the ones checked here
           "progress": np.array([0.5, -0.2]), "energy": np.array([8.0, 25.0]), "over_speed": np.array([0.0, 2.0]),
           "symbol": np.array([1.0, -1.0]), "soft": np.array([-1.0, 2.0]), "proximity": np.array([0.75, 0.0])}
    out = task.weighted(c, raw)
    np.testing.assert_allclose(out["progress"], [0.75, -0.3])
    np.testing.assert_allclose(out["energy"], [-0.08, -0.25])
    np.testing.assert_allclose(out["over_speed"], [0.0, -0.6])
    np.testing.assert_allclose(out["symbol"], [25.0, -4.0])  # arrival bonus, collision penalty
    np.testing.assert_allclose(out["soft"], [-0.2, 0.4])
    np.testing.assert_allclose(out["proximity"], [-0.525, 0.0])
    zero = task.weighted(c, {**raw, "symbol": np.array([0.0, 0.0])})
    np.testing.assert_allclose(zero["symbol"], [0.0, 0.0])
    for name in ("progress", "energy", "over_speed", "symbol", "soft", "proximity"):
        assert name in task.REWARD_TERMS


def test_outcome_is_per_environment_with_asymmetric_bounds() -> None:
    """Several environments at once, each with its own goal and bounds (xmin, ymin, xmax, ymax all different)."""
    c = EnvConfig(arrive_speed=1.0)
    pos = np.array([[0.5, 0.5, 1.0], [9.0, 3.0, 1.0], [-1.5, 3.0, 1.0], [3.0, 6.5, 1.0], [10.5, 3.0, 1.0],
                    [3.0, -0.5, 1.0]])
    n = len(pos)
    goal = np.tile([0.5, 0.5, 1.0], (n, 1))
    goal[1] = [9.0, 3.2, 1.0]
    bounds = np.tile([-1.0, 0.0, 10.0, 6.0], (n, 1))
    vel = np.zeros((n, 3))
    vel[1] = [0.5, 0.5, 0.0]
    vel[0] = [2.0, 0.0, 0.0]  # on its goal but too fast to count
    got = task.outcome(c, pos, goal, np.full(n, 0.3), bounds, np.zeros(n, bool), np.zeros(n, np.int64), vel)
    assert got.tolist() == [task.RUNNING, task.ARRIVED, task.OUT_OF_BOUNDS, task.OUT_OF_BOUNDS, task.OUT_OF_BOUNDS,
                            task.OUT_OF_BOUNDS]
    inside = np.array([[-0.9, 3.0, 1.0], [9.9, 3.0, 1.0], [3.0, 0.1, 1.0], [3.0, 5.9, 1.0]])
    got = task.outcome(EnvConfig(), inside, np.tile([5.0, 3.0, 1.0], (4, 1)), np.full(4, 0.3), bounds[:4],
                       np.zeros(4, bool), np.zeros(4, np.int64))
    assert got.tolist() == [task.RUNNING] * 4


@pytest.mark.parametrize("cfg", [
    EnvConfig(),
    EnvConfig(arrive_speed=0.8, speed_limit=1.5, keep_out=((1.0, 1.0, 2.0),), points_of_interest=((3.0, 2.0, 1.5),)),
    EnvConfig(reward=RewardConfig(progress=2.0, energy=0.3, over_speed=0.5, collide=7.0, arrive=11.0, soft=0.4,
                                  proximity=0.9), max_episode_steps=5, min_altitude=0.5, max_altitude=2.0),
    EnvConfig(speed_limit=1.2, reward=RewardConfig(over_speed=0.7, over_speed_on="flight")),
])
@pytest.mark.parametrize("given", ["none", "dist", "clearance"])
def test_fused_step_terms_equal_the_separate_functions(cfg: EnvConfig, given: str) -> None:
    """The environments' one compiled call (task.step_terms) gives what outcome, |cmd|, the straight distance,
    reward_terms and weighted_sum give one by one, for every outcome and optional input."""
    rng = np.random.default_rng(len(given))
    n = 400
    pos = np.column_stack([rng.uniform(-3, 8, (n, 2)), rng.uniform(0.0, 2.5, n)])
    vel = rng.normal(0, 1, (n, 3))
    goal = np.tile([4.0, 3.0, 1.0], (n, 1)) + rng.normal(0, 0.5, (n, 3))
    radius = rng.uniform(0.5, 2.0, n)
    bounds = np.tile([-2.0, -2.0, 7.0, 7.0], (n, 1))
    contact = rng.random(n) < 0.1
    steps = rng.integers(cfg.max_episode_steps - 3, cfg.max_episode_steps + 2, n)
    cmd = rng.uniform(-3, 3, (n, 2))
    dist_prev, u_prev = rng.uniform(0, 8, n), rng.uniform(0, 4, n)
    dist = rng.uniform(0, 8, n) if given == "dist" else None
    clear = rng.uniform(-0.2, 1.5, n) if given == "clearance" else None
    code, d, u, terms, reward = task.step_terms(cfg, cmd, pos, vel, goal, radius, bounds, contact, steps, dist_prev,
                                                u_prev, dist=dist, clearance=clear)
    want_code = task.outcome(cfg, pos, goal, radius, bounds, contact, steps, vel)
    np.testing.assert_array_equal(code, want_code)
    assert set(np.unique(code)) == set(range(len(task.OUTCOMES)))  # every outcome occurs
    want_d = np.linalg.norm(goal[:, :2] - pos[:, :2], axis=1) if dist is None else dist
    np.testing.assert_array_equal(d, want_d)
    np.testing.assert_array_equal(u, np.linalg.norm(cmd, axis=1))
    raw = task.reward_terms(cfg, dist_prev, want_d, np.linalg.norm(cmd, axis=1), u_prev, pos[:, :2], want_code, clear,
                            flight_speed=np.linalg.norm(vel[:, :2], axis=1))
    if cfg.reward.over_speed_on == "flight":  # the flight's speed passes the limit in some environments
        assert raw["over_speed"].any()
    want_terms, want_reward = task.weighted_sum(cfg, raw)
    for k in task.REWARD_TERMS:
        np.testing.assert_array_equal(terms[k], want_terms[k], err_msg=k)
    np.testing.assert_allclose(reward, sum(want_terms.values()), rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(reward, want_reward)
