"""The PPO loop, top to bottom like CleanRL's ``ppo_continuous_action.py``.

:func:`train` builds the pieces (evaluation env, :class:`Learner`, collection, run directory), runs DAgger
first when the config has an ``imitation`` table, then per iteration:

1. :func:`collect` -- every drone restarts (reseeded from (seed, iteration)) and flies ``steps_per_env`` steps;
2. :func:`compute_advantages` -- GAE (lambda = 1: the paper's rewards-to-go minus V);
3. :func:`update` -- ``epochs`` passes of minibatches of the clipped PPO loss, then the observation statistics;
4. :func:`log_row` -- finished episodes, reward terms, losses, timings -> one row of metrics.csv;
5. :func:`~drone_nav.rl.evaluate.timed_evaluate` -- every ``eval_every`` iterations, the deterministic policy on
   fixed episodes (those but the run's last in a worker process beside the next collection,
   :mod:`drone_nav.rl.evalproc`);
6. :func:`checkpoint` -- ``latest.pt`` every iteration, ``best.pt`` on a better evaluation.

Each iteration's randomness is derived from (seed, iteration), so a run resumed from a checkpoint replays
exactly what an uninterrupted run does. Run files are :mod:`drone_nav.rl.run`'s business.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
import sys
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, ReplayBuffer
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from tqdm import tqdm

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig
from drone_nav.config.expert import ImitationConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import drone_config_from_dict, env_config_from_dict
from drone_nav.envs.core import NavCore
from drone_nav.envs.sources import MixedWorlds
from drone_nav.rl import ppo
from drone_nav.rl.checkpoint import fits, load_checkpoint, world_description
from drone_nav.rl.collection import LocalCollection, RayCollection, RayOptions, WorkerLostError
from drone_nav.rl.evalproc import EvalProcess
from drone_nav.rl.evaluate import EvalResult, timed_evaluate
from drone_nav.rl.models import make_actor, make_critic, mean_net
from drone_nav.rl.policy import PolicyPilot
from drone_nav.rl.run import RunDir
from drone_nav.world import default_world, widest_slack
from drone_nav.world.layout import World


class TrainingStoppedError(RuntimeError):
    """The run cannot go on (e.g. Ray workers lost); checkpoints/latest.pt holds every finished iteration."""


@dataclass(frozen=True)
class LoopOptions:
    """How one invocation runs (not part of the run config: a resumed run may change them)."""

    progress: bool = True
    """Show the tqdm progress bar."""
    stop_after: int | None = None
    """Stop after this many iterations of this invocation."""
    target_success: float | None = None
    """Stop once the deterministic evaluation success rate reaches this fraction."""
    stop_at_solve: bool = False
    """Stop at the first evaluation at ``PPOConfig.solve_success`` (the route check's phases,
    :mod:`drone_nav.rl.routecheck`); a resume goes on from there exactly."""
    init_from: Path | None = None
    """A new run starts from this checkpoint's actor, critic and observation statistics."""
    ray: RayOptions | None = None
    """Collect on Ray workers (None: in this process)."""
    background_eval: Literal["auto", "on", "off"] = "auto"
    """Fly each evaluation but the run's last in a worker process beside the next collection (the same figures
    as in turn): 'auto' does so for evaluations of at least :data:`BACKGROUND_EVAL_FRAMES` env steps."""
    backend: dict[str, Any] = field(default_factory=lambda: {"kind": "local"})
    """The backend as written into config.json and the summary."""


@dataclass
class Learner:
    """The PPO pieces: actor, critic, GAE, the clipped loss, one Adam, the batch buffer, observation stats."""

    actor: torch.nn.Module
    critic: torch.nn.Module
    advantage: GAE
    loss_fn: ClipPPOLoss
    optimizer: torch.optim.Adam
    buffer: ReplayBuffer
    stats: ppo.RunningStats | None
    anchor: torch.nn.Module | None = None
    """A frozen copy of the actor's mean network as PPO began (``PPOConfig.anchor_coef`` > 0), else None."""


def set_anchor(learner: Learner, state: dict[str, torch.Tensor] | None = None) -> None:
    """Freeze a copy of the actor's mean network as the anchor (``state``: a checkpoint's anchor instead)."""
    anchor = copy.deepcopy(mean_net(learner.actor))
    if state is not None:
        anchor.load_state_dict(state)
    learner.anchor = anchor.requires_grad_(False)


