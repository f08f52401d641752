"""The task environments: checkers, scripted flights, reward signs, per-env worlds, gym == TorchRL."""

from __future__ import annotations

import dataclasses
import itertools
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

from drone_nav import task
from drone_nav.config.env import EnvConfig, RewardConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs import ActionError, DroneNavEnv, GeneratedWorlds, NavCore
from drone_nav.envs.torchrl_env import DroneNavBatchEnv
from drone_nav.world import World, default_world
from drone_nav.world.layout import MeshObstacle

BOUNDS = (-2.0, -2.0, 14.0, 14.0)


def make_world(cylinders: list[tuple[float, float, float, float]], goal: tuple[float, float, float] = (10.0, 0.0, 1.0),
               name: str = "test") -> World:
    return World(name=name, bounds=np.array(BOUNDS), start=np.array([0.0, 0.0, 1.0]), goal=np.array(goal),
                 goal_radius=0.5, cylinders=np.array(cylinders, dtype=float).reshape(-1, 4))


def test_gymnasium_checker_passes() -> None:
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(DroneNavEnv(), skip_render_check=True)
        check_env(DroneNavEnv(GeneratedWorlds(WorldConfig()), env_cfg=EnvConfig(obs_mode="ranger")),
                  skip_render_check=True)
        check_env(DroneNavEnv(GeneratedWorlds(WorldConfig(moving=3)),
                              env_cfg=EnvConfig(obs_mode="ranger", obs_movers=2, ray_history=1)),
                  skip_render_check=True)


def test_registered_ids_make() -> None:
    env = gym.make("drone_nav.envs:DroneNav-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,)
    env = gym.make("drone_nav.envs:DroneNavRanger-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4 + EnvConfig().n_rays,)
    assert all(f"DroneNav-{s}-v0" in gym.registry for s in ("random", "lattice", "two_clusters"))


def test_torchrl_check_env_specs() -> None:
    from torchrl.envs.utils import check_env_specs

    check_env_specs(DroneNavBatchEnv(num_envs=3))
    check_env_specs(DroneNavBatchEnv(GeneratedWorlds(WorldConfig(style="cluster")), num_envs=2,
                                     env_cfg=EnvConfig(obs_mode="ranger")))


def test_flight_into_cylinder_terminates_with_collision() -> None:
    env = DroneNavEnv(make_world([(5.0, 0.0, 0.4, 3.0)]), env_cfg=EnvConfig(start_noise=0.0))
    env.reset(seed=0)
    for _ in range(400):
        obs, reward, terminated, truncated, info = env.step(np.array([0.3, 0.0], np.float32))
        if terminated or truncated:
            break
    assert terminated and info["outcome"] == "collision"
    # The frame (0.235 m) or a rotor disk touched the cylinder surface at x = 4.6.
    assert 4.6 - 0.4 < env.core.sim.pos[0, 0] < 4.6
    assert info["reward/symbol"] == -RewardConfig().collide


def test_flight_to_goal_in_empty_world_arrives() -> None:
    env = DroneNavEnv(make_world([]), env_cfg=EnvConfig(start_noise=0.0))
    env.reset(seed=0)
    total = 0.0
    for step in range(400):  # noqa: B007 - the step count is asserted below
        obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0], np.float32))
        total += reward
        if terminated or truncated:
            break
    assert terminated and info["outcome"] == "arrived" and info["is_success"]
    assert info["reward/symbol"] == RewardConfig().arrive
    # 9.5 m at up to 5 m/s (plus the 0.7 s velocity step): about 2.3 s.
    assert 100 < step < 140
    assert total > 9.0  # ~9.5 m of progress + the bonus - small energy cost


def test_timeout_truncates() -> None:
    env = DroneNavEnv(make_world([]), env_cfg=EnvConfig(max_episode_steps=20))
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert truncated and not terminated and info["outcome"] == "timeout"


def test_leaving_the_arena_terminates() -> None:
    env = DroneNavEnv(make_world([]), env_cfg=EnvConfig(start_noise=0.0))
    env.reset(seed=0)
    for _ in range(400):
        _, _, terminated, _, info = env.step(np.array([-0.5, 0.0], np.float32))
        if terminated:
            break
    assert info["outcome"] == "out_of_bounds" and env.core.sim.pos[0, 0] < BOUNDS[0]


