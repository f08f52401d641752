"""The privileged cost-to-go expert and DAgger (the generalist's teacher), with real MuJoCo flights."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import tiny_preset

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig
from drone_nav.config.expert import ExpertConfig, ImitationConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import MixedWorlds, NavCore
from drone_nav.expert import ExpertPilot
from drone_nav.flights import fly
from drone_nav.rl.checkpoint import load_checkpoint
from drone_nav.rl.policy import PolicyPilot
from drone_nav.world import World, generate
from drone_nav.world.solvable import cost_to_go, occupancy_grid


def _open_world(bounds: tuple[float, float, float, float] = (-2.0, -2.0, 14.0, 14.0)) -> World:
    return World(name="open", bounds=np.array(bounds), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5)


def test_cost_to_go_is_the_grid_distance_to_the_goal() -> None:
    w = _open_world()
    field, grid = cost_to_go(w, 0.36, 0.1)
    assert field.shape == grid.blocked.shape
    assert np.all(np.isinf(field[grid.blocked])) and np.all(np.isfinite(field[~grid.blocked]))
    gy, gx = grid.cell_of(w.goal[:2])
    assert field[gy, gx] == 0.0
    # Open space: the octile distance (8-connected moves), e.g. from the start: 100 diagonal cells.
    sy, sx = grid.cell_of(w.start[:2])
    dx, dy = abs(sx - gx), abs(sy - gy)
    assert field[sy, sx] == pytest.approx(0.1 * (max(dx, dy) + (math.sqrt(2) - 1) * min(dx, dy)), rel=1e-9)


def test_cost_to_go_goes_around_a_wall_of_cylinders() -> None:
    # A wall of posts across x = 5 with one gap near y = 12: the field from the start must be a detour.
    ys = [y for y in np.arange(-1.5, 14.0, 0.5) if not 11.0 < y < 13.5]
    cyl = np.array([[5.0, y, 0.3, 2.0] for y in ys])
    w = _open_world().replace(cylinders=cyl)
    field, grid = cost_to_go(w, 0.36, 0.1)
    sy, sx = grid.cell_of(w.start[:2])
    straight = np.hypot(10.0, 10.0)
    via_gap = np.hypot(5.0, 12.2) + np.hypot(5.0, 2.2)
    assert field[sy, sx] > straight + 1.0
    assert field[sy, sx] == pytest.approx(via_gap, rel=0.08)  # octile grid: <= 8 % over Euclidean


@pytest.mark.parametrize("style", ["random", "lattice", "corridor"])
def test_expert_flies_dense_worlds_without_a_collision(style: str) -> None:
    world = generate(WorldConfig(style=style, count=34), np.random.default_rng(11))
    core = NavCore(world, 8, seed=0)
    f = fly(core, ExpertPilot())
    assert np.all(f.outcome == task.ARRIVED), f"outcomes {f.outcome.tolist()}"
    # Faster than the paper's 3 m/s baseline at its peak, even among 34 posts (its turn law slows it there).
    assert np.linalg.norm(f.vel[..., :2], axis=-1).max() > 4.0


def test_expert_stops_at_the_goal_when_arrival_needs_low_speed() -> None:
    world = generate(WorldConfig(style="random", count=20), np.random.default_rng(3))
    core = NavCore(world, 4, env_cfg=EnvConfig(arrive_speed=0.5), seed=0)
    f = fly(core, ExpertPilot())
    assert np.all(f.outcome == task.ARRIVED)


def test_soft_margin_field_costs_more_near_obstacles_only() -> None:
    world = generate(WorldConfig(style="corridor", count=15), np.random.default_rng(0))
    plain, grid = cost_to_go(world, 0.36, 0.1)
    soft, _ = cost_to_go(world, 0.36, 0.1, soft_margin=0.6, soft_weight=3.0)
    np.testing.assert_array_equal(np.isfinite(plain), np.isfinite(soft))  # the same free space
    ok = np.isfinite(plain)
    assert np.all(soft[ok] >= plain[ok] - 1e-9) and soft[ok].max() > plain[ok].max()
    empty, _ = cost_to_go(_open_world(), 0.36, 0.1, soft_margin=0.6, soft_weight=3.0)
    flat, _ = cost_to_go(_open_world(), 0.36, 0.1)
    cy, cx = grid.cell_of(np.array([5.0, 5.0]))  # far from the walls the weights are 1
    assert empty[cy, cx] == pytest.approx(flat[cy, cx])


def test_soft_margin_expert_threads_a_narrow_gap_that_the_hard_margin_grazes() -> None:
    """corridor-15-900001 (held-out): its way leads through a gap the 0.25 m hard margin closes; the
    hard-margin expert then follows the footprint-only field along one post and touches it."""
    from drone_nav.world import load_world

    world = load_world(Path(__file__).parents[1] / "eval" / "suites" / "heldout" / "corridor-15-900001.json")
    trace = {"law": "trace", "speed": 8.0}
    hard = fly(NavCore(world, 10, seed=0), ExpertPilot(ExpertConfig(a_lat=6.0, soft_margin=0.0, **trace)))
    soft = fly(NavCore(world, 10, seed=0), ExpertPilot(ExpertConfig(a_lat=6.0, soft_margin=0.6, **trace)))
    assert np.sum(hard.outcome == task.COLLISION) >= 2
    assert np.all(soft.outcome == task.ARRIVED)


@pytest.mark.parametrize("name", ["hm-staggered-rows", "hm-rotated-grid"])
def test_guard_keeps_the_trace_law_clear_of_the_posts_its_momentum_meets(name: str) -> None:
    """Two hand-made layouts with 0.23-0.26 m a side: the trace law turns round a post later than its velocity
    loop can follow and meets it in most episodes; with the look-ahead guard (it slows where its own flight,
    predicted through that loop, would come too close) every episode arrives."""
    from drone_nav.world import load_world

    world = load_world(Path(__file__).parents[1] / "eval" / "suites" / "handmade" / f"{name}.json")
    trace = {"law": "trace", "speed": 8.0}
    bare = fly(NavCore(world, 10, seed=0), ExpertPilot(ExpertConfig(**trace)))
    guarded = fly(NavCore(world, 10, seed=0), ExpertPilot(ExpertConfig(guard_horizon=1.2, **trace)))
    assert np.sum(bare.outcome == task.COLLISION) >= 5
    assert np.all(guarded.outcome == task.ARRIVED)


def test_guard_leaves_the_trace_law_alone_where_there_is_room() -> None:
    """In a sparse world the guard never has to slow the law: the flights are the same, step for step."""
    world = generate(WorldConfig(style="random", count=8), np.random.default_rng(2))
    trace = {"law": "trace", "speed": 8.0}
    bare = fly(NavCore(world, 4, seed=0), ExpertPilot(ExpertConfig(**trace)))
    guarded = fly(NavCore(world, 4, seed=0), ExpertPilot(ExpertConfig(guard_horizon=1.2, **trace)))
    assert np.all(bare.outcome == task.ARRIVED)
    np.testing.assert_array_equal(guarded.cmd, bare.cmd)


def test_expert_dodges_a_mover_coming_head_on() -> None:
    """A post moving down the start-goal diagonal at 2 m/s: blind to movers, the expert flies into it;
    seeing them, it steps aside and arrives."""
    open_world = _open_world()
    mover = np.array([[7.0, 7.0, 0.4, 3.0, -np.sqrt(2.0), -np.sqrt(2.0)]])
    world = open_world.replace(movers=mover)
    env_cfg = EnvConfig(start_noise=0.0)
    blind = fly(NavCore(world, 1, env_cfg=env_cfg, seed=0), ExpertPilot(ExpertConfig(mover_window=0.0)))
    assert blind.outcome.tolist() == [task.COLLISION]
    aware = fly(NavCore(world, 1, env_cfg=env_cfg, seed=0), ExpertPilot())
    assert aware.outcome.tolist() == [task.ARRIVED]
    gap = np.linalg.norm(aware.pos[0, :, :2] - aware.mocap[0, :, 0, :2], axis=1) - 0.4 - 0.3555
    assert gap.min() > 0.0


@pytest.mark.parametrize(("law", "lead_field"), [("trace", "predict"), ("track", "lead_time")])
def test_expert_leads_by_each_environments_command_delay(law: str, lead_field: str) -> None:
    """Under action latency the expert looks as much further ahead as each environment's command is delayed
    (trace law: it traces from there; track law: it takes the path's tangent and speed from there)."""
    from drone_nav.config.env import RandomizationConfig

    world = generate(WorldConfig(style="random", count=25), np.random.default_rng(4))
    env_cfg = EnvConfig(randomization=RandomizationConfig(action_latency=(0.0, 0.06)))
    core = NavCore(world, 16, env_cfg=env_cfg, seed=3)
    obs = core.reset()
    for _ in range(30):  # get moving
        obs, *_ = core.step(np.full((16, 2), 0.3))
    delay = core.perturb.k_act * core.perturb.dt
    assert len(set(delay.tolist())) > 1
    leading = ExpertPilot(ExpertConfig(law=law))
    leading.reset(core, np.arange(16))
    got = leading(core, obs)
    for d in sorted(set(delay.tolist())):  # the same as a blind expert told to look that much further ahead
        cfg = ExpertConfig(law=law, lead_latency=False, **{lead_field: getattr(leading.cfg, lead_field) + d})
        fixed = ExpertPilot(cfg)
        fixed.reset(core, np.arange(16))
        rows = delay == d
        np.testing.assert_allclose(got[rows], fixed(core, obs)[rows], atol=1e-9)
    blind = ExpertPilot(ExpertConfig(law=law, lead_latency=False))
    blind.reset(core, np.arange(16))
    assert not np.allclose(got[delay > 0], blind(core, obs)[delay > 0])


def test_expert_fields_follow_each_environments_own_world() -> None:
    """Different worlds (and arena sizes) per environment: each drone's field is its own world's."""
    small = _open_world((-2.0, -2.0, 12.0, 12.0))
    big = generate(WorldConfig(style="cluster", count=25), np.random.default_rng(5))
    core = NavCore([small, big], 4, seed=0)
    core.reset()
    pilot = ExpertPilot()
    pilot.reset(core, np.arange(4))
    cfg = pilot.cfg
    for i, w in enumerate(core.worlds):
        own, _ = cost_to_go(w, cfg.drone_radius, cfg.resolution, cfg.soft_margin, cfg.soft_weight)
        got = pilot.fields[i, 0, :own.shape[0], :own.shape[1]]
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(own))
        assert np.all(np.isinf(pilot.fields[i, 0, own.shape[0]:]))
        assert np.all(np.isinf(pilot.fields[i, 0, :, own.shape[1]:]))
    # A new world for one environment only re-builds that one.
    before = pilot.fields[1].copy()
    pilot.reset(core, np.array([0]))
    np.testing.assert_array_equal(pilot.fields[1], before)


