"""A trained policy outside training: load a checkpoint, act deterministically, export for onboard use.

:class:`PolicyPilot` flies a checkpoint in :func:`drone_nav.flights.fly` (the eval CLI) with TorchRL's
deterministic exploration (the mean action; the critic and optimiser are not loaded); :class:`EnsemblePilot` flies
the mean (or median) of several such policies' actions.
:class:`DeterministicPolicy` is the same map as one plain ``nn.Module`` with the observation
normalisation folded in, ``obs (B, obs_dim) float32 -> action (B, 2) in [-1, 1]``, which
:func:`export_onnx` (``python -m drone_nav.export``) and :func:`export_program` write out.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drone_nav.config import DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import drone_config_from_dict, env_config_from_dict
from drone_nav.rl.checkpoint import CheckpointError, fits, load_checkpoint, world_from_description
from drone_nav.rl.models import ACTION_DIM, make_actor
from drone_nav.rl.ppo import RunningStats, quiet_logger
from drone_nav.world.layout import World


class DeterministicPolicy(nn.Module):
    """``action = squash(mlp((obs - loc) / scale))``: the actor's mean action, normalisation folded in.

    ``squash`` is a clamp to [-1, 1] for a Normal policy (what the env does to actions) and tanh for a
    TanhNormal one.
    """

    def __init__(self, mlp: nn.Module, loc: torch.Tensor, scale: torch.Tensor, tanh: bool) -> None:
        super().__init__()
        self.mlp = mlp
        self.register_buffer("loc", loc.detach().clone().float())
        self.register_buffer("scale", scale.detach().clone().float())
        self.tanh = tanh

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (B, obs_dim) float32 -> action (B, 2)."""
        mean = self.mlp((obs - self.loc) / self.scale)
        return torch.tanh(mean) if self.tanh else torch.clamp(mean, -1.0, 1.0)


