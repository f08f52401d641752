"""Actor and critic networks: the paper's two structurally identical MLPs (Fig. 9) as TorchRL modules.

The actor maps an observation (N, obs_dim) to a Gaussian over the 2-D velocity command (action units,
[-1, 1] = +-max_command_speed per axis) with a state-independent standard deviation, fixed (paper:
covariance 0.5, std sqrt(0.5)) or learned. The critic maps the observation to V(s) (N, 1).
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, TanhNormal, ValueOperator

from drone_nav.config.ppo import PPOConfig

ACTION_DIM = 2
"""Horizontal velocity command (vx, vy)."""
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}
"""The hidden layers' activation class per ``PPOConfig.activation``."""


class GaussianHead(nn.Module):
    """``loc`` (..., A) -> (``loc``, ``scale``) with a state-independent scale max(exp(log_std), min_std) (A,).

    ``log_std`` is a parameter when learned, a buffer (saved, never trained) when fixed. ``min_std`` (not saved:
    it comes from the config) floors the scale; below it ``log_std`` gets no gradient.
    """

    def __init__(self, action_dim: int, init_std: float, learned: bool, min_std: float = 0.0) -> None:
        super().__init__()
        self.min_std = float(min_std)
        log_std = torch.full((action_dim,), math.log(init_std))
        if learned:
            self.log_std = nn.Parameter(log_std)
        else:
            self.register_buffer("log_std", log_std)

    def forward(self, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and standard deviation, both shaped like ``loc``."""
        std = self.log_std.exp()
        if self.min_std > 0.0:
            std = std.clamp_min(self.min_std)
        return loc, std.expand_as(loc)


def _mlp(cfg: PPOConfig, obs_dim: int, out: int, last_gain: float) -> nn.Module:
    net = MLP(in_features=obs_dim, out_features=out, num_cells=list(cfg.hidden),
              activation_class=ACTIVATIONS[cfg.activation])
    gain = nn.init.calculate_gain(cfg.activation)
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):  # orthogonal init, small last layer (CleanRL / sota PPO habit)
        nn.init.orthogonal_(layer.weight, last_gain if i == len(linears) - 1 else gain)
        nn.init.zeros_(layer.bias)
    return net


def make_actor(cfg: PPOConfig, obs_dim: int, action_spec: TensorSpec) -> ProbabilisticActor:
    """The policy: reads "observation", writes "loc", "scale", "action" and "action_log_prob"."""
    net = nn.Sequential(_mlp(cfg, obs_dim, ACTION_DIM, 0.01), GaussianHead(ACTION_DIM, cfg.init_std, cfg.learned_std,
                                                                           cfg.min_std))
    module = TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])
    if cfg.distribution == "tanh_normal":
        dist_cls, dist_kwargs = TanhNormal, {"low": -1.0, "high": 1.0}
    else:
        dist_cls, dist_kwargs = IndependentNormal, {}
    return ProbabilisticActor(module, in_keys=["loc", "scale"], spec=action_spec, distribution_class=dist_cls,
                              distribution_kwargs=dist_kwargs, return_log_prob=True)


def mean_net(actor: ProbabilisticActor) -> nn.Module:
    """The actor's MLP that gives its mean action ("loc"), without the Gaussian head."""
    return actor.module[0].module[0]  # type: ignore[index]


def make_critic(cfg: PPOConfig, obs_dim: int) -> ValueOperator:
    """The state-value network: reads "observation", writes "state_value" (N, 1)."""
    return ValueOperator(_mlp(cfg, obs_dim, 1, 1.0), in_keys=["observation"])