@dataclass
class History:
    """What the run has done so far (saved in every checkpoint)."""

    iteration: int = 0
    frames: int = 0
    wall: float = 0.0
    """Seconds of collection and update so far (and of DAgger)."""
    returns: list[float] = field(default_factory=list)
    """Every finished training episode's return, in order."""
    best_success: float = -1.0
    best_time: float = math.inf
    """Time to goal (s) of the best evaluation: the tie-break of best.pt at equal success."""
    solved_s: float | None = None
    """Wall time (s) at which the evaluation first reached the target success."""
    solved_frames: int | None = None
    """Frames at the first evaluation with success >= ``PPOConfig.solve_success`` (``frames_after_solve``)."""
    flown: list[tuple[int, np.ndarray]] = field(default_factory=list)
    """``EnvConfig.spread_flown``: (iteration, failed flights' points (M, 2) m) of the evaluations after that
    iteration, from the one the next batch starts from (:func:`flown_for`) on."""
    practice_from: int | None = None
    """``PPOConfig.practice_shrink``: the first iteration that flies the practice map (None: not (yet) practising)."""
    practice_until: int | None = None
    """``PPOConfig.practice_shrink``: the first iteration after the practice that flies the map itself again (None:
    practising, or no practice)."""


FLOWN_LAG = 2
"""Iterations from an evaluation to the first batch whose spread-out starts use its failed flights: the
evaluation after iteration k flies beside collection k + 1, so batch k + 2 is the first that can (the same
whether it flies there or in turn)."""


def flown_for(hist: History, it: int) -> np.ndarray | None:
    """The failed flights batch ``it`` starts near (:data:`FLOWN_LAG`), or None before the first; older
    entries of ``hist.flown`` are dropped."""
    ready = [k for k, (done, _) in enumerate(hist.flown) if done <= it - FLOWN_LAG]
    if not ready:
        return None
    del hist.flown[:ready[-1]]
    return hist.flown[0][1]


def practice_world(cfg: PPOConfig, world: World | MixedWorlds, config: dict[str, Any], opts: LoopOptions,
                   footprint: float) -> tuple[World | None, float | None]:
    """The map to practise on (``PPOConfig.practice_shrink``: ``world`` with thinner cylinders), or None where there is
    no practice, where the map's widest way leaves the drone's ``footprint`` (m) at least ``practice_below_slack`` a
    side, or on Ray workers (with a warning: they collect on the map itself); and that slack (m; None when not
    measured).

    Raises:
        ConfigError: practice over sampled worlds or after DAgger (refused before the run directory appears).
    """
    if cfg.practice_shrink <= 0:
        return None, None
    if not isinstance(world, World):
        raise ConfigError(cfg, "practice_shrink", "practising on thinner posts needs one static world (this run "
                          "samples its worlds from a source); set it to 0")
    if "imitation" in config:
        raise ConfigError(cfg, "practice_shrink", "practising on thinner posts is for PPO from scratch, not after "
                          "DAgger; set it to 0")
    slack = None if cfg.practice_below_slack is None else widest_slack(world, footprint)
    if slack is not None and slack >= cfg.practice_below_slack:
        return None, slack
    if opts.ray is not None:
        warnings.warn("PPOConfig.practice_shrink is not applied on Ray workers: they collect on the map itself "
                      "(collect in this process to practise it with thinner posts first)", stacklevel=2)
        return None, slack
    return world.shrunk(cfg.practice_shrink), slack


def practice_notice(cfg: PPOConfig, slack: float | None) -> str:
    """The line a run with a practice map shows when it starts (``slack``: the map's widest way's, m, or None)."""
    room = ("the map's widest way was not measured" if slack is None
            else f"the map's widest way leaves {slack:.2f} m a side")
    gate = "" if cfg.practice_below_slack is None else f", under practice_below_slack = {cfg.practice_below_slack} m"
    when = ("from the start" if cfg.practice_after == 0
            else f"from {cfg.practice_after} frames on if it is not solved by then")
    return (f"practice: {room}{gate}; it is flown with its posts {cfg.practice_shrink} m thinner {when}, until that "
            f"practice map is solved or for {cfg.practice_frames} frames (the progress bar shows map=practice)")


def bar_postfix(row: dict[str, Any], ev: EvalResult | None, practised: bool) -> dict[str, str]:
    """What the progress bar shows after an iteration: return, training success and collisions, the evaluation's
    success (or -), and map=practice while the evaluations fly the practice map."""
    return {"ret": f"{row['return_mean']:.2f}", "succ": f"{row['success']:.2f}", "coll": f"{row['collision']:.2f}",
            "eval": f"{ev.success:.2f}" if ev else "-", **({"map": "practice"} if practised else {})}


