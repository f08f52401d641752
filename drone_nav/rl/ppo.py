"""PPO wiring: environment with transforms, collector, advantage, loss, replay buffer, optimiser.

Each ``make_*`` builds one piece from the typed configs; :mod:`drone_nav.train` strings them together.
Randomness per iteration comes from :func:`iteration_seed` (seed, iteration), so a run resumed at an
iteration boundary replays exactly what an uninterrupted run does.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable, Iterator

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers import SamplerWithoutReplacement
from torchrl.envs import Compose, EnvBase, ObservationNorm, RewardSum, TransformedEnv
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from drone_nav.config import DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.envs.core import WorldSource
from drone_nav.envs.torchrl_env import DroneNavBatchEnv
from drone_nav.world.layout import World


def iteration_seed(seed: int, iteration: int, stream: int = 0) -> int:
    """A 63-bit seed for ``iteration`` of a run seeded ``seed`` (independent ``stream``s: env, torch)."""
    ss = np.random.SeedSequence([int(seed), int(iteration), int(stream)])
    return int(ss.generate_state(2, np.uint64)[0] >> np.uint64(1))


class RunningStats:
    """Running mean and variance of observations (D,), float64, merged batch by batch (Chan et al.)."""

    def __init__(self, dim: int, eps: float = 1e-4, std_floor: float = 1e-3) -> None:
        self.std_floor = std_floor  # the least scale loc_scale hands out (PPOConfig.obs_std_floor)
        self.count = torch.tensor(eps, dtype=torch.float64)
        self.mean = torch.zeros(dim, dtype=torch.float64)
        self.var = torch.ones(dim, dtype=torch.float64)

    def update(self, x: torch.Tensor) -> None:
        """Merge a batch x (M, D)."""
        x = x.reshape(-1, self.mean.numel()).to(torch.float64)
        n = torch.tensor(float(x.shape[0]), dtype=torch.float64)
        bmean, bvar = x.mean(0), x.var(0, unbiased=False)
        delta = bmean - self.mean
        tot = self.count + n
        self.mean = self.mean + delta * n / tot
        self.var = (self.var * self.count + bvar * n + delta.square() * self.count * n / tot) / tot
        self.count = tot

    def loc_scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) float32 for ``ObservationNorm(standard_normal=True)``; scale >= ``std_floor``."""
        return self.mean.float(), self.var.sqrt().clamp_min(self.std_floor).float()

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Tensors only (loads under ``weights_only=True``)."""
        return {"count": self.count.clone(), "mean": self.mean.clone(), "var": self.var.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_dict`."""
        self.count, self.mean, self.var = (state[k].clone().to(torch.float64) for k in ("count", "mean", "var"))


def obs_norm(env: EnvBase) -> ObservationNorm:
    """The ObservationNorm of an env built by :func:`make_env`."""
    return env.transform[0]  # type: ignore[index,return-value]


def write_obs_stats(loc: torch.Tensor, scale: torch.Tensor, stats: RunningStats | None) -> None:
    """Copy ``stats`` into the standardisation tensors ``loc``/``scale`` in place (identity when None)."""
    if stats is None:
        loc.zero_()
        scale.fill_(1.0)
    else:
        new_loc, new_scale = stats.loc_scale()
        loc.copy_(new_loc)
        scale.copy_(new_scale)


def set_obs_norm(env: EnvBase, stats: RunningStats | None) -> None:
    """Load ``stats`` into the env's ObservationNorm (identity when None)."""
    norm = obs_norm(env)
    write_obs_stats(norm.loc, norm.scale, stats)


def make_env(world: World | WorldSource, num_envs: int, env_cfg: EnvConfig, seed: int,
             nthread: int = 0, drone_cfg: DroneConfig | None = None) -> TransformedEnv:
    """The batched env with ObservationNorm (identity until :func:`set_obs_norm`) and RewardSum.

    Keys added: "observation" standardised in place, ("next", "episode_reward") (N, 1) running return.
    """
    base = DroneNavBatchEnv(world, num_envs=num_envs, env_cfg=env_cfg, drone_cfg=drone_cfg, nthread=nthread, seed=seed)
    d = env_cfg.obs_dim
    norm = ObservationNorm(loc=torch.zeros(d), scale=torch.ones(d), in_keys=["observation"], standard_normal=True)
    return TransformedEnv(base, Compose(norm, RewardSum()))


class IterationSeeder:
    """Collector pre-collect hook: before iteration k, reseed the env and torch from (seed, k), then call
    ``after`` (e.g. restart the policy's exploration noise).

    The collector then resets every drone (``reset_at_each_iter``), so iteration k's data depend only on
    (seed, k) and the weights: resuming at an iteration boundary is exact.
    """

    def __init__(self, env: EnvBase, seed: int, iteration: int = 0, after: Callable[[], None] | None = None) -> None:
        self.env = env
        self.seed = seed
        self.iteration = iteration
        self.after = after

    def __call__(self) -> None:
        """Reseed for ``self.iteration`` and advance it."""
        self.env.set_seed(iteration_seed(self.seed, self.iteration, 0), static_seed=True)
        torch.manual_seed(iteration_seed(self.seed, self.iteration, 1))
        self.iteration += 1
        if self.after is not None:
            self.after()