class PolicyPilot:
    """An actor flying N drones deterministically (see :class:`drone_nav.flights.Pilot`).

    ``loc``/``scale`` (obs_dim,) standardise raw observations as the training env did.
    """

    def __init__(self, actor: nn.Module, loc: torch.Tensor, scale: torch.Tensor, env_cfg: EnvConfig,
                 ppo_cfg: PPOConfig, world: World | None = None, source: str = "<memory>",
                 drone_cfg: DroneConfig | None = None) -> None:
        self.actor = actor
        self.loc, self.scale = loc.float(), scale.float()
        self.env_cfg = env_cfg
        self.ppo_cfg = ppo_cfg
        self.world = world
        self.source = source
        self.drone_cfg = DroneConfig() if drone_cfg is None else drone_cfg
        """The drone (controller envelope) the policy was trained on: fly it on that one."""

    @classmethod
    def from_state(cls, state: dict[str, Any], source: str = "<memory>") -> PolicyPilot:
        """From a loaded checkpoint dict (:func:`~drone_nav.rl.checkpoint.load_checkpoint`)."""
        config = state["config"]
        ppo_cfg = PPOConfig.from_dict(config["ppo"])
        env_cfg = env_config_from_dict(config["env"])
        d = env_cfg.obs_dim
        spec = Bounded(low=-1.0, high=1.0, shape=(ACTION_DIM,), dtype=torch.float32)
        actor = make_actor(ppo_cfg, d, spec)
        actor.load_state_dict(state["actor"])
        actor.eval()
        if ppo_cfg.normalize_obs and state.get("obs_stats"):
            stats = RunningStats(d, std_floor=ppo_cfg.obs_std_floor)
            stats.load_state_dict(state["obs_stats"])
            loc, scale = stats.loc_scale()
        else:
            loc, scale = torch.zeros(d), torch.ones(d)
        drone_cfg = drone_config_from_dict(config.get("controller"))
        return cls(actor, loc, scale, env_cfg, ppo_cfg, world_from_description(state["world"]), source, drone_cfg)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str]) -> PolicyPilot:
        """Load ``path`` safely (raises :class:`~drone_nav.rl.checkpoint.CheckpointError` naming it)."""
        return cls.from_state(load_checkpoint(path), str(path))

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions (N, 2), clipped to [-1, 1], for raw observations (N, obs_dim)."""
        x = (torch.as_tensor(obs, dtype=torch.float32) - self.loc) / self.scale
        td = TensorDict({"observation": x}, batch_size=[x.shape[0]])
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            a = self.actor(td)["action"]
        return np.clip(a.numpy().astype(np.float64), -1.0, 1.0)

    def reset(self, core: object, ids: np.ndarray) -> None:
        """Stateless policy: nothing to do."""

    def __call__(self, core: object, obs: np.ndarray) -> np.ndarray:
        """Actions for :func:`drone_nav.flights.fly`."""
        return self.act(obs)

    def deterministic_module(self) -> DeterministicPolicy:
        """The mean-action map as one module (normalisation folded in), for export."""
        mlp = self.actor[0].module[0]
        return DeterministicPolicy(mlp, self.loc, self.scale, self.ppo_cfg.distribution == "tanh_normal").eval()


class EnsembleError(ValueError):
    """The policies cannot fly as one ensemble: they observe or command differently (names the difference)."""


POLICY_INTERFACE = ("obs_mode", "n_rays", "ray_range", "ray_inflate", "ray_history", "history_stride", "obs_guide",
                    "obs_movers", "ray_predict", "geodesic_margin", "geodesic_weight", "max_command_speed")
"""The :class:`EnvConfig` fields that decide what a policy observes (its layout, ray geometry, the guide's field)
and what its action means (the command scale): policies fly as one ensemble only where these agree. The rest
(episode length, starts, rewards, randomisation) is the task, not the policy."""
if not set(POLICY_INTERFACE) <= {f.name for f in dataclasses.fields(EnvConfig)}:  # pragma: no cover
    raise ImportError(f"POLICY_INTERFACE names no EnvConfig field: "
                      f"{sorted(set(POLICY_INTERFACE) - {f.name for f in dataclasses.fields(EnvConfig)})}")


def _differences(a: object, b: object, prefix: str = "") -> list[str]:
    """Dotted names of the dataclass fields where ``a`` and ``b`` differ (nested configs recursed)."""
    if not (dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b)) or type(a) is not type(b):
        return [] if a == b else [prefix.rstrip(".") or "<config>"]
    out: list[str] = []
    for f in dataclasses.fields(a):
        out += _differences(getattr(a, f.name), getattr(b, f.name), f"{prefix}{f.name}.")
    return out


class EnsemblePilot:
    """Several trained policies flying as one: each step every member acts on the same raw observation (through
    its own standardisation) and the drone flies the element-wise mean (``reduce="mean"``) or median of their
    deterministic actions. The members must observe and command the same way: equal :data:`POLICY_INTERFACE`
    fields and an equal drone (the controller envelope that tracks the commands); otherwise :class:`EnsembleError`
    names the first member that differs and the fields. ``env_cfg`` (the task flown), ``drone_cfg`` and ``world``
    are the first member's, so the ensemble stands wherever a :class:`PolicyPilot` does in
    :func:`drone_nav.flights.fly` and the eval CLI.

    The mean of two policies that pass a post on opposite sides flies into it; the ensemble pays off where the
    members agree on the way and differ in the details (measured in train/README.md)."""

    def __init__(self, members: Sequence[PolicyPilot], reduce: Literal["mean", "median"] = "mean") -> None:
        if len(members) < 2:
            raise EnsembleError(f"an ensemble needs at least 2 policies, got {len(members)}")
        if reduce not in ("mean", "median"):
            raise EnsembleError(f"reduce must be 'mean' or 'median', got {reduce!r}")
        first = members[0]
        for m in members[1:]:
            diff = [f"env.{k}" for k in POLICY_INTERFACE if getattr(m.env_cfg, k) != getattr(first.env_cfg, k)]
            diff += [f"drone.{d}" for d in _differences(first.drone_cfg, m.drone_cfg)]
            if diff:
                shown = ", ".join(diff[:4]) + (f" (+{len(diff) - 4} more)" if len(diff) > 4 else "")
                raise EnsembleError(f"{m.source} observes or commands differently from {first.source}: {shown}")
        self.members = list(members)
        self.reduce = reduce
        self.env_cfg = first.env_cfg
        self.drone_cfg = first.drone_cfg
        self.world = first.world
        self.source = " + ".join(m.source for m in members)
        self.loc, self.scale = first.loc, first.scale
        """The first member's observation statistics (where :func:`drone_nav.export.parity` samples)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 2) in [-1, 1]: the members' deterministic actions for raw observations (N, obs_dim),
        reduced element-wise."""
        actions = np.stack([m.act(obs) for m in self.members])
        return actions.mean(axis=0) if self.reduce == "mean" else np.median(actions, axis=0)

    def reset(self, core: object, ids: np.ndarray) -> None:
        """Stateless members: nothing to do."""

    def __call__(self, core: object, obs: np.ndarray) -> np.ndarray:
        """Actions for :func:`drone_nav.flights.fly`."""
        return self.act(obs)

    def deterministic_module(self) -> EnsembleModule:
        """The ensemble's action map as one module (each member's normalisation folded in), for export."""
        return EnsembleModule([m.deterministic_module() for m in self.members], self.reduce).eval()


def load_pilot(checkpoint: str | os.PathLike[str], ensemble: Sequence[str | os.PathLike[str]] = (),
               reduce: Literal["mean", "median"] = "mean", flag: str = "--checkpoint",
               ) -> tuple[PolicyPilot | EnsemblePilot, list[dict[str, Any]]]:
    """``checkpoint``'s policy or, with ``ensemble`` checkpoints, all of them as one :class:`EnsemblePilot`; and
    each checkpoint's run config, in that order (what the eval and export CLIs fly or write).

    Raises:
        CheckpointError: a checkpoint is missing, corrupt or does not fit its own config, its message prefixed by
            ``flag`` (``checkpoint``) or ``--ensemble`` (the others).
        EnsembleError: the policies observe or command differently.
    """
    members, configs = [], []
    for name, path in [(flag, checkpoint)] + [("--ensemble", p) for p in ensemble]:
        try:
            state = load_checkpoint(path)
            with fits(path):
                members.append(PolicyPilot.from_state(state, str(path)))
        except CheckpointError as err:
            raise CheckpointError(f"{name}: {err}") from err
        configs.append(state["config"])
    return (EnsemblePilot(members, reduce) if ensemble else members[0]), configs


class EnsembleModule(nn.Module):
    """``action = reduce(member(obs) for each member)`` element-wise over :class:`DeterministicPolicy` members:
    what :class:`EnsemblePilot` flies, as one exportable module (the median of an even count is the mean of the
    middle two, as numpy's)."""

    def __init__(self, members: Sequence[nn.Module], reduce: Literal["mean", "median"]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)
        self.reduce = reduce

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (B, obs_dim) float32 -> action (B, 2)."""
        actions = torch.stack([m(obs) for m in self.members])
        if self.reduce == "mean":
            return actions.mean(dim=0)
        ordered, n = actions.sort(dim=0).values, len(self.members)
        return ordered[n // 2] if n % 2 else (ordered[n // 2 - 1] + ordered[n // 2]) / 2


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence what torch's exporter says about itself, not about our model: its registry logs a warning per
    torchvision op it skips (torchvision is not a dependency), and torch.export's own pytree code trips one of
    torch's FutureWarnings. Anything else it says still comes through."""
    with quiet_logger("torch.onnx._internal.exporter._registration", logging.ERROR), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated",
                                category=FutureWarning)
        yield