def make_learner(cfg: PPOConfig, obs_dim: int) -> Learner:
    """Actor and critic initialised from torch's generator (seed it first), and the PPO machinery."""
    actor = make_actor(cfg, obs_dim, Bounded(low=-1.0, high=1.0, shape=(cfg.num_envs, 2), dtype=torch.float32))
    critic = make_critic(cfg, obs_dim)
    advantage = ppo.make_advantage(cfg, critic)
    loss_fn = ppo.make_loss(cfg, actor, critic)
    return Learner(actor, critic, advantage, loss_fn, ppo.make_optimizer(cfg, loss_fn), ppo.make_buffer(cfg),
                   ppo.RunningStats(obs_dim, std_floor=cfg.obs_std_floor) if cfg.normalize_obs else None)


def train(config: dict[str, Any], world: World | MixedWorlds, run: RunDir, ckpt: dict[str, Any] | None = None,
          opts: LoopOptions = LoopOptions()) -> dict[str, Any]:
    """Run (``ckpt`` None) or resume one training run of the resolved ``config`` on ``world``; returns a summary
    (frames, time, best and last evaluation). ``config`` gains ``init_from``/``critic_warmup`` where they apply."""
    cfg, env_cfg = PPOConfig.from_dict(config["ppo"]), env_config_from_dict(config["env"])
    shown = world if isinstance(world, World) else default_world()  # the world a checkpoint describes
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    # A config without a controller table predates the agile envelope: its drone keeps the legacy limits.
    drone_cfg = drone_config_from_dict(config.get("controller"))
    # Evaluation draws from the whole count range whatever the curriculum's state: the same worlds each time.
    judged = dataclasses.replace(world, levels=0) if isinstance(world, MixedWorlds) else world
    eval_core = NavCore(judged, cfg.eval_episodes, env_cfg=env_cfg.for_evaluation(), drone_cfg=drone_cfg,
                        nthread=cfg.env_threads, seed=cfg.eval_seed)
    learner = make_learner(cfg, env_cfg.obs_dim)
    hist = History()
    if ckpt is None and opts.init_from is not None:
        warm = warm_start(opts.init_from, learner)
        if warm is not None:  # a DAgger student keeps the standardisation it was fit under, V is fitted first
            config["freeze_obs_stats"] = True
            config["critic_warmup"] = warm
    if ckpt is not None:
        hist = restore(run.checkpoints / "latest.pt", ckpt, learner)
        if cfg.anchor_coef > 0 and "anchor" in ckpt:  # a resumed run keeps the anchor it started PPO with
            set_anchor(learner, ckpt["anchor"])
        elif cfg.anchor_coef > 0 and hist.iteration > 0:
            raise ConfigError(cfg, "anchor_coef", "the resumed checkpoint has no anchor (its PPO ran without one)")
    if env_cfg.spread_flown and not isinstance(world, World):
        raise ConfigError(env_cfg, "spread_flown", "starts near the failed evaluation flights need one static "
                          "world (this run samples its worlds from a source); set it false")
    if env_cfg.spread_reference > 0 and not isinstance(world, World):
        raise ConfigError(env_cfg, "spread_reference", "starts from the fast flight need one static world (this run "
                          "samples its worlds from a source, and each would need its own plan); set it to 0")
    # PPOConfig.practice_shrink: the thinner posts (or None), and the widest way's slack a side (m) that chose them.
    practice, slack = practice_world(cfg, world, config, opts, drone_cfg.airframe.footprint_radius)
    flown_on = env_cfg.spread_flown and opts.ray is None
    if env_cfg.spread_flown and not flown_on:
        warnings.warn("EnvConfig.spread_flown is not applied on Ray workers: their spread-out starts lie along the "
                      "planner's way alone (collect in this process for starts near the failed flights too)",
                      stacklevel=2)
    # EnvConfig.spread_reference_after_solve: the fast flight's starts come on once solved (in the loop below).
    reference_later = env_cfg.spread_reference > 0 and env_cfg.spread_reference_after_solve
    if reference_later and opts.ray is not None:
        warnings.warn("EnvConfig.spread_reference_after_solve is not applied on Ray workers: they never switch the "
                      "starts from the fast flight on (set spread_reference_after_solve false to have them from the "
                      "start)", stacklevel=2)
        reference_later = False

    def practising(it: int) -> bool:
        """Whether batch ``it`` (and its evaluation, but the run's last) flies the practice map."""
        return (practice is not None and hist.practice_from is not None and hist.practice_from <= it
                and (hist.practice_until is None or it < hist.practice_until))

    def plan_practice(it: int) -> None:
        """Before batch ``it``: start or end the practice (``PPOConfig.practice_after``, ``practice_frames``)."""
        if practice is None:
            return
        # Not solved by practice_after frames (judged by the evaluations FLOWN_LAG iterations back, as the flights,
        # so that a run evaluating in turn and one evaluating beside the collection decide alike): practise from
        # this batch on, until the practice map is solved or for practice_frames at most.
        known = (it - FLOWN_LAG + 1) * cfg.frames_per_batch  # the frames of the last evaluation known either way
        if (hist.practice_from is None and it * cfg.frames_per_batch >= cfg.practice_after
                and (hist.solved_frames is None or hist.solved_frames > known)):
            hist.practice_from = it
        if (hist.practice_from is not None and hist.practice_until is None
                and (it - hist.practice_from) * cfg.frames_per_batch >= cfg.practice_frames):
            hist.practice_until = it  # practised long enough: the map itself from this batch on

    @functools.cache
    def practice_eval() -> NavCore:
        """The practice map's evaluation env, built when first needed."""
        return NavCore(practice, cfg.eval_episodes, env_cfg=env_cfg.for_evaluation(), drone_cfg=drone_cfg,
                       nthread=cfg.env_threads, seed=cfg.eval_seed)

    def eval_env(practised: bool) -> NavCore:
        return practice_eval() if practised else eval_core

    plan_practice(hist.iteration)
    on_practice = practising(hist.iteration)  # the map the collection and the evaluation worker fly now
    if opts.ray is not None:
        collection: LocalCollection | RayCollection = RayCollection(
            config["world_source"], config["env"], cfg, learner.actor, opts.ray, config.get("controller"))
    else:
        collection = LocalCollection(practice if on_practice else world, cfg, env_cfg, learner.actor, hist.iteration,
                                     drone_cfg)
    collection.set_obs_stats(learner.stats)
    # Only now, with everything built and checked, does the run directory appear.
    run.open({**config, "world": world_description(shown), "backend": opts.backend}, hist.iteration)
    if ckpt is not None:
        torch.set_rng_state(ckpt["rng"])  # (each iteration reseeds from (seed, iteration) anyway)

    def state(it: int, rng: torch.Tensor | None = None) -> dict[str, Any]:
        return checkpoint_state(config, shown, learner, hist, it, rng)

    # Evaluations but the run's last fly in a worker process beside the next collection (started now, so that
    # its start-up overlaps DAgger or the first collection); an iteration is logged and checkpointed once its
    # evaluation is back, before the next update. The figures are those of flying it in turn.
    worker = EvalProcess(practice if on_practice else judged, cfg, env_cfg, drone_cfg) if background_eval(
        opts, cfg, env_cfg) else None
    # (iteration, its row, the evaluation flying, torch's generator state then, whether it flies the practice map)
    pending: tuple[int, dict[str, Any], Future[tuple[EvalResult, float]], torch.Tensor, bool] | None = None

    dagger_summary: dict[str, Any] | None = None
    if "imitation" in config and ckpt is None:
        from drone_nav.rl.imitation import dagger_phase

        dagger_summary = dagger_phase(run, world, env_cfg, cfg, config["imitation"], learner.actor, learner.stats,
                                      eval_core, opts.progress, collection, state, hist)

    if cfg.anchor_coef > 0 and learner.anchor is None:  # the policy PPO starts from (DAgger's, --init-from's)
        set_anchor(learner)
    warmup = int(config.get("critic_warmup", 0))  # PPO iterations that train only the critic (after DAgger)
    freeze_stats = bool(config.get("freeze_obs_stats"))
    start, last, last_eval = hist.iteration, hist.iteration, None
    bar = tqdm(total=cfg.planned_iterations(hist.solved_frames) * cfg.frames_per_batch, initial=hist.frames,
               unit="frame", unit_scale=True, dynamic_ncols=True, disable=not opts.progress)
    if practice is not None and opts.progress and hist.practice_until is None:
        bar.write(practice_notice(cfg, slack), file=sys.stderr)

    def finish(it: int, row: dict[str, Any], ev: EvalResult | None, rng: torch.Tensor | None = None,
               practised: bool = False) -> bool:
        """Log and checkpoint iteration ``it`` (with its evaluation, if any, of the practice map when ``practised``);
        True when the run should stop."""
        nonlocal last, last_eval
        if ev is not None:
            last_eval = ev
            row.update(eval_success=ev.success, eval_collision=ev.collision, eval_timeout=ev.timeout,
                       eval_return=ev.mean_return, eval_time_to_goal=ev.mean_time_to_goal,
                       eval_out_of_bounds=ev.out_of_bounds)
            if flown_on:
                hist.flown.append((it, ev.failed_xy))
            if practised:  # solved: the map itself from the batch FLOWN_LAG iterations on (as the flights)
                if hist.practice_until is None and ev.success >= cfg.solve_success:
                    hist.practice_until = it + FLOWN_LAG
            else:
                if opts.target_success is not None and hist.solved_s is None and ev.success >= opts.target_success:
                    hist.solved_s = hist.wall
                if hist.solved_frames is None and ev.success >= cfg.solve_success:
                    hist.solved_frames = int(row["frames"])
                    bar.total = cfg.planned_iterations(hist.solved_frames) * cfg.frames_per_batch  # may be sooner
        run.log(row, hist.frames)
        bar.update(cfg.frames_per_batch)
        bar.set_postfix(bar_postfix(row, ev, practised), refresh=False)
        last = it + 1
        checkpoint(run, hist, ev, lambda: state(it + 1, rng), best=not practised)
        return ((opts.stop_after is not None and last - start >= opts.stop_after)
                or (opts.target_success is not None and hist.solved_s is not None)
                or (opts.stop_at_solve and hist.solved_frames is not None))

    def finish_pending() -> bool:
        """Finish the iteration whose evaluation is flying in the worker, if any (waits for it)."""
        nonlocal pending, worker
        if pending is None:
            return False
        it_done, row_done, future, rng, practised = pending
        pending = None
        try:
            ev, row_done["eval_s"] = future.result()
        except BrokenProcessPool as err:  # the worker died: fly it here (the weights have not moved since)
            warnings.warn(f"evaluation worker lost ({err}); evaluating in this process from now on", stacklevel=2)
            worker = None
            loc, scale = collection.obs_norm()
            pilot = PolicyPilot(learner.actor, loc, scale, env_cfg, cfg)
            ev, row_done["eval_s"] = timed_evaluate(eval_env(practised), pilot, cfg.eval_seed)
        return finish(it_done, row_done, ev, rng, practised)

    flown: np.ndarray | None = None  # the failed flights the collection starts near (spread_flown)
    flown_cells = 0
    reference_on, reference_row = False, None  # spread_reference_after_solve: switched on, and the row that says so
    it = start - 1
    while (it := it + 1) < cfg.planned_iterations(hist.solved_frames):  # frames_after_solve: may stop sooner
        plan_practice(it)
        if on_practice != practising(it):  # from the map to the practice map or back: rebuild what flies it
            if finish_pending():  # an evaluation still flying on the other map keeps its label (as in turn)
                break
            on_practice = not on_practice
            flies = practice if on_practice else world
            collection.shutdown()
            collection = LocalCollection(flies, cfg, env_cfg, learner.actor, it, drone_cfg)
            collection.set_obs_stats(learner.stats)
            flown = None  # the new collection has no starts near failed flights yet
            if reference_on:
                collection.set_reference(True)
            if worker is not None:
                worker.shutdown()
                worker = EvalProcess(flies, cfg, env_cfg, drone_cfg)  # (practice needs a static world: judged is it)
        if flown_on and (now := flown_for(hist, it)) is not flown:
            flown = now
            flown_cells = collection.set_flown(flown)
        # As the flights: from the batch FLOWN_LAG iterations after the solving one, whether its evaluation flew in
        # turn or beside the next collection, and on resuming (the same batches either way).
        if (reference_later and not reference_on and hist.solved_frames is not None
                and it - FLOWN_LAG >= hist.solved_frames // cfg.frames_per_batch - 1):
            reference_on = True
            reference_row = float(collection.set_reference(True))  # type: ignore[union-attr]
        t0 = time.perf_counter()
        data = collect(collection, it, run, hist, bar, before_stop=finish_pending)
        t_collect = time.perf_counter() - t0
        if finish_pending():  # the previous iteration's evaluation reached the target: this batch goes unused
            break
        t1 = time.perf_counter()
        compute_advantages(learner, data)
        losses = update(learner, cfg, data, it, critic_only=it < warmup)
        if learner.stats is not None and not freeze_stats:
            refresh_obs_stats(learner.stats, collection, data)
        t_update = time.perf_counter() - t1
        hist.frames += cfg.frames_per_batch
        hist.wall += t_collect + t_update
        row = log_row(it, cfg, data, losses, learner, collection, hist, t_collect, t_update)
        if flown_on:
            row["flown_cells"] = flown_cells
        if reference_row is not None:
            row["reference_starts"], reference_row = reference_row, None
        if practice is not None:
            row["practice"] = 1.0 if practising(it) else 0.0

        run_end = it == cfg.planned_iterations(hist.solved_frames) - 1
        final = run_end or (opts.stop_after is not None and it + 1 - start >= opts.stop_after)
        ev, practised = None, False
        if final or (cfg.eval_every and (it + 1) % cfg.eval_every == 0):
            loc, scale = collection.obs_norm()
            if worker is not None and not final:
                pending = (it, row, worker.submit(learner.actor, loc, scale), torch.get_rng_state(), on_practice)
                continue
            practised = on_practice and not run_end  # the run's last evaluation flies the map itself
            if on_practice and run_end:
                row["practice"] = 0.0  # (the column tells which map a row's evaluation flew)
            ev, row["eval_s"] = timed_evaluate(eval_env(practised),
                                                 PolicyPilot(learner.actor, loc, scale, env_cfg, cfg), cfg.eval_seed)
        if finish(it, row, ev, practised=practised):
            break
    finish_pending()
    if worker is not None:
        worker.shutdown()

    bar.close()
    collection.shutdown()
    run.close()
    run.plot(hist.returns)
    ppo_wall = hist.wall - (dagger_summary or {}).get("time_s", 0.0)
    return {"run_dir": str(run.path), "iterations": last, "frames": hist.frames, "time_s": hist.wall,
            "fps": hist.frames / ppo_wall if ppo_wall > 0 else float("nan"),  # PPO frames over PPO time
            "best_success": hist.best_success, "solved_s": hist.solved_s, "solved_frames": hist.solved_frames,
            **({"practice_frames": 0 if practice is None or hist.practice_from is None else
                (min(hist.practice_until or last, last) - hist.practice_from) * cfg.frames_per_batch,
                "widest_slack_m": slack} if cfg.practice_shrink > 0 else {}),
            "last_eval": last_eval.to_dict() if last_eval else None, "backend": opts.backend,
            **({"dagger": dagger_summary} if dagger_summary else {})}


# ---------------------------------------------------------------------------------------------- the phases
def collect(collection: LocalCollection | RayCollection, it: int, run: RunDir, hist: History, bar: tqdm,
            before_stop: Callable[[], object] = lambda: None) -> TensorDictBase:
    """Iteration ``it``'s batch (num_envs, steps_per_env), observations standardised.

    Raises:
        TrainingStoppedError: the Ray workers are lost for good; the run is closed and stays resumable.
    """
    try:
        return collection.next_batch(it)
    except WorkerLostError as err:
        before_stop()  # the previous iteration, if its evaluation was still flying, is logged and saved first
        bar.close()
        collection.shutdown()
        run.close()
        raise TrainingStoppedError(f"{err}. Nothing is lost: {run.checkpoints / 'latest.pt'} holds the "
                                   f"first {it} iterations ({hist.frames} frames); continue with "
                                   f"python -m drone_nav.train --resume {run.path}") from err


def compute_advantages(learner: Learner, data: TensorDictBase) -> None:
    """GAE advantages and value targets, written into ``data``."""
    with torch.no_grad():
        learner.advantage(data)


def update(learner: Learner, cfg: PPOConfig, data: TensorDictBase, it: int,
           critic_only: bool = False) -> dict[str, list[float]]:
    """``epochs`` passes of minibatches over the batch (only the critic's loss while ``critic_only``: after
    DAgger, V is fitted to the imitated policy before it moves); returns each minibatch's loss terms."""
    if cfg.anneal_lr:
        for g in learner.optimizer.param_groups:
            g["lr"] = cfg.lr * (1.0 - it / cfg.iterations)
    learner.buffer.empty()
    # Only what the loss reads goes into the buffer: each minibatch gathers every key it holds.
    keys = [*learner.loss_fn.in_keys, "advantage", "value_target", "state_value"]
    with ppo.quiet_logger("torchrl"):  # the lazy storage's "Initialized LazyTensorStorage" line, not ours to print
        learner.buffer.extend(data.select(*keys, strict=False).reshape(-1))
    logs: dict[str, list[float]] = {"loss_objective": [], "loss_critic": [], "loss_entropy": [], "entropy": []}
    if learner.anchor is not None:
        logs["loss_anchor"] = []
    for _ in range(cfg.epochs * cfg.minibatches):
        mb = learner.buffer.sample()
        out = learner.loss_fn(mb)
        if critic_only:
            loss = out["loss_critic"]
        else:
            loss = out["loss_objective"] + out["loss_critic"]
            if "loss_entropy" in out.keys():  # noqa: SIM118 -- TensorDict membership
                loss = loss + out["loss_entropy"]
            if learner.anchor is not None:
                obs = mb["observation"]
                out["loss_anchor"] = (mean_net(learner.actor)(obs) - learner.anchor(obs)).square().mean()
                loss = loss + cfg.anchor_coef * out["loss_anchor"]
        learner.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if math.isfinite(cfg.max_grad_norm):
            torch.nn.utils.clip_grad_norm_(learner.loss_fn.parameters(), cfg.max_grad_norm)
        learner.optimizer.step()
        for k in logs:
            if k in out.keys():  # noqa: SIM118
                logs[k].append(float(out[k].detach()))
    return logs


def refresh_obs_stats(stats: ppo.RunningStats, collection: LocalCollection | RayCollection,
                      data: TensorDictBase) -> None:
    """Merge the batch's raw observations into the running statistics, used from the next collection on."""
    loc, scale = collection.obs_norm()
    stats.update(data["observation"].double() * scale.double() + loc.double())
    collection.set_obs_stats(stats)


def _mean(x: torch.Tensor) -> float:
    return float(x.float().mean()) if x.numel() else float("nan")


def log_row(it: int, cfg: PPOConfig, data: TensorDictBase, losses: dict[str, list[float]], learner: Learner,
            collection: LocalCollection | RayCollection, hist: History, t_collect: float,
            t_update: float) -> dict[str, Any]:
    """One row of metrics.csv: the batch's finished episodes (their returns join ``hist.returns``, in order of
    completion), outcome fractions, reward terms, losses, timings."""
    flat = ppo.flat_time_major(data)
    done = flat["next", "done"].reshape(-1)
    ep_ret = flat["next", "episode_reward"].reshape(-1)[done]
    ep_out = flat["next", "outcome"].reshape(-1)[done]
    ep_cyl = flat["next", "world_cylinders"].reshape(-1)[done].double()
    hist.returns.extend(ep_ret.tolist())
    row: dict[str, Any] = {
        "iteration": it, "frames": hist.frames, "time_s": round(hist.wall, 3),
        "fps": round(cfg.frames_per_batch / (t_collect + t_update), 1), "collect_s": round(t_collect, 3),
        "update_s": round(t_update, 3), "episodes": int(done.sum()), "return_mean": _mean(ep_ret),
        "success": _mean(ep_out == task.ARRIVED), "collision": _mean(ep_out == task.COLLISION),
        "out_of_bounds": _mean(ep_out == task.OUT_OF_BOUNDS), "timeout": _mean(ep_out == task.TIMEOUT),
        "world_cylinders": _mean(ep_cyl),
        **{k: (float(np.mean(v)) if v else float("nan")) for k, v in losses.items()},
        "lr": learner.optimizer.param_groups[0]["lr"], "action_std": float(data["scale"].mean()),
        **{f"reward/{k}": _mean(flat["next", "reward_terms", k]) for k in task.REWARD_TERMS},
        **{k: round(v, 4) for k, v in collection.last_timing.items()
           if k in ("broadcast_s", "transfer_s", "worker_collect_s")},
    }
    if "policy_version" in data.keys():  # noqa: SIM118 -- Ray: which weights collected this batch
        row["policy_lag"] = int(it - data["policy_version"].min())
    return row


BACKGROUND_EVAL_FRAMES = 10_000
"""An evaluation of at least this many env steps (``eval_episodes`` x ``max_episode_steps``) is worth its own
process on a machine with two or more cores (the worker costs a few seconds to start and ~0.3 GB)."""


def background_eval(opts: LoopOptions, cfg: PPOConfig, env_cfg: EnvConfig) -> bool:
    """Whether evaluations fly in a worker process (:attr:`LoopOptions.background_eval`; 'auto' by size)."""
    if opts.background_eval != "auto":
        return opts.background_eval == "on"
    return (os.cpu_count() or 1) >= 2 and cfg.eval_episodes * env_cfg.max_episode_steps >= BACKGROUND_EVAL_FRAMES


def checkpoint(run: RunDir, hist: History, ev: EvalResult | None, state: Callable[[], dict[str, Any]],
               best: bool = True) -> None:
    """``best.pt`` on a new best evaluation (success, then time to goal; not when ``best`` is false: a practice
    map's), then ``latest.pt`` (``state()`` builds the checkpoint dict); the reward curve is redrawn after each
    evaluation."""
    t_goal = ev.mean_time_to_goal if ev is not None and math.isfinite(ev.mean_time_to_goal) else math.inf
    if best and ev is not None and (ev.success > hist.best_success or (ev.success == hist.best_success
                                                                       and t_goal < hist.best_time)):
        hist.best_success, hist.best_time = ev.success, t_goal
        run.save("best.pt", state())
    run.save("latest.pt", state())
    if ev is not None:
        run.plot(hist.returns)


# ---------------------------------------------------------------------------------------------- state
def checkpoint_state(config: dict[str, Any], shown: World, learner: Learner, hist: History,
                     iteration: int, rng: torch.Tensor | None = None) -> dict[str, Any]:
    """The checkpoint dict (:mod:`drone_nav.rl.checkpoint`) after ``iteration`` iterations; ``rng`` is torch's
    generator state at that iteration's end (default: now)."""
    return {"config": config, "world": world_description(shown), "iteration": iteration, "frames": hist.frames,
            "wall_time": hist.wall, "actor": learner.actor.state_dict(), "critic": learner.critic.state_dict(),
            "optimizer": learner.optimizer.state_dict(),
            "obs_stats": learner.stats.state_dict() if learner.stats else {},
            "rng": torch.get_rng_state() if rng is None else rng,
            **({"anchor": learner.anchor.state_dict()} if learner.anchor is not None else {}),
            "history": {"returns": torch.tensor(hist.returns, dtype=torch.float64),
                        "best_success": hist.best_success, "best_time": hist.best_time, "solved_s": hist.solved_s,
                        "solved_frames": hist.solved_frames, "practice_from": hist.practice_from,
                        "practice_until": hist.practice_until,
                        "flown": [(k, torch.as_tensor(xy, dtype=torch.float64)) for k, xy in hist.flown]}}


def restore(path: Path, ckpt: dict[str, Any], learner: Learner) -> History:
    """Load a resumed run's networks, optimiser and statistics; returns its history."""
    with fits(path):
        learner.actor.load_state_dict(ckpt["actor"])
        learner.critic.load_state_dict(ckpt["critic"])
        learner.optimizer.load_state_dict(ckpt["optimizer"])
        if learner.stats is not None:
            learner.stats.load_state_dict(ckpt["obs_stats"])
        hist = ckpt["history"]
        return History(iteration=int(ckpt["iteration"]), frames=int(ckpt["frames"]), wall=float(ckpt["wall_time"]),
                       returns=hist["returns"].tolist(), best_success=float(hist["best_success"]),
                       best_time=float(hist.get("best_time", math.inf)), solved_s=hist.get("solved_s"),
                       solved_frames=hist.get("solved_frames"), practice_from=hist.get("practice_from"),
                       practice_until=hist.get("practice_until"),
                       flown=[(int(k), xy.numpy()) for k, xy in hist.get("flown", [])])


def warm_start(path: Path, learner: Learner) -> int | None:
    """Load a checkpoint's networks and statistics (``--init-from``). For a DAgger student (frozen observation
    statistics) returns the critic warm-up its own run used (PPO iterations fitting only V), else None.

    Raises:
        ConfigError: the checkpoint's networks do not fit this config (naming ``TrainArgs.init_from``).
    """
    src = load_checkpoint(path)
    try:
        learner.actor.load_state_dict(src["actor"])
        learner.critic.load_state_dict(src["critic"])
    except RuntimeError as err:
        raise ConfigError("TrainArgs", "init_from", f"{path}: its networks do not fit this config "
                          f"(observation size or hidden layers differ): {str(err).splitlines()[0]}") from err
    if learner.stats is not None and src.get("obs_stats"):
        learner.stats.load_state_dict(src["obs_stats"])
    if not (src["config"].get("freeze_obs_stats") or "imitation" in src["config"]):
        return None
    return int(src["config"].get("critic_warmup", ImitationConfig().critic_warmup))