def test_expert_refuses_to_fly_before_reset() -> None:
    core = NavCore(_open_world(), 1, seed=0)
    obs = core.reset()
    with pytest.raises(RuntimeError, match="reset"):
        ExpertPilot()(core, obs)


@pytest.mark.parametrize(("cls", "field", "value"), [(ExpertConfig, "speed", -1.0), (ExpertConfig, "n_dirs", 0),
                                                     (ExpertConfig, "min_speed", 11.0),
                                                     (ExpertConfig, "law", "fast"), (ExpertConfig, "decel", 0.0),
                                                     (ExpertConfig, "path_points", 0),
                                                     (ExpertConfig, "guard_horizon", -0.5),
                                                     (ExpertConfig, "guard_scales", ()),
                                                     (ExpertConfig, "guard_scales", (1.0, 1.5)),
                                                     (ImitationConfig, "beta_decay", 1.5),
                                                     (ImitationConfig, "critic_warmup", -1),
                                                     (ImitationConfig, "final_fit_steps", -1),
                                                     (ImitationConfig, "mirror", "yes")])
def test_configs_reject_bad_values(cls: type, field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        cls(**{field: value})


def test_occupancy_of_the_expert_matches_the_planner() -> None:
    """The expert's field and the planner's grid are blocked exactly where the definition says: cell centres
    closer than the inflation radius to a cylinder surface or an arena wall (computed here by brute force)."""
    world = generate(WorldConfig(style="gaps", count=25), np.random.default_rng(2))
    radius, res = 0.6, 0.1
    field, grid = cost_to_go(world, radius, res)
    b = world.bounds
    iy, ix = np.meshgrid(np.arange(grid.blocked.shape[0]), np.arange(grid.blocked.shape[1]), indexing="ij")
    xy = grid.centres(iy.ravel(), ix.ravel())
    c = world.cylinders
    surface = np.hypot(xy[:, None, 0] - c[None, :, 0], xy[:, None, 1] - c[None, :, 1]) - c[None, :, 2]
    wall = np.minimum.reduce([xy[:, 0] - b[0], b[2] - xy[:, 0], xy[:, 1] - b[1], b[3] - xy[:, 1]])
    expected = ((surface.min(axis=1) < radius) | (wall < radius)).reshape(grid.blocked.shape)
    assert grid.blocked.shape == (round((b[3] - b[1]) / res), round((b[2] - b[0]) / res))
    assert 0.1 < expected.mean() < 0.9  # a real mix of free and blocked cells
    np.testing.assert_array_equal(grid.blocked, expected)
    np.testing.assert_array_equal(occupancy_grid(world, radius, res).blocked, expected)
    assert np.all(np.isinf(field[expected])) and np.isfinite(field[~expected]).mean() > 0.9


# ------------------------------------------------------------------------------------------------- DAgger
def test_dagger_teaches_a_policy_that_flies_unseen_worlds() -> None:
    """A few DAgger rounds on mixed worlds: the student (ranger observation only) reaches goals of worlds it
    never trained on, where the same network untrained does not."""
    from torchrl.data import Bounded

    from drone_nav.rl.imitation import dagger
    from drone_nav.rl.models import make_actor
    from drone_nav.rl.ppo import RunningStats

    env_cfg = EnvConfig(obs_mode="ranger", n_rays=16, max_episode_steps=300)
    ppo_cfg = PPOConfig(num_envs=16, frames_per_batch=1600, minibatch_size=800, total_frames=1600, seed=3)
    source = MixedWorlds(WorldConfig(), ("random", "cluster"), 6, 12)
    torch.manual_seed(0)
    actor = make_actor(ppo_cfg, env_cfg.obs_dim, Bounded(low=-1.0, high=1.0, shape=(2,), dtype=torch.float32))
    stats = RunningStats(env_cfg.obs_dim)
    held_out = NavCore(MixedWorlds(WorldConfig(), ("random", "cluster"), 10, 10), 32, env_cfg=env_cfg, seed=99)

    def success(pilot: PolicyPilot) -> float:
        held_out.seed(99)
        return float(np.mean(fly(held_out, pilot).outcome == task.ARRIVED))

    loc, scale = stats.loc_scale()
    untrained = success(PolicyPilot(actor, loc, scale, env_cfg, ppo_cfg))
    icfg = ImitationConfig(iterations=10, steps_per_iteration=200, beta_decay=0.6, fit_steps=150, minibatch_size=1024,
                           eval_every=0)
    # the teacher this test was measured with (the trace law; the track law's students are not measured here)
    log = dagger(source, env_cfg, ppo_cfg, icfg, ExpertConfig(speed=5.0, law="trace"), actor, stats, progress=False)
    assert len(log.rounds) == 10 and log.rounds[-1]["frames"] == 10 * 200 * 16
    assert log.rounds[-1]["loss"] < 0.02  # mean squared action error: RMS < 1.4 m/s per axis
    loc, scale = stats.loc_scale()
    taught = success(PolicyPilot(actor, loc, scale, env_cfg, ppo_cfg))
    assert untrained == 0.0
    assert taught >= 0.3, f"student success {taught}"  # measured: 0.5 on 16 episodes after these 32k frames


def test_dagger_final_fit_settles_the_student_on_all_labels() -> None:
    """``final_fit_steps``: after the last round the student is fitted on the whole aggregate with an annealed
    rate; its error on those labels ends below what the rounds' constant rate leaves (without it: no final fit)."""
    from torchrl.data import Bounded

    from drone_nav.rl.imitation import dagger
    from drone_nav.rl.models import make_actor
    from drone_nav.rl.ppo import RunningStats

    env_cfg = EnvConfig(obs_mode="ranger", n_rays=16, max_episode_steps=300)
    ppo_cfg = PPOConfig(num_envs=8, frames_per_batch=800, minibatch_size=400, total_frames=800, seed=5)
    source = MixedWorlds(WorldConfig(), ("random", "cluster"), 6, 12)
    logs = {}
    for steps in (0, 300):
        torch.manual_seed(0)
        actor = make_actor(ppo_cfg, env_cfg.obs_dim, Bounded(low=-1.0, high=1.0, shape=(2,), dtype=torch.float32))
        icfg = ImitationConfig(iterations=3, steps_per_iteration=100, fit_steps=60, minibatch_size=512, lr=3e-3,
                               eval_every=0, final_fit_steps=steps)
        logs[steps] = dagger(source, env_cfg, ppo_cfg, icfg, ExpertConfig(speed=5.0, law="trace"), actor,
                             RunningStats(env_cfg.obs_dim), progress=False).rounds[-1]
    assert math.isnan(logs[0]["final_loss"]) and logs[0]["fit_s"] < logs[300]["fit_s"]
    assert logs[300]["loss"] == logs[0]["loss"]  # the same rounds before the final fit
    assert logs[300]["final_loss"] < 0.85 * logs[0]["loss"], logs  # measured: 0.74x


def test_train_with_an_imitation_preset(tmp_path: Path) -> None:
    """[imitation] in a preset: DAgger first (dagger.csv, checkpoints/dagger.pt), then PPO whose critic-only
    warm-up leaves the imitated actor and its observation standardisation untouched."""
    from drone_nav.train import main

    preset = tmp_path / "dagger.toml"
    preset.write_text(tiny_preset(total_frames=320).replace("[env]\n", "[env]\nobs_mode = \"ranger\"\nn_rays = 8\n")
                      + "[imitation]\niterations = 2\nsteps_per_iteration = 20\neval_every = 1\ncritic_warmup = 2\n"
                        "[imitation.expert]\nspeed = 4.0\n")
    run = tmp_path / "run"
    summary = main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress"])
    assert summary["iterations"] == 2
    with open(run / "dagger.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["round"]) for r in rows] == [0, 1] and rows[-1]["eval_success"] != ""
    with open(run / "dagger.csv", newline="") as f:
        header = next(csv.reader(f))
    assert len(header) == len(set(header)), header
    imitated = load_checkpoint(run / "checkpoints" / "dagger.pt")
    final = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert imitated["iteration"] == 0 and final["iteration"] == 2
    for k, v in imitated["actor"].items():
        if "log_std" not in k:
            torch.testing.assert_close(final["actor"][k], v, rtol=0, atol=0, msg=f"actor {k} moved during warm-up")
    for k, v in imitated["obs_stats"].items():
        torch.testing.assert_close(final["obs_stats"][k], v, rtol=0, atol=0)
    assert any(not torch.equal(final["critic"][k], v) for k, v in imitated["critic"].items())
    assert len(imitated["history"]["dagger"]) == 2


def test_imitation_preset_errors_are_clear(tmp_path: Path) -> None:
    from drone_nav.train import main

    bad = tmp_path / "bad.toml"
    bad.write_text(tiny_preset() + "[imitation]\nrounds = 3\n")
    with pytest.raises(ConfigError, match="rounds"):
        main(["--preset-file", str(bad), "--run-dir", str(tmp_path / "r1"), "--no-progress"])
    paper = tmp_path / "paper_obs.toml"
    paper.write_text(tiny_preset() + "[imitation]\niterations = 1\n")
    with pytest.raises(ConfigError, match="ranger"):
        main(["--preset-file", str(paper), "--run-dir", str(tmp_path / "r2"), "--no-progress"])
    small = tmp_path / "small.toml"
    small.write_text(tiny_preset().replace("[env]\n", "[env]\nobs_mode = \"ranger\"\n")
                     + "[imitation]\nsteps_per_iteration = 20\nmax_samples = 50\n")
    with pytest.raises(ConfigError, match="max_samples"):
        main(["--preset-file", str(small), "--run-dir", str(tmp_path / "r3"), "--no-progress"])
    assert not any((tmp_path / r).exists() for r in ("r1", "r2", "r3"))


def test_dagger_only_run_and_zero_budget_rules(tmp_path: Path) -> None:
    """total_frames = 0: DAgger alone gives the run's checkpoints; without [imitation] it is refused."""
    from drone_nav.rl.policy import PolicyPilot
    from drone_nav.train import main

    ranger = tiny_preset().replace("[env]\n", "[env]\nobs_mode = \"ranger\"\nn_rays = 8\n").replace(
        "total_frames = 320", "total_frames = 0")
    preset = tmp_path / "only.toml"
    preset.write_text(ranger + "[imitation]\niterations = 1\nsteps_per_iteration = 20\ncritic_warmup = 3\n")
    run = tmp_path / "run"
    summary = main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress"])
    assert summary["iterations"] == 0 and summary["dagger"]["frames"] == 20 * 4
    assert 0.0 <= summary["best_success"] <= 1.0
    pilot = PolicyPilot.from_checkpoint(run / "checkpoints" / "best.pt")  # eval/export take it as any other
    assert pilot.act(np.zeros((2, pilot.env_cfg.obs_dim), dtype=np.float32)).shape == (2, 2)
    # Fine-tuning the DAgger student: its standardisation stays, and the critic is warmed up first.
    tune = tmp_path / "tune.toml"
    tune.write_text(ranger.replace("total_frames = 0", "total_frames = 320"))
    main(["--preset-file", str(tune), "--init-from", str(run / "checkpoints" / "best.pt"),
          "--run-dir", str(tmp_path / "tuned"), "--no-progress"])
    src, tuned = load_checkpoint(run / "checkpoints" / "best.pt"), load_checkpoint(tmp_path / "tuned" / "checkpoints"
                                                                                    / "latest.pt")
    for k, v in src["obs_stats"].items():
        torch.testing.assert_close(tuned["obs_stats"][k], v, rtol=0, atol=0)
    for k, v in src["actor"].items():
        torch.testing.assert_close(tuned["actor"][k], v, rtol=0, atol=0)  # 2 iterations < 3 of warm-up
    assert tuned["config"]["critic_warmup"] == 3  # the source run's own warm-up
    no_dagger = tmp_path / "zero.toml"
    no_dagger.write_text(ranger)
    with pytest.raises(ConfigError, match="total_frames"):
        main(["--preset-file", str(no_dagger), "--run-dir", str(tmp_path / "r0"), "--no-progress"])
    assert not (tmp_path / "r0").exists()