def test_reward_term_signs() -> None:
    cfg = EnvConfig(speed_limit=4.0, max_command_speed=10.0)
    core = NavCore(make_world([]), 1, env_cfg=cfg, seed=0)
    core.reset()
    _, _, terms, _ = core.step(np.array([[0.8, 0.0]]))  # 8 m/s command toward the goal, over the limit
    for _ in range(10):
        _, _, terms, _ = core.step(np.array([[0.8, 0.0]]))
    assert terms["progress"][0] > 0.0
    assert terms["over_speed"][0] == pytest.approx(-cfg.reward.over_speed * 4.0)
    assert terms["energy"][0] == 0.0  # constant command: no change of U^2
    _, _, terms, _ = core.step(np.array([[-0.8, 0.0]]))  # reverse: still flying forward, progress > 0
    assert terms["energy"][0] == 0.0  # |U| unchanged
    _, _, terms, _ = core.step(np.array([[-0.2, 0.0]]))
    assert terms["energy"][0] < 0.0
    for _ in range(50):
        _, _, terms, _ = core.step(np.array([[-0.2, 0.0]]))
    assert terms["progress"][0] < 0.0  # flying away from the goal
    soft = EnvConfig(keep_out=((0.0, 0.0, 2.0),), points_of_interest=((0.0, 0.0, 1.0), (0.0, 0.0, 1.5)))
    raw = task.reward_terms(soft, np.ones(1), np.ones(1), np.zeros(1), np.zeros(1), np.zeros((1, 2)),
                            np.zeros(1, dtype=np.int64))
    assert raw["soft"][0] == 1.0  # two points of interest - one keep-out zone


def test_nan_action_raises() -> None:
    env = DroneNavEnv()
    env.reset(seed=0)
    with pytest.raises(ActionError, match="finite"):
        env.step(np.array([np.nan, 0.0], np.float32))
    with pytest.raises(ActionError, match="shape"):
        env.core.step(np.zeros((1, 3)))


def test_out_of_range_actions_are_clipped() -> None:
    a, b = DroneNavEnv(), DroneNavEnv()
    a.reset(seed=1)
    b.reset(seed=1)
    for _ in range(30):
        oa, *_ = a.step(np.array([5.0, -3.0], np.float32))
        ob, *_ = b.step(np.array([1.0, -1.0], np.float32))
    np.testing.assert_array_equal(oa, ob)


def _ray_circle(p: np.ndarray, d: np.ndarray, c: np.ndarray, r: float) -> float:
    f = p - c
    b = f @ d
    disc = b * b - (f @ f - r * r)
    if disc < 0:
        return np.inf
    t = -b - np.sqrt(disc)
    return t if t >= 0 else np.inf


def test_ranger_rays_match_geometry_per_env_world() -> None:
    cfg = EnvConfig(obs_mode="ranger", n_rays=8, ray_range=6.0, start_noise=0.0)
    core = NavCore(GeneratedWorlds(WorldConfig(style="random", count=30)), 3, env_cfg=cfg, seed=5)
    obs = core.reset()
    assert len({w.name + str(w.cylinders.tobytes()) for w in core.worlds}) == 3  # three different worlds
    dirs = task.ray_directions(cfg.n_rays)[:, :2]
    for i, w in enumerate(core.worlds):
        p = core.sim.pos[i, :2]
        expect = []
        for d in dirs:
            t = min([_ray_circle(p, d, c[:2], c[2]) for c in w.cylinders] + [np.inf])
            expect.append(min(t, cfg.ray_range) / cfg.ray_range)
        np.testing.assert_allclose(obs[i, 4:], expect, atol=1e-5)


