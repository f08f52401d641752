"""Where PPO's experience comes from: this process (:class:`LocalCollection`) or a Ray cluster
(:class:`RayCollection`, TorchRL's ``RayCollector``). Both hand the learner the same batch:
``(num_envs, steps_per_env)`` frames with standardised observations, collected with the current weights.

Observation standardisation differs in *where* it runs. Locally the env's ``ObservationNorm`` does it
(:func:`drone_nav.rl.ppo.make_env`). On Ray the workers' envs return raw observations and
:class:`WorkerPolicy` standardises inside the policy, so that the running statistics travel to the workers
with the weights (TorchRL broadcasts parameters *and* buffers); the learner standardises the batch it
receives with the very statistics it broadcast. The arithmetic is the same ``(obs - loc) / scale``.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import Compose, RewardSum, TransformedEnv

from drone_nav.config import ConfigError, ControllerConfig, DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import drone_config_from_dict, env_config_from_dict
from drone_nav.envs.sources import WorldSource, world_source
from drone_nav.rl import ppo
from drone_nav.world.layout import World


class LocalCollection:
    """The single-process collector of :func:`drone_nav.rl.ppo.make_collector` behind the common interface."""

    def __init__(self, world: World | WorldSource, cfg: PPOConfig, env_cfg: EnvConfig,
                 actor: nn.Module, start_iter: int, drone_cfg: DroneConfig | None = None) -> None:
        self.env = ppo.make_env(world, cfg.num_envs, env_cfg, cfg.seed, cfg.env_threads, drone_cfg)
        policy: nn.Module = actor
        restart = None
        if cfg.noise_correlation > 0:
            period = 1.0 / (drone_cfg or DroneConfig()).controller.velocity_hz
            policy = ppo.CorrelatedExploration(actor, cfg.noise_correlation, period)
            restart = policy.restart
        self.seeder = ppo.IterationSeeder(self.env, cfg.seed, start_iter, after=restart)
        self.collector = ppo.make_collector(self.env, policy, cfg, self.seeder)
        self._batches = iter(self.collector)
        self.last_timing: dict[str, float] = {}

    def set_obs_stats(self, stats: ppo.RunningStats | None) -> None:
        """Standardise the next batches' observations with ``stats`` (identity when None)."""
        ppo.set_obs_norm(self.env, stats)

    def obs_norm(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) in use, copies."""
        norm = ppo.obs_norm(self.env)
        return norm.loc.clone(), norm.scale.clone()

    def next_batch(self, iteration: int) -> TensorDictBase:
        """Iteration ``iteration``'s batch (num_envs, steps_per_env), observations standardised."""
        return next(self._batches)

    def set_flown(self, xy: np.ndarray | None) -> int:
        """Spread-out starts from the next batch on also near ``xy`` (M, 2) m (``EnvConfig.spread_flown``,
        :meth:`~drone_nav.envs.core.NavCore.set_flown`); returns the start cells added."""
        return self.env.base_env.core.set_flown(xy)

    def set_reference(self, on: bool) -> bool:
        """Switch the ``EnvConfig.spread_reference`` starts on or off (see
        :meth:`~drone_nav.envs.core.NavCore.set_reference`); returns whether they are on."""
        return self.env.base_env.core.set_reference(on)

    def shutdown(self) -> None:
        """Release the collector."""
        self.collector.shutdown()