class CorrelatedNoise:
    """AR(1) exploration noise per drone for ``PPOConfig.noise_correlation`` > 0 (see that field): samples the
    actor's Gaussian as loc + scale * eps, eps_t = rho eps_(t-1) + sqrt(1 - rho^2) xi_t; deterministic
    exploration gives the mean. Plain state, no parameters: it rides beside a policy module."""

    def __init__(self, correlation: float, period: float) -> None:
        if not (correlation > 0 and period > 0):
            raise ValueError(f"CorrelatedNoise: need correlation > 0 and period > 0 s, got {correlation}, {period}")
        self.rho = math.exp(-period / correlation)
        self.eps: torch.Tensor | None = None

    def restart(self) -> None:
        """Draw fresh noise at the next call."""
        self.eps = None

    def act(self, actor: ProbabilisticActor, td: TensorDictBase) -> TensorDictBase:
        """Write what ``actor`` writes ("loc", "scale", "action", "action_log_prob"), with this noise."""
        if exploration_type() == ExplorationType.DETERMINISTIC:
            return actor(td)
        dist = actor.get_dist(td)  # writes "loc" and "scale"
        loc, scale = td.get("loc"), td.get("scale")
        xi = torch.randn_like(loc)
        if self.eps is None or self.eps.shape != loc.shape:
            self.eps = xi
        else:
            self.eps = self.rho * self.eps + math.sqrt(1.0 - self.rho * self.rho) * xi
        action = (loc + scale * self.eps).detach()  # data, like a sample (no graph to the weights)
        td.set("action", action)
        td.set("action_log_prob", dist.log_prob(action).detach())
        return td


class CorrelatedExploration(nn.Module):
    """The local collection policy with :class:`CorrelatedNoise`; :meth:`restart` it at each batch, after
    reseeding torch."""

    def __init__(self, actor: ProbabilisticActor, correlation: float, period: float) -> None:
        super().__init__()
        self.actor = actor
        self.noise = CorrelatedNoise(correlation, period)

    def restart(self) -> None:
        """Draw fresh noise at the next call."""
        self.noise.restart()

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        return self.noise.act(self.actor, td)


def make_collector(env: EnvBase, actor: nn.Module, cfg: PPOConfig, seeder: IterationSeeder) -> Collector:
    """Single-process collector: ``frames_per_batch`` frames per iteration, shaped (num_envs, steps_per_env)."""
    return Collector(env, actor, frames_per_batch=cfg.frames_per_batch, total_frames=-1, reset_at_each_iter=True,
                     pre_collect_hook=seeder, trust_policy=True, auto_register_policy_transforms=False)


def make_advantage(cfg: PPOConfig, critic: ValueOperator) -> GAE:
    """GAE(gamma, lambda); lambda = 1 for the paper's rewards-to-go minus V (see ``PPOConfig.advantage``)."""
    return GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic, average_gae=False)


def make_loss(cfg: PPOConfig, actor: ProbabilisticActor, critic: ValueOperator) -> ClipPPOLoss:
    """Clipped surrogate (Eq. 12-13) + critic_coef * squared error (Eq. 14) - entropy_coef * entropy."""
    return ClipPPOLoss(actor, critic, clip_epsilon=cfg.clip_epsilon, entropy_bonus=cfg.entropy_coef > 0,
                       entropy_coeff=cfg.entropy_coef, critic_coeff=cfg.critic_coef, loss_critic_type="l2",
                       normalize_advantage=cfg.normalize_advantage)


def make_buffer(cfg: PPOConfig) -> ReplayBuffer:
    """One batch, sampled in ``minibatch_size`` chunks without replacement (one epoch per pass)."""
    return ReplayBuffer(storage=LazyTensorStorage(cfg.frames_per_batch),
                        sampler=SamplerWithoutReplacement(), batch_size=cfg.minibatch_size)


@contextlib.contextmanager
def quiet_logger(name: str, level: int = logging.WARNING) -> Iterator[None]:
    """Within the block, the logger ``name`` passes only records at ``level`` or above; its level is restored
    after. For what a library says about itself at INFO in the middle of a run's output (torchrl announces each
    storage's first fill, in colour, on stdout); anything at ``level`` still comes through."""
    log = logging.getLogger(name)
    before = log.level
    log.setLevel(max(level, log.getEffectiveLevel()))
    try:
        yield
    finally:
        log.setLevel(before)


def make_optimizer(cfg: PPOConfig, loss: ClipPPOLoss) -> torch.optim.Adam:
    """One Adam over actor and critic parameters (per-parameter, so equivalent to the paper's two)."""
    return torch.optim.Adam(loss.parameters(), lr=cfg.lr, eps=1e-5)


def flat_time_major(data: TensorDictBase) -> TensorDictBase:
    """(N, T) collector output -> (T*N,) ordered by time step, then env."""
    return data.transpose(0, 1).reshape(-1)