def test_analytic_rays_agree_with_mujoco_rays_and_inflate() -> None:
    moving = WorldConfig(style="random", count=30, moving=3, moving_speed=1.5)
    mj = NavCore(GeneratedWorlds(moving), 4, env_cfg=EnvConfig(obs_mode="ranger", n_rays=36, ray_range=6.0), seed=2)
    an = NavCore(GeneratedWorlds(moving), 4,
                 env_cfg=EnvConfig(obs_mode="ranger", n_rays=36, ray_range=6.0, ray_inflate=1e-9), seed=2)
    a, b = mj.reset(), an.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):  # the movers move; both see them at the same places
        np.testing.assert_allclose(a, b, atol=1e-5)
        act = rng.uniform(-0.5, 0.5, (4, 2))
        a, b = mj.step(act)[0], an.step(act)[0]
    assert (a[:, 4:] < 1).mean() > 0.1  # some rays do hit
    # Inflated by the footprint: each reading is the centre's travel to contact along the ray.
    m = 0.3555
    cfg = EnvConfig(obs_mode="ranger", n_rays=12, ray_range=6.0, start_noise=0.0, ray_inflate=m)
    core = NavCore(GeneratedWorlds(WorldConfig(style="random", count=30)), 2, env_cfg=cfg, seed=5)
    obs = core.reset()
    dirs = task.ray_directions(cfg.n_rays)[:, :2]
    for i, w in enumerate(core.worlds):
        p = core.sim.pos[i, :2]
        expect = [min(min([_ray_circle(p, d, c[:2], c[2] + m) for c in w.cylinders] + [np.inf]), 6.0) / 6.0
                  for d in dirs]
        np.testing.assert_allclose(obs[i, 4:], expect, atol=1e-5)
    inside = NavCore(make_world([(0.5, 0.0, 0.25, 3.0)]), 1, env_cfg=dataclasses.replace(cfg, start_noise=0.0))
    inside.reset()
    assert inside.ranges().max() == 0.0  # within 0.25 + 0.3555 of the post: every ray reads contact
    meshy = World(name="m", bounds=(-2.0, -2.0, 14.0, 14.0), start=(0.0, 0.0, 1.0), goal=(10.0, 10.0, 1.0),
                  goal_radius=0.5,
                  meshes=(MeshObstacle(name="tet", vertices=np.array([[4, 4, 0], [5, 4, 0], [4, 5, 0], [4, 4, 2.0]]),
                                       faces=np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3], [0, 2, 3]])),))
    with pytest.raises(ValueError, match="mesh obstacles"):
        NavCore(meshy, 1, env_cfg=cfg)


class _Switch:
    """A source whose first world (compiled into the model) differs from the episodes' world."""

    dynamic = True
    max_cylinders = 1

    def __init__(self, first: World, then: World) -> None:
        self.worlds = [first, then]
        self.calls = 0

    def sample(self, rng: np.random.Generator) -> World:
        w = self.worlds[min(self.calls, 1)]
        self.calls += 1
        return w


def test_moved_cylinder_collides_after_reset() -> None:
    """Per-environment geometry written at reset is live for collisions (mj_setConst is run)."""
    far = make_world([(0.0, 12.0, 0.3, 3.0)], name="far")
    ahead = make_world([(4.0, 0.0, 0.3, 3.0)], name="ahead")
    core = NavCore(_Switch(far, ahead), 1, env_cfg=EnvConfig(start_noise=0.0), seed=0)
    core.reset()
    assert core.worlds[0].name == "ahead"
    for _ in range(300):
        _, _, _, code = core.step(np.array([[0.3, 0.0]]))
        if code[0] != task.RUNNING:
            break
    assert code[0] == task.COLLISION and core.sim.pos[0, 0] < 3.7


def test_partial_reset_leaves_other_envs_alone() -> None:
    core = NavCore(default_world(), 3, seed=2)
    core.reset()
    for _ in range(20):
        core.step(np.tile([0.3, 0.3], (3, 1)))
    before = core.sim.qpos.copy(), core.sim.userdata.copy()
    core.reset(np.array([1]))
    after = core.sim.qpos, core.sim.userdata
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(b[[0, 2]], a[[0, 2]])
    assert core.steps.tolist() == [20, 0, 20]
    assert np.linalg.norm(core.sim.pos[1, :2]) < 0.2