# ---------------------------------------------------------------------------------------------- Ray
class WorkerPolicy(nn.Module):
    """What each Ray worker runs: standardisation, the actor, and bookkeeping that rides on the broadcast.

    Buffers ``obs_loc``/``obs_scale`` (the learner's running statistics) and ``version`` (the learner's
    iteration) are part of the module state, so every weight broadcast carries them. Each step writes
    ``policy_version`` and ``worker_pid`` (N, 1) next to the action, so the learner can check which weights
    and which worker process produced every frame. The root ``observation`` is left raw.
    """

    def __init__(self, actor: nn.Module, obs_dim: int, noise: ppo.CorrelatedNoise | None = None) -> None:
        super().__init__()
        self.actor = actor
        self.noise = noise
        self.register_buffer("obs_loc", torch.zeros(obs_dim))
        self.register_buffer("obs_scale", torch.ones(obs_dim))
        self.register_buffer("version", torch.zeros((), dtype=torch.int64))

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        inner = td.select("observation")
        inner.set("observation", (td.get("observation") - self.obs_loc) / self.obs_scale)
        if self.noise is None:
            self.actor(inner)
        else:
            self.noise.act(self.actor, inner)
        td.update(inner.exclude("observation"))
        shape = (*td.batch_size, 1)
        td.set("policy_version", self.version.expand(shape).clone())
        td.set("worker_pid", torch.full(shape, os.getpid(), dtype=torch.int64))
        return td


_WORKER_CLOCK: dict[str, float] = {}


def _clock_start() -> None:
    """Worker pre-collect hook: start the collection stopwatch (a process-global: one collector per actor)."""
    _WORKER_CLOCK["t0"] = time.perf_counter()


def _clock_stop(td: TensorDictBase) -> None:
    """Worker post-collect hook: stamp the batch with the worker's own collection time (s)."""
    td.set("worker_collect_s", torch.full(td.batch_size, time.perf_counter() - _WORKER_CLOCK.get("t0", math.nan)))


@dataclass(frozen=True)
class WorkerEnv:
    """Picklable env factory run inside worker ``worker``: raw observations, running returns.

    Seeds the worker's env and torch (action noise) from (seed, worker), so that workers explore
    differently and a run with the same seed and worker count repeats.
    """

    world_source: dict[str, Any]
    env: dict[str, Any]
    num_envs: int
    seed: int
    worker: int
    nthread: int = 0
    controller: dict[str, Any] | None = None
    """The run's ``ControllerConfig`` as a dict (None: the legacy envelope, see ``ControllerConfig.from_dict``)."""

    def __call__(self) -> TransformedEnv:
        from drone_nav.envs.torchrl_env import DroneNavBatchEnv

        patient_weight_sync()  # the worker's end of the weight broadcast (it connects after building its env)
        torch.set_num_threads(1)
        torch.manual_seed(ppo.iteration_seed(self.seed, self.worker, 101))
        env_cfg = env_config_from_dict(self.env)
        drone_cfg = drone_config_from_dict(self.controller)
        base = DroneNavBatchEnv(world_source(self.world_source), num_envs=self.num_envs, env_cfg=env_cfg,
                                drone_cfg=drone_cfg, nthread=self.nthread,
                                seed=ppo.iteration_seed(self.seed, self.worker, 100))
        return TransformedEnv(base, Compose(RewardSum()))


class WorkerLostError(RuntimeError):
    """A Ray worker died and the restart budget is spent (the run's last checkpoint stays valid)."""


@dataclass(frozen=True)
class RayOptions:
    """How to reach Ray and how to split the drones over workers."""

    workers: int = 2
    """Remote collectors; ``num_envs`` is split evenly over them."""
    address: str | None = None
    """Existing cluster ('auto', 'ray://host:10001', 'host:6379'); None starts a local one."""
    cpus_per_worker: int = 1
    """CPUs reserved per worker (also its MuJoCo batch threads)."""
    max_restarts: int = 2
    """Replace dead workers this many times per run before stopping with :class:`WorkerLostError`."""
    runtime_env: dict[str, Any] = field(default_factory=dict)
    """Ray runtime_env for the workers (e.g. {"working_dir": ...} on a remote cluster)."""

    def __post_init__(self) -> None:
        for f in ("workers", "cpus_per_worker"):
            v = getattr(self, f)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigError(self, f, f"must be an integer >= 1, got {v!r}")
        if not isinstance(self.max_restarts, int) or self.max_restarts < 0:
            raise ConfigError(self, "max_restarts", f"must be an integer >= 0, got {self.max_restarts!r}")


