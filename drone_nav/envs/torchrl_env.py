"""The task as a batched TorchRL environment: N drones stepped together by ``mujoco.batch``.

Per-environment partial resets (``"_reset"`` masks) and per-environment worlds (a generating
:class:`~drone_nav.envs.core.WorldSource`). Besides ``observation`` each step reports ``outcome``
(code into :data:`drone_nav.task.OUTCOMES`), ``world_cylinders`` (the episode's world) and the weighted reward
terms under ``("reward_terms", name)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from drone_nav import task
from drone_nav.config import DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.envs.core import NavCore, WorldSource
from drone_nav.world.generate import default_world
from drone_nav.world.layout import World


class DroneNavBatchEnv(EnvBase):
    """``num_envs`` copies of the paper's task in one process (batch size ``[num_envs]``)."""

    def __init__(self, world: World | WorldSource | Sequence[World] | None = None, num_envs: int = 64, *,
                 env_cfg: EnvConfig | None = None, drone_cfg: DroneConfig | None = None, nthread: int = 0,
                 seed: int = 0, device: str = "cpu") -> None:
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.env_cfg = EnvConfig() if env_cfg is None else env_cfg
        self.core = NavCore(default_world() if world is None else world, num_envs, env_cfg=self.env_cfg,
                            drone_cfg=drone_cfg, nthread=nthread, seed=seed)
        n, d = num_envs, self.env_cfg.obs_dim
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, d), dtype=torch.float32),
            outcome=Unbounded(shape=(n, 1), dtype=torch.int64),
            world_cylinders=Unbounded(shape=(n, 1), dtype=torch.int64),
            reward_terms=Composite({k: Unbounded(shape=(n, 1)) for k in task.REWARD_TERMS}, shape=(n,)),
            shape=(n,),
        )
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, 2), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32)
        self.done_spec = Composite(
            {k: Categorical(2, shape=(n, 1), dtype=torch.bool) for k in ("done", "terminated", "truncated")},
            shape=(n,),
        )

    def _out(self, obs: np.ndarray, code: np.ndarray, terms: dict[str, np.ndarray] | None) -> TensorDict:
        n = self.batch_size[0]
        rt = {k: torch.as_tensor(terms[k] if terms else np.zeros(n), dtype=torch.float32).view(n, 1)
              for k in task.REWARD_TERMS}
        return TensorDict({
            "observation": torch.as_tensor(obs),
            "outcome": torch.as_tensor(code, dtype=torch.int64).view(n, 1),
            "world_cylinders": torch.as_tensor(self.core.n_cylinders).view(n, 1),
            "reward_terms": TensorDict(rt, batch_size=[n]),
        }, batch_size=[n], device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: object) -> TensorDictBase:
        n = self.batch_size[0]
        ids = None
        if tensordict is not None and "_reset" in tensordict:
            ids = np.flatnonzero(tensordict["_reset"].reshape(n).cpu().numpy())
        obs = self.core.reset(ids)
        out = self._out(obs, np.zeros(n, dtype=np.int64), None)
        false = torch.zeros(n, 1, dtype=torch.bool)
        out.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict["action"].detach().cpu().numpy()
        obs, reward, terms, code = self.core.step(action)
        n = self.batch_size[0]
        out = self._out(obs, code, terms)
        terminated = torch.as_tensor(np.isin(code, (task.ARRIVED, task.COLLISION, task.OUT_OF_BOUNDS))).view(n, 1)
        truncated = torch.as_tensor(code == task.TIMEOUT).view(n, 1)
        out.update({"reward": torch.as_tensor(reward, dtype=torch.float32).view(n, 1), "terminated": terminated,
                    "truncated": truncated, "done": terminated | truncated})
        return out

    def _set_seed(self, seed: int | None) -> int | None:
        self.core.seed(0 if seed is None else int(seed))
        return seed