def test_gym_and_torchrl_envs_agree() -> None:
    """Same seed, same actions: the same trajectory from the gymnasium env and env 0 of a batch."""
    cfg = EnvConfig(obs_mode="ranger")
    src = GeneratedWorlds(WorldConfig(style="two_clusters"))
    genv = DroneNavEnv(src, env_cfg=cfg)
    tenv = DroneNavBatchEnv(src, num_envs=2, env_cfg=cfg, seed=11)
    g_obs, _ = genv.reset(seed=11)
    td = tenv.reset()
    np.testing.assert_array_equal(g_obs, td["observation"][0].numpy())
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        g_obs, g_r, g_term, g_trunc, _ = genv.step(a[0])
        td["action"] = torch.as_tensor(a)
        td = tenv.step(td)
        nxt = td["next"]
        np.testing.assert_array_equal(g_obs, nxt["observation"][0].numpy())
        assert g_r == pytest.approx(float(nxt["reward"][0, 0]), rel=1e-6, abs=1e-6)
        assert bool(nxt["terminated"][0, 0]) == g_term
        if g_term or g_trunc:
            break
        td = nxt


@pytest.mark.render
def test_rgb_array_render(offscreen_gl: None) -> None:
    env = DroneNavEnv(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 1.0
    env.close()


def test_mixed_worlds_vary_style_density_and_endpoints() -> None:
    from drone_nav.config.world import WORLD_STYLES
    from drone_nav.envs import MixedWorlds

    src = MixedWorlds(WorldConfig(), WORLD_STYLES, 8, 40, random_endpoints=True)
    core = NavCore(src, 24, env_cfg=EnvConfig(obs_mode="ranger", start_noise=0.0), seed=4)
    obs = core.reset()
    worlds = core.worlds
    assert len({w.name for w in worlds}) >= 4
    assert len({w.n_cylinders for w in worlds}) >= 8 and all(w.n_cylinders <= core.wm.n_slots for w in worlds)
    dist = np.array([np.linalg.norm(w.goal[:2] - w.start[:2]) for w in worlds])
    assert np.all((dist >= 8.0 - 1e-9) & (dist <= 14.0 + 1e-9)) and len({tuple(w.start) for w in worlds}) == 24
    np.testing.assert_allclose(obs[:, :2], np.array([w.goal[:2] - w.start[:2] for w in worlds]), atol=1e-5)
    again = NavCore(src, 24, env_cfg=EnvConfig(obs_mode="ranger", start_noise=0.0), seed=4)
    again.reset()
    assert [w == v for w, v in zip(worlds, again.worlds, strict=True)] == [True] * 24  # seeded


def test_mixed_worlds_draw_movers_per_episode() -> None:
    from drone_nav.envs import MixedWorlds

    src = MixedWorlds(WorldConfig(moving=5, moving_speed=2.0), ("random", "cluster"), 10, 20, moving_random=True)
    rng = np.random.default_rng(0)
    worlds = [src.sample(rng) for _ in range(40)]
    counts = [len(w.movers) for w in worlds]
    speeds = [float(np.linalg.norm(w.movers[0, 4:6])) for w in worlds if len(w.movers)]
    assert set(counts) <= set(range(6)) and 0 in counts and 5 in counts and src.max_movers == 5
    assert min(speeds) < 0.5 and max(speeds) > 1.5 and max(speeds) <= 2.0 + 1e-9
    core = NavCore(src, 8, env_cfg=EnvConfig(obs_mode="ranger"), seed=1)  # fewer movers than slots flies
    core.reset()
    for _ in range(5):
        core.step(np.zeros((8, 2)))


def test_curriculum_bands_partition_the_count_range() -> None:
    from drone_nav.envs import MixedWorlds

    for lo, hi, levels in ((8, 40, 4), (0, 3, 4), (5, 5, 1), (10, 20, 3)):
        src = MixedWorlds(WorldConfig(), ("random",), lo, hi, levels=levels)
        bands = [src.count_range(k) for k in range(levels)]
        assert bands[0][0] == lo and bands[-1][1] == hi
        assert all(a[1] + 1 == b[0] for a, b in itertools.pairwise(bands))  # contiguous, disjoint
        assert all(b[0] <= b[1] for b in bands)
    src = MixedWorlds(WorldConfig(), ("random",), 8, 40, levels=4)
    assert src.count_range(None) == (8, 40) and src.count_range(0) == (8, 15) and src.count_range(3) == (32, 40)
    rng = np.random.default_rng(0)
    assert all(32 <= src.sample(rng, 3).n_cylinders <= 40 for _ in range(5))
    with pytest.raises(ValueError, match="level 4"):
        src.count_range(4)
    with pytest.raises(ValueError, match="levels"):
        MixedWorlds(WorldConfig(), ("random",), 8, 10, levels=4)  # 3 counts cannot make 4 bands


def test_curriculum_levels_follow_each_environments_results() -> None:
    """Arrivals climb the density bands, crashes come back down; every world is drawn from its band."""
    from drone_nav.envs import MixedWorlds
    from drone_nav.expert import ExpertPilot

    src = MixedWorlds(WorldConfig(), ("random",), 8, 40, levels=4)
    n = 6
    core = NavCore(src, n, env_cfg=EnvConfig(obs_mode="ranger"), seed=2)
    obs = core.reset()
    assert np.all(core.level == 0) and np.all(core.n_cylinders <= 15)
    expert = ExpertPilot()
    expert.reset(core, np.arange(n))

    def fly_episodes(pilot: object, episodes: int) -> list[int]:
        nonlocal obs
        done = np.zeros(n, dtype=np.int64)
        codes = []
        while done.min() < episodes:
            obs, _, _, code = core.step(pilot(core, obs))  # type: ignore[operator]
            ended = np.flatnonzero(code != task.RUNNING)
            if ended.size:
                codes.extend(code[ended].tolist())
                done[ended] += 1
                obs = core.reset(ended)
                expert.reset(core, ended)
                for i in ended:  # the new world comes from the environment's band
                    lo, hi = src.count_range(int(core.level[i]))
                    assert lo <= core.worlds[i].n_cylinders <= hi
        return codes

    codes = fly_episodes(expert, 3)
    assert np.mean(np.array(codes) == task.ARRIVED) > 0.8
    assert core.level.min() >= 1 and core.level.max() >= 2  # three arrivals: up to band 2 or 3 (or sent back)
    away = lambda core, obs: np.full((n, 2), -1.0)  # noqa: E731 -- full speed out of the arena
    codes = fly_episodes(away, 4)
    assert set(codes) <= {task.COLLISION, task.OUT_OF_BOUNDS} and np.all(core.level == 0)


def test_proximity_term_rises_towards_contact() -> None:
    cfg = EnvConfig(reward=RewardConfig(proximity=0.2, safe_distance=0.5))
    z = np.zeros(3)
    raw = task.reward_terms(cfg, z, z, z, z, np.zeros((3, 2)), np.zeros(3, dtype=np.int64),
                            clearance=np.array([0.0, 0.25, 1.0]))
    np.testing.assert_allclose(raw["proximity"], [1.0, 0.5, 0.0])
    np.testing.assert_allclose(task.weighted(cfg, raw)["proximity"], [-0.2, -0.1, 0.0])
    core = NavCore(make_world([(3.0, 0.0, 0.5, 3.0)]), 1, env_cfg=cfg)
    core.reset()
    assert core.clearance()[0] == pytest.approx(3.0 - 0.5 - 0.3555, abs=0.15)  # start noise +-0.1 m


def test_arrive_speed_means_stopping_at_the_goal() -> None:
    goal = np.array([[10.0, 10.0, 1.0]] * 3)
    pos = np.array([[10.1, 10.0, 1.0], [10.1, 10.0, 1.0], [7.0, 10.0, 1.0]])
    vel = np.array([[0.5, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    args = (goal, np.full(3, 0.5), np.tile([-2.0, -2.0, 14.0, 14.0], (3, 1)), np.zeros(3, bool), np.zeros(3, int))
    assert task.outcome(EnvConfig(), pos, *args).tolist() == [task.ARRIVED, task.ARRIVED, task.RUNNING]
    assert task.outcome(EnvConfig(arrive_speed=1.0), pos, *args, vel=vel).tolist() == [
        task.ARRIVED, task.RUNNING, task.RUNNING]  # the fast one flies through
    with pytest.raises(ValueError, match="needs the velocities"):
        task.outcome(EnvConfig(arrive_speed=1.0), pos, *args)
    from drone_nav.config import ConfigError

    with pytest.raises(ConfigError, match="arrive_speed"):
        EnvConfig(arrive_speed=0.0)
