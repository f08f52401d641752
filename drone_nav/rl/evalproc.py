"""Training-time evaluation in its own process, so that it flies beside the next collection.

Threads cannot overlap the two here: ``mujoco.batch`` steps in the calling thread hold the GIL (measured:
two batches stepped from two threads take as long as one after the other). A process can. The worker
builds the same evaluation env as the learner (world, ``eval_episodes``, the evaluation env config, the
drone, the evaluation seed) and the same actor, loads the learner's weights and observation statistics for
each request and flies :func:`~drone_nav.rl.evaluate.evaluate`: the same episodes and the same figures as
flying it in turn in the learner (tested).
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

import torch
from torchrl.data import Bounded

from drone_nav.config import DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.envs.core import NavCore
from drone_nav.envs.sources import WorldSource
from drone_nav.rl.evaluate import EvalResult, timed_evaluate
from drone_nav.rl.models import make_actor
from drone_nav.rl.policy import PolicyPilot
from drone_nav.world.layout import World

_WORKER: dict[str, Any] = {}
"""The worker process's evaluation env, actor and configs (set by :func:`_start`)."""


def _start(world: World | WorldSource, cfg: PPOConfig, env_cfg: EnvConfig, drone_cfg: DroneConfig) -> None:
    """Worker initialiser: the evaluation env and an actor of the learner's shape."""
    torch.set_num_threads(cfg.torch_threads)
    core = NavCore(world, cfg.eval_episodes, env_cfg=env_cfg.for_evaluation(), drone_cfg=drone_cfg,
                   nthread=cfg.env_threads, seed=cfg.eval_seed)
    actor = make_actor(cfg, env_cfg.obs_dim, Bounded(low=-1.0, high=1.0, shape=(cfg.num_envs, 2),
                                                     dtype=torch.float32))
    _WORKER.update(core=core, actor=actor, cfg=cfg, env_cfg=env_cfg)


def _evaluate(actor_state: dict[str, torch.Tensor], loc: torch.Tensor, scale: torch.Tensor) -> tuple[EvalResult, float]:
    """In the worker: the learner's policy on the fixed evaluation episodes, and the wall time it took (s)."""
    w = _WORKER
    w["actor"].load_state_dict(actor_state)
    return timed_evaluate(w["core"], PolicyPilot(w["actor"], loc, scale, w["env_cfg"], w["cfg"]), w["cfg"].eval_seed)


def _ready() -> None:
    """A first request that makes the pool start its worker at once."""


class EvalProcess:
    """One worker process that evaluates the learner's policy on request (:meth:`submit` returns a Future)."""

    def __init__(self, world: World | WorldSource, cfg: PPOConfig, env_cfg: EnvConfig, drone_cfg: DroneConfig) -> None:
        self._pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=_start,
                                         initargs=(world, cfg, env_cfg, drone_cfg))
        self._pool.submit(_ready)  # start the worker now: its start-up overlaps the learner's first iterations

    def submit(self, actor: torch.nn.Module, loc: torch.Tensor, scale: torch.Tensor) -> Future[tuple[EvalResult,
                                                                                                      float]]:
        """Evaluate a copy of ``actor``'s weights with standardisation (``loc``, ``scale``)."""
        state = {k: v.detach().clone() for k, v in actor.state_dict().items()}
        return self._pool.submit(_evaluate, state, loc.clone(), scale.clone())

    def shutdown(self) -> None:
        """Stop the worker (waits for an evaluation in flight)."""
        self._pool.shutdown(wait=True, cancel_futures=True)