def probe_address(address: str | None, timeout: float = 5.0) -> None:
    """Fail fast (ConfigError) when nothing listens at a ``host:port`` / ``ray://host:port`` address;
    Ray itself retries for minutes. None (start a local cluster) and 'auto' are left to Ray."""
    if address is None or address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError("RayOptions", "address", f"expected 'auto', 'host:port' or 'ray://host:port', "
                          f"got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise ConfigError("RayOptions", "address", f"no Ray cluster answers at {address} ({err}); start one "
                          "with `ray start --head` or omit --ray-address for a local one") from err


WEIGHT_SYNC_TIMEOUT_S = 600.0
"""How long the learner and a Ray worker wait for each other in TorchRL's weight broadcast, s. TorchRL 0.15 waits
60 s (a module constant, no argument): on a loaded 2-core machine a worker starting up took longer
(``DistStoreError: wait timeout after 60000ms``)."""


def patient_weight_sync() -> None:
    """Give TorchRL's Ray weight broadcast :data:`WEIGHT_SYNC_TIMEOUT_S` to connect (in this process)."""
    from datetime import timedelta

    from torchrl.weight_update import _ray as ray_sync

    if isinstance(getattr(ray_sync, "_DIST_TIMEOUT", None), timedelta):  # absent in other TorchRL versions
        ray_sync._DIST_TIMEOUT = timedelta(seconds=WEIGHT_SYNC_TIMEOUT_S)


def import_ray() -> Any:
    """``ray``, or a clear error naming the optional extra."""
    try:
        import ray
    except ImportError as err:
        raise ConfigError("backend", "ray", "the Ray backend needs the optional extra: "
                          "pip install 'drone_nav[ray]'") from err
    return ray


