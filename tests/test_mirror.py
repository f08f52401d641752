"""The x = y mirror of the observation (``drone_nav.task.mirror_permutation``) against the real simulation, and
DAgger's mirrored labels (``ImitationConfig.mirror``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig
from drone_nav.config.expert import ExpertConfig, ImitationConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import NavCore
from drone_nav.world import generate
from drone_nav.world.layout import World


def _mirrored(w: World) -> World:
    """``w`` reflected in the line x = y (movers' velocities too)."""
    b = w.bounds
    return World(name=f"{w.name} (mirrored)", bounds=np.array([b[1], b[0], b[3], b[2]]),
                 start=w.start[[1, 0, 2]], goal=w.goal[[1, 0, 2]], goal_radius=w.goal_radius,
                 cylinders=w.cylinders[:, [1, 0, 2, 3]], movers=w.movers[:, [1, 0, 2, 3, 5, 4]])


def test_the_mirrored_world_observes_the_permuted_observation() -> None:
    """Fly a drone in a world and its mirror image (commands mirrored): every step the mirrored drone's observation
    is the first one's permuted by ``mirror_permutation``: goal, velocity, 36 rays, two blocks of range history,
    the predicted scan, the guide and two tracked movers. Exact at the start; to the airframe's own asymmetry
    (Ixx != Iyy) after."""
    from drone_nav.world.generate import add_movers

    cfg = EnvConfig(obs_mode="ranger", n_rays=36, ray_inflate=0.3555, ray_history=2, history_stride=2,
                    obs_guide=True, obs_movers=2, ray_predict=0.5, start_noise=0.0)
    wcfg = WorldConfig(style="random", count=30, moving=3, moving_speed=1.5)
    world = add_movers(wcfg, generate(WorldConfig(style="random", count=30), np.random.default_rng(5)),
                       np.random.default_rng(6))
    a = NavCore(world, 1, env_cfg=cfg, seed=0)
    b = NavCore(_mirrored(world), 1, env_cfg=cfg, seed=0)
    perm = task.mirror_permutation(cfg)
    assert sorted(perm.tolist()) == list(range(cfg.obs_dim))
    oa, ob = a.reset(), b.reset()
    assert np.any(oa[:, 4:40] < 1.0)  # the rays see cylinders: the ray part is tested
    assert np.abs(oa[0, -10:]).sum() > 0  # a mover is tracked
    np.testing.assert_allclose(ob, oa[:, perm], atol=1e-5)
    vel = np.isin(perm, [2, 3])  # the velocity entries: the airframe's own asymmetry shows there first
    for t in range(40):
        act = np.array([[0.5, 0.2 if t < 20 else -0.3]])
        oa, _, _, ca = a.step(act)
        ob, _, _, cb = b.step(act[:, ::-1])
        assert ca[0] == cb[0] == task.RUNNING
        diff = np.abs(ob - oa[:, perm])[0]
        if t < 8:  # as good as exact (measured <= 1e-4; range changes are ~3e-3 by then)
            assert diff[~vel].max() < 5e-4 and diff[vel].max() < 0.01, (t, diff.max())
        else:  # the two drones drift ~2 cm apart by 0.8 s
            assert diff.max() < 0.1, (t, diff.max())
        if t == 7:
            assert np.abs(oa[0, 40:112]).max() > 2e-3  # the range history is non-zero, so its mirror is tested


def test_mirror_permutation_refuses_rays_that_do_not_map_onto_rays() -> None:
    with pytest.raises(ValueError, match="multiple of 4"):
        task.mirror_permutation(EnvConfig(obs_mode="ranger", n_rays=6))
    np.testing.assert_array_equal(task.mirror_permutation(EnvConfig()), [1, 0, 3, 2])  # the paper's 4-D state


def test_dagger_fit_with_mirror_learns_each_label_and_its_mirror_image() -> None:
    """Labels at one observation only: fitted with ``mirror`` the student also gives the mirrored action at the
    mirrored observation; without, it does not."""
    from drone_nav.rl.imitation import Mirror, fit_labels

    cfg = EnvConfig(obs_mode="ranger", n_rays=8)
    perm = task.mirror_permutation(cfg)
    loc, scale = torch.linspace(-1.0, 1.0, cfg.obs_dim), torch.linspace(0.5, 2.0, cfg.obs_dim)
    raw = torch.rand(cfg.obs_dim) * 4.0
    x = ((raw - loc) / scale).repeat(64, 1)
    y = torch.tensor([[0.8, -0.4]]).repeat(64, 1)
    mirrored_x = (raw[perm] - loc) / scale
    outs = {}
    for on in (True, False):
        torch.manual_seed(0)
        net = torch.nn.Sequential(torch.nn.Linear(cfg.obs_dim, 32), torch.nn.Tanh(), torch.nn.Linear(32, 2))
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        fit_labels(net, opt, x, y, None, 400, 32, torch.Generator().manual_seed(0),
                   mirror=Mirror(perm, loc, scale) if on else None)
        with torch.no_grad():
            outs[on] = (net(x[:1])[0], net(mirrored_x[None])[0])
    np.testing.assert_allclose(outs[True][0], [0.8, -0.4], atol=0.05)
    np.testing.assert_allclose(outs[True][1], [-0.4, 0.8], atol=0.05)
    np.testing.assert_allclose(outs[False][0], [0.8, -0.4], atol=0.05)
    assert np.abs(outs[False][1].numpy() - [-0.4, 0.8]).max() > 0.3


def test_dagger_refuses_mirror_with_rays_that_do_not_map_onto_rays() -> None:
    from drone_nav.rl.imitation import dagger

    world = generate(WorldConfig(style="random", count=5), np.random.default_rng(0))
    with pytest.raises(ConfigError, match="mirror"):
        dagger(world, EnvConfig(obs_mode="ranger", n_rays=6), PPOConfig(num_envs=2),
               ImitationConfig(mirror=True, iterations=1, steps_per_iteration=2), ExpertConfig(), None, None,
               progress=False)


@pytest.mark.parametrize("on", [True, False])
def test_dagger_fits_through_the_mirror_only_when_asked(monkeypatch: pytest.MonkeyPatch, on: bool) -> None:
    """One tiny DAgger round (real flights, real teacher): ``ImitationConfig.mirror`` hands the fit the mirror of the
    run's own observation layout and standardisation; off, none."""
    from conftest import spied_dagger_round

    from drone_nav.rl.imitation import Mirror
    from drone_nav.rl.ppo import RunningStats

    env_cfg = EnvConfig(obs_mode="ranger", n_rays=8, obs_guide=True)
    world = generate(WorldConfig(style="random", count=8), np.random.default_rng(1))
    stats = RunningStats(env_cfg.obs_dim)
    (_, m), _ = spied_dagger_round(world, monkeypatch, env_cfg=env_cfg, stats=stats, mirror=on)
    if not on:
        assert m is None
        return
    assert isinstance(m, Mirror)
    np.testing.assert_array_equal(m.perm.numpy(), task.mirror_permutation(env_cfg))
    loc, scale = stats.loc_scale()
    torch.testing.assert_close(m.loc, loc)
    torch.testing.assert_close(m.scale, scale)