def onnx_model_bytes(pilot: PolicyPilot | EnsemblePilot) -> bytes:
    """The deterministic policy as a serialised ONNX model, from torch's ``torch.export``-based exporter
    (``torch.onnx.export(..., dynamo=True)``; needs ``onnxscript``, the ``export`` extra): input
    ``"observation"`` (batch, obs_dim) float32, raw (the normalisation is folded in), output ``"action"``
    (batch, 2) in [-1, 1]; the batch size is dynamic; weights inside the model (no external data file)."""
    module = pilot.deterministic_module()
    example = torch.zeros(2, pilot.env_cfg.obs_dim)  # batch 2: a batch of 1 would be specialised
    with _quiet_exporter():
        program = torch.onnx.export(module, (example,), input_names=["observation"], output_names=["action"],
                                    dynamic_shapes=({0: torch.export.Dim("batch")},), dynamo=True,
                                    external_data=False, verbose=False)
    return program.model_proto.SerializeToString()


def export_onnx(pilot: PolicyPilot | EnsemblePilot, path: str | os.PathLike[str]) -> Path:
    """Write the deterministic policy as ONNX (:func:`onnx_model_bytes`) to ``path``, atomically (a temporary
    file in the same directory, then a rename: nothing half-written if anything fails)."""
    from drone_nav.world.files import atomic_write

    path = Path(path)
    atomic_write(path, onnx_model_bytes(pilot))
    return path


def export_program(pilot: PolicyPilot | EnsemblePilot, path: str | os.PathLike[str]) -> Path:
    """Write the deterministic policy as a ``torch.export`` program (``.pt2``), atomically; run it with
    ``torch.export.load(path).module()(obs)`` (obs (B, obs_dim) float32, B dynamic)."""
    import io

    from drone_nav.world.files import atomic_write

    path = Path(path)
    example = torch.zeros(2, pilot.env_cfg.obs_dim)
    program = torch.export.export(pilot.deterministic_module(), (example,),
                                  dynamic_shapes=({0: torch.export.Dim("batch")},))
    buf = io.BytesIO()
    with _quiet_exporter():
        torch.export.save(program, buf)
    atomic_write(path, buf.getvalue())
    return path