class RayCollection:
    """PPO batches from ``opts.workers`` Ray actors, each a TorchRL Collector over its share of the drones.

    Synchronous: every iteration the learner broadcasts the weights (with the observation statistics and
    its iteration as ``version``), every worker collects ``frames_per_batch / workers`` frames, and the
    stacked result is reshaped to the local layout (num_envs, steps_per_env). A dead worker
    (``RayActorError``) is replaced by rebuilding the collector, up to ``opts.max_restarts`` times; the lost
    iteration is collected again with the same weights.
    """

    def __init__(self, world_source: dict[str, Any], env: dict[str, Any], cfg: PPOConfig, actor: nn.Module,
                 opts: RayOptions, controller: dict[str, Any] | None = None) -> None:
        self.ray = import_ray()
        patient_weight_sync()
        if cfg.num_envs % opts.workers:
            raise ConfigError("RayOptions", "workers", f"{opts.workers} workers cannot split num_envs = "
                              f"{cfg.num_envs} evenly")
        self.cfg, self.opts = cfg, opts
        self.world_source, self.env_dict, self.controller = world_source, env, controller
        noise = None
        if cfg.noise_correlation > 0:  # each worker's copy keeps its own noise (runs on across batches)
            noise = ppo.CorrelatedNoise(cfg.noise_correlation, 1.0 / ControllerConfig.from_dict(controller).velocity_hz)
        self.policy = WorkerPolicy(actor, env_config_from_dict(env).obs_dim, noise)
        self.restarts = 0
        self.last_timing: dict[str, float] = {}
        self._owns_ray = False
        if not self.ray.is_initialized():
            probe_address(opts.address)
            # address None: always a new local cluster ("local"), never a stale `ray start` one on this host.
            init: dict[str, Any] = {"address": opts.address or "local", "include_dashboard": False,
                                    "log_to_driver": False, "configure_logging": False}
            if opts.address is None:  # a local cluster: enough logical CPUs for the workers on any machine
                init["num_cpus"] = max(os.cpu_count() or 1, opts.workers * opts.cpus_per_worker)
            if opts.runtime_env:
                init["runtime_env"] = opts.runtime_env
            try:
                self.ray.init(**init)
            except Exception as err:
                raise ConfigError("RayOptions", "address", f"cannot start or reach Ray at "
                                  f"{opts.address or '(local)'}: {err}") from err
            self._owns_ray = True
        need = opts.workers * opts.cpus_per_worker
        have = self.ray.cluster_resources().get("CPU", 0.0)
        if have < need:
            raise ConfigError("RayOptions", "workers", f"{opts.workers} workers x {opts.cpus_per_worker} CPUs "
                              f"need {need} CPUs; the cluster has {have:g}")
        self._start()

    def _start(self) -> None:
        from torchrl.collectors.distributed import RayCollector

        w, cfg = self.opts.workers, self.cfg
        nthread = self.opts.cpus_per_worker if self.opts.cpus_per_worker > 1 else 0
        envs = [WorkerEnv(self.world_source, self.env_dict, cfg.num_envs // w, cfg.seed + 1000 * self.restarts, i,
                          nthread, self.controller) for i in range(w)]
        kwargs = [{"reset_at_each_iter": True, "trust_policy": True, "auto_register_policy_transforms": False,
                   "pre_collect_hook": _clock_start, "post_collect_hook": _clock_stop} for _ in range(w)]
        remote = {"num_cpus": self.opts.cpus_per_worker, "num_gpus": None, "memory": None}
        self.collector = RayCollector(envs, self.policy, frames_per_batch=cfg.frames_per_batch,
                                      total_frames=2**62, sync=True, collector_class="single",
                                      collector_kwargs=kwargs, remote_configs=remote, num_collectors=w,
                                      reset_at_each_iter=True, trust_policy=True, update_after_each_batch=False)
        self._batches = iter(self.collector)

    def set_obs_stats(self, stats: ppo.RunningStats | None) -> None:
        """Standardise with ``stats`` from the next broadcast on (identity when None)."""
        ppo.write_obs_stats(self.policy.obs_loc, self.policy.obs_scale, stats)

    def obs_norm(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) in use, copies."""
        return self.policy.obs_loc.clone(), self.policy.obs_scale.clone()

    def next_batch(self, iteration: int) -> TensorDictBase:
        """Broadcast, collect on every worker, standardise; replaces dead workers (see the class doc)."""
        self.policy.version.fill_(iteration)
        while True:
            try:
                t0 = time.perf_counter()
                self.collector.update_policy_weights_()
                t1 = time.perf_counter()
                data = next(self._batches)  # (workers, num_envs / workers, steps)
                t2 = time.perf_counter()
                break
            except self.ray.exceptions.RayActorError as err:
                self._replace_workers(err)
        data = data.reshape(self.cfg.num_envs, -1)
        for key in ("observation", ("next", "observation")):
            data.set(key, (data.get(key) - self.policy.obs_loc) / self.policy.obs_scale)
        worker_s = data["worker_collect_s"][:, 0].reshape(self.opts.workers, -1)[:, 0]
        slowest = float(worker_s.max())  # the batch is ready when the slowest worker is
        self.last_timing = {"broadcast_s": t1 - t0, "collect_s": t2 - t1, "worker_collect_s": slowest,
                            "transfer_s": max(0.0, (t2 - t1) - slowest)}
        return data

    def _replace_workers(self, err: Exception) -> None:
        self.restarts += 1
        if self.restarts > self.opts.max_restarts:
            raise WorkerLostError(f"a Ray worker died ({type(err).__name__}: {str(err).splitlines()[0]}) and "
                             f"{self.opts.max_restarts} replacements are spent") from err
        print(f"drone_nav: a Ray worker died ({type(err).__name__}); replacing the workers "
              f"({self.restarts}/{self.opts.max_restarts}) and collecting the iteration again", flush=True)
        self._shutdown_collector()
        self._start()

    def _shutdown_collector(self) -> None:
        with contextlib.suppress(Exception):  # a collector with dead actors may fail to stop cleanly
            self.collector.shutdown(shutdown_ray=False)

    def worker_actors(self) -> list[Any]:
        """The remote collector actors (for tests and diagnostics)."""
        return list(self.collector.remote_collectors)

    def shutdown(self) -> None:
        """Stop the workers; stop Ray too if this object started it."""
        self._shutdown_collector()
        if self._owns_ray and self.ray.is_initialized():
            self.ray.shutdown()
