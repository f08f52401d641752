"""Exploration noise. Correlated (PPOConfig.noise_correlation): unit Gaussian marginals, the set correlation,
the policy's own log-probability, a fresh draw at each batch, and refusals. Floored (PPOConfig.min_std): the
collected noise and its log-probability use the floor, the std gets no gradient below it, and a training run
collects with it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch
from conftest import tiny_preset
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drone_nav.config import ConfigError
from drone_nav.config.ppo import PPOConfig
from drone_nav.rl.models import make_actor
from drone_nav.rl.ppo import CorrelatedExploration
from drone_nav.train import main

N, OBS = 4000, 6


def _policy(correlation: float, period: float = 0.02) -> CorrelatedExploration:
    torch.manual_seed(0)
    cfg = PPOConfig(num_envs=N, frames_per_batch=N, minibatch_size=N, init_std=0.4, noise_correlation=correlation)
    actor = make_actor(cfg, OBS, Bounded(low=-1.0, high=1.0, shape=(N, 2), dtype=torch.float32))
    return CorrelatedExploration(actor, correlation, period)


def _noise(policy: CorrelatedExploration, steps: int, obs: torch.Tensor) -> torch.Tensor:
    """(steps, N, 2) standardised noise (action - loc) / scale, checking each step's log-probability."""
    out = []
    for _ in range(steps):
        with torch.no_grad():  # as in the collector
            td = policy(TensorDict({"observation": obs}, batch_size=[N]))
        loc, scale, action = td["loc"], td["scale"], td["action"]
        expected = torch.distributions.Normal(loc, scale).log_prob(action).sum(-1)
        torch.testing.assert_close(td["action_log_prob"], expected)
        out.append((action - loc) / scale)
    return torch.stack(out)


def test_noise_is_unit_gaussian_with_the_configured_correlation_time() -> None:
    tau = 0.1
    policy = _policy(tau)
    eps = _noise(policy, 60, torch.randn(N, OBS))
    assert eps.mean().abs() < 0.03 and (eps.std() - 1.0).abs() < 0.03
    lag1 = (eps[1:] * eps[:-1]).mean() / eps.var()
    lag5 = (eps[5:] * eps[:-5]).mean() / eps.var()
    assert float(lag1) == pytest.approx(math.exp(-0.02 / tau), abs=0.02)
    assert float(lag5) == pytest.approx(math.exp(-0.1 / tau), abs=0.03)


def test_restart_draws_afresh_and_deterministic_mode_gives_the_mean() -> None:
    policy = _policy(1.0)  # strongly correlated: successive draws nearly equal
    obs = torch.randn(N, OBS)
    before = _noise(policy, 2, obs)
    assert (before[1] * before[0]).mean() > 0.95
    policy.restart()
    after = _noise(policy, 1, obs)
    assert (after[0] * before[1]).mean().abs() < 0.05  # independent of the noise before the restart
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = policy(TensorDict({"observation": obs}, batch_size=[N]))
    torch.testing.assert_close(td["action"], td["loc"])


def test_bad_correlation_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="noise_correlation"):
        PPOConfig(noise_correlation=-0.1)
    with pytest.raises(ConfigError, match="noise_correlation: needs distribution 'normal'"):
        PPOConfig(noise_correlation=0.3, distribution="tanh_normal")
    with pytest.raises(ValueError, match="period > 0"):
        _policy(0.3, period=0.0)


def _floored_actor(min_std: float, std: float) -> torch.nn.Module:
    torch.manual_seed(0)
    cfg = PPOConfig(num_envs=N, frames_per_batch=N, minibatch_size=N, init_std=0.05, min_std=min_std)
    actor = make_actor(cfg, OBS, Bounded(low=-1.0, high=1.0, shape=(N, 2), dtype=torch.float32))
    with torch.no_grad():
        actor.module[0].module[1].log_std.fill_(math.log(std))  # as PPO leaves it after shrinking it
    return actor


def test_min_std_floors_the_collected_noise_and_stops_its_gradient() -> None:
    obs = torch.randn(N, OBS)
    actor = _floored_actor(0.03, 0.01)  # learned std below the floor
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # as in the collector
        td = actor(TensorDict({"observation": obs}, batch_size=[N]))
    torch.testing.assert_close(td["scale"], torch.full((N, 2), 0.03))
    noise = td["action"] - td["loc"]
    assert float(noise.std()) == pytest.approx(0.03, rel=0.05)
    expected = torch.distributions.Normal(td["loc"], 0.03).log_prob(td["action"]).sum(-1)
    torch.testing.assert_close(td["action_log_prob"], expected)
    # Below the floor the log-std gets no gradient (PPO cannot shrink it further); above it, it does.
    for std, moves in ((0.01, False), (0.06, True)):
        actor = _floored_actor(0.03, std)
        actor(TensorDict({"observation": obs}, batch_size=[N]))["scale"].sum().backward()
        grad = actor.module[0].module[1].log_std.grad
        assert bool((grad.abs() > 0).all()) is moves
    # Without a floor the scale is the learned std itself.
    with torch.no_grad():
        td = _floored_actor(0.0, 0.01)(TensorDict({"observation": obs}, batch_size=[N]))
    torch.testing.assert_close(td["scale"], torch.full((N, 2), 0.01))


def test_a_training_run_collects_with_the_floored_std(tmp_path: Path) -> None:
    preset = tmp_path / "floor.toml"
    preset.write_text(tiny_preset() + "init_std = 0.01\nmin_std = 0.05\n")
    main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "run"), "--no-progress"])
    with open(tmp_path / "run" / "metrics.csv", newline="") as f:
        stds = [float(r["action_std"]) for r in csv.DictReader(f)]
    assert stds and all(s == pytest.approx(0.05) for s in stds)


def test_bad_min_std_is_refused() -> None:
    for bad in (-0.01, math.inf, math.nan):
        with pytest.raises(ConfigError, match="min_std"):
            PPOConfig(min_std=bad)
