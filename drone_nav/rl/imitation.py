"""DAgger: teach the ranger policy from the privileged expert, before (or instead of) PPO.

Round k: N drones fly ``steps_per_iteration`` control steps, each step under the expert with
probability beta_k = beta0 * beta_decay^k and under the student otherwise; every visited state is
labelled with the expert's action; the student's mean action is fitted (mean squared error, in
action units) to all labels gathered so far (``fit_steps`` minibatches drawn from them). The student
is the PPO actor, so what comes out is an ordinary checkpoint that eval, export and
``train --init-from`` take. The expert sees the whole
map; the student sees only its observation (goal vector, velocity, range rays).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from drone_nav import task
from drone_nav.config import ConfigError, DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.expert import ExpertConfig, ImitationConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import imitation_configs
from drone_nav.envs.core import NavCore, WorldSource
from drone_nav.expert import ExpertPilot
from drone_nav.rl.evaluate import EvalResult, evaluate
from drone_nav.rl.models import mean_net
from drone_nav.rl.policy import PolicyPilot
from drone_nav.rl.ppo import RunningStats, iteration_seed
from drone_nav.rl.run import RunDir
from drone_nav.world.layout import World


@dataclass
class DaggerLog:
    """Per-round figures (one entry per round)."""

    rounds: list[dict[str, float]] = field(default_factory=list)


def dodge_weights(obs: torch.Tensor, act: torch.Tensor, dodge_weight: float) -> torch.Tensor:
    """(M,) label weights 1 + dodge_weight * (1 - cos a) / 2, a the angle between the expert's command ``act``
    (M, 2) and the goal direction, the first two entries of the raw observation ``obs`` (goal - pos)."""
    g = obs[:, :2]
    cos = (g * act).sum(-1) / (g.norm(dim=-1) * act.norm(dim=-1)).clamp_min(1e-6)
    return 1.0 + dodge_weight * (1.0 - cos.clamp(-1.0, 1.0)) / 2.0


def gap_weights(gap: torch.Tensor, weight: float, within: float) -> torch.Tensor:
    """(M,) label weights 1 + weight * max(0, 1 - gap / within), ``gap`` (M,) m the footprint-to-surface distance
    to the nearest mover (``mover_weight``) or cylinder (``clutter_weight``) when each label was taken (inf: none)."""
    return 1.0 + weight * (1.0 - gap / within).clamp(0.0, 1.0)


class Mirror:
    """The x = y mirror of standardised observations and of actions (:func:`drone_nav.task.mirror_permutation`):
    raw observation ``loc + scale * x`` permuted, then standardised again."""

    def __init__(self, perm: np.ndarray, loc: torch.Tensor, scale: torch.Tensor) -> None:
        self.perm = torch.as_tensor(perm, dtype=torch.long)
        self.loc, self.scale = loc, scale

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mirrored (standardised observations (M, D), actions (M, 2))."""
        raw = x * self.scale + self.loc
        return (raw[:, self.perm] - self.loc) / self.scale, y.flip(-1)


def fit_labels(net: torch.nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor,
               w: torch.Tensor | None, steps: int, minibatch: int, gen: torch.Generator,
               schedule: torch.optim.lr_scheduler.LRScheduler | None = None, mirror: Mirror | None = None,
               loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None) -> list[float]:
    """``steps`` Adam steps of the (``w``-weighted) squared error of ``net(x)`` against ``y`` on minibatches
    drawn with replacement; ``schedule`` (if given) steps after each; with ``mirror``, a random half of each
    minibatch is mirrored. ``loss_fn(xb, yb)`` (unweighted only) replaces the squared error, e.g. a likelihood.
    Returns the losses."""
    if loss_fn is not None and w is not None:
        raise ValueError("fit_labels: a loss_fn is unweighted, got label weights too")
    losses = []
    for _ in range(steps):
        b = torch.randint(len(x), (min(minibatch, len(x)),), generator=gen)
        xb, yb = x[b], y[b]  # copies (index tensors gather), so mirroring them in place leaves x and y alone
        if mirror is not None:
            flip = torch.rand(len(b), generator=gen) < 0.5
            xb[flip], yb[flip] = mirror(xb[flip], yb[flip])
        if loss_fn is not None:
            loss = loss_fn(xb, yb)
        elif w is not None:
            wb = w[b]
            loss = ((net(xb) - yb).square().mean(-1) * wb).sum() / wb.sum()
        else:
            loss = torch.nn.functional.mse_loss(net(xb), yb)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if schedule is not None:
            schedule.step()
        losses.append(float(loss.detach()))
    return losses


def dagger(world: World | WorldSource, env_cfg: EnvConfig, ppo_cfg: PPOConfig, icfg: ImitationConfig,
           expert_cfg: ExpertConfig, actor: torch.nn.Module, stats: RunningStats | None, *,
           eval_core: NavCore | None = None, progress: bool = True, drone_cfg: DroneConfig | None = None,
           on_round: Callable[[dict[str, float]], None] | None = None) -> DaggerLog:
    """Train ``actor`` (in place) by DAgger; ``stats`` (if given) is filled from round 0's observations
    and then kept fixed. ``on_round`` gets each round's figures (frames, time, losses, success)."""
    if env_cfg.obs_mode != "ranger":
        raise ConfigError(env_cfg, "obs_mode", "DAgger needs 'ranger': the 4-D paper observation cannot see obstacles")
    n = ppo_cfg.num_envs
    icfg.check_round(n)
    perm = None
    if icfg.mirror:
        try:
            perm = task.mirror_permutation(env_cfg)
        except ValueError as err:
            raise ConfigError(icfg, "mirror", str(err)) from err
    seed = ppo_cfg.seed
    if drone_cfg is None and eval_core is not None:  # fly the drone the evaluation flies
        drone_cfg = eval_core.drone_cfg
    core = NavCore(world, n, env_cfg=env_cfg, drone_cfg=drone_cfg, nthread=ppo_cfg.env_threads,
                   seed=iteration_seed(seed, 0, 7))
    expert = ExpertPilot(expert_cfg)
    rng = np.random.default_rng(iteration_seed(seed, 0, 8))
    gen = torch.Generator().manual_seed(iteration_seed(seed, 0, 9))
    net = mean_net(actor)
    opt = torch.optim.Adam(net.parameters(), lr=icfg.lr)
    d = env_cfg.obs_dim
    cap = min(icfg.max_samples, icfg.iterations * icfg.steps_per_iteration * n)
    buf_obs = torch.zeros((cap, d))  # standardised observations (the standardisation is fixed after round 0)
    buf_act = torch.zeros((cap, 2))
    buf_w = torch.ones(cap)  # per-label weight (dodge_weight, mover_weight, clutter_weight)
    weighted = icfg.dodge_weight > 0 or icfg.mover_weight > 0 or icfg.clutter_weight > 0
    size = head = 0
    loc, scale = torch.zeros(d), torch.ones(d)
    log = DaggerLog()
    obs = core.reset()
    expert.reset(core, np.arange(n))
    frames, wall = 0, 0.0
    bar = tqdm(total=icfg.iterations * icfg.steps_per_iteration * n, unit="frame", unit_scale=True,
               dynamic_ncols=True, disable=not progress, desc="DAgger")
    for k in range(icfg.iterations):
        t0 = time.perf_counter()
        beta = icfg.beta0 * icfg.beta_decay**k
        pilot = PolicyPilot(actor, loc, scale, env_cfg, ppo_cfg)
        outcomes: list[int] = []
        cylinders: list[int] = []  # of the ended episodes' worlds
        rows_obs, rows_act, rows_gap, rows_clear = [], [], [], []
        for _ in range(icfg.steps_per_iteration):
            label = expert(core, obs)
            rows_obs.append(obs.copy())
            rows_act.append(label)
            if icfg.mover_weight > 0:
                rows_gap.append(core.mover_gap())
            if icfg.clutter_weight > 0:
                rows_clear.append(core.clearance())
            if beta >= 1.0:
                action = label
            else:
                mine = pilot.act(obs)
                action = np.where((rng.random(n) < beta)[:, None], label, mine)
            obs, _, _, code = core.step(action)
            ended = np.flatnonzero(code != task.RUNNING)
            if ended.size:
                outcomes.extend(code[ended].tolist())
                cylinders.extend(core.n_cylinders[ended].tolist())
                obs = core.reset(ended)
                expert.reset(core, ended)
        new_obs = torch.as_tensor(np.concatenate(rows_obs), dtype=torch.float32)
        new_act = torch.as_tensor(np.concatenate(rows_act), dtype=torch.float32)
        gaps = np.concatenate(rows_gap) if rows_gap else None  # (M,) m, with mover_weight
        clears = np.concatenate(rows_clear) if rows_clear else None  # (M,) m, with clutter_weight
        if k == 0 and stats is not None:  # standardisation from the expert's own flights, then fixed
            stats.update(new_obs.double())
            loc, scale = stats.loc_scale()
        m = len(new_obs)
        idx = (head + torch.arange(m)) % cap
        buf_obs[idx], buf_act[idx] = (new_obs - loc) / scale, new_act
        if weighted:
            w = torch.ones(m)
            if icfg.dodge_weight > 0:
                w = w * dodge_weights(new_obs, new_act, icfg.dodge_weight)
            if gaps is not None:
                w = w * gap_weights(torch.as_tensor(gaps, dtype=torch.float32), icfg.mover_weight, icfg.mover_gap)
            if clears is not None:
                w = w * gap_weights(torch.as_tensor(clears, dtype=torch.float32), icfg.clutter_weight,
                                    icfg.clutter_gap)
            buf_w[idx] = w
        head = (head + m) % cap
        size = min(size + m, cap)
        t_collect = time.perf_counter() - t0
        # ---- fit the mean action to every label so far
        t1 = time.perf_counter()
        last = k == icfg.iterations - 1
        x_all, y_all = buf_obs[:size], buf_act[:size]
        w_all = buf_w[:size] if weighted else None
        mirror = None if perm is None else Mirror(perm, loc, scale)  # loc, scale: fixed from round 0 on
        losses = fit_labels(net, opt, x_all, y_all, w_all, icfg.fit_steps, icfg.minibatch_size, gen, mirror=mirror)
        final_losses = []
        if last and icfg.final_fit_steps:
            anneal = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=icfg.final_fit_steps, eta_min=0.0)
            final_losses = fit_labels(net, opt, x_all, y_all, w_all, icfg.final_fit_steps, icfg.minibatch_size, gen,
                                      anneal, mirror)
        t_fit = time.perf_counter() - t1
        frames += m
        wall += t_collect + t_fit
        out = np.asarray(outcomes)
        row: dict[str, float] = {
            "round": k, "frames": frames, "time_s": round(wall, 3), "beta": beta, "samples": size,
            "loss": float(np.mean(losses[-max(1, len(losses) // 4):])),  # the round's last quarter
            "final_loss": float(np.mean(final_losses[-max(1, len(final_losses) // 4):])) if final_losses else math.nan,
            "flown_success": float(np.mean(out == task.ARRIVED)) if out.size else math.nan,
            "flown_collision": float(np.mean(out == task.COLLISION)) if out.size else math.nan,
            "flown_cylinders": float(np.mean(cylinders)) if cylinders else math.nan,
            "collect_s": round(t_collect, 3), "fit_s": round(t_fit, 3)}
        if gaps is not None:  # the round's share of labels that mover_weight weighs up
            row["near_mover"] = float(np.mean(gaps < icfg.mover_gap))
        if clears is not None:  # the share that clutter_weight weighs up
            row["near_clutter"] = float(np.mean(clears < icfg.clutter_gap))
        if eval_core is not None and (last or (icfg.eval_every and (k + 1) % icfg.eval_every == 0)):
            ev: EvalResult = evaluate(eval_core, PolicyPilot(actor, loc, scale, env_cfg, ppo_cfg),
                                      seed=ppo_cfg.eval_seed)
            row.update(eval_success=ev.success, eval_collision=ev.collision,
                       eval_time_to_goal=ev.mean_time_to_goal)
        log.rounds.append(row)
        if on_round is not None:
            on_round(row)
        bar.update(m)
        bar.set_postfix(loss=f"{row['loss']:.4f}", beta=f"{beta:.2f}",
                        eval=f"{row.get('eval_success', float('nan')):.2f}", refresh=False)
    bar.close()
    return log


def dagger_phase(run: RunDir, world: World | WorldSource, env_cfg: EnvConfig, cfg: PPOConfig,
                 imitation: dict[str, Any], actor: torch.nn.Module, stats: RunningStats | None, eval_core: NavCore,
                 progress: bool, collection: Any, state: Callable[[int], dict[str, Any]],
                 hist: Any) -> dict[str, Any]:
    """DAgger before PPO, as a training run's first phase: writes ``dagger.csv``, ``checkpoints/best.pt`` at
    every better evaluated round (success, then time to goal), and at the end ``checkpoints/dagger.pt`` and
    ``latest.pt`` (iteration 0). ``hist`` (:class:`~drone_nav.rl.loop.History`) takes the best round and the
    DAgger wall time; returns the phase's summary (frames, time, best success and its time to goal)."""
    icfg, ecfg = imitation_configs(imitation)
    with torch.no_grad():  # DAgger fits the mean only; PPO will explore around it with a small std
        actor[0].module[1].log_std.fill_(math.log(icfg.ppo_std))  # type: ignore[index]
    best = (-1.0, math.inf)

    def snapshot(row: dict[str, float], rounds: list[dict[str, float]]) -> dict[str, Any]:
        snap = state(0)
        snap["wall_time"] = float(row["time_s"])
        snap["history"].update(best_success=best[0], best_time=best[1], dagger=rounds)
        return snap

    rounds: list[dict[str, float]] = []
    with open(run.path / "dagger.csv", "w", newline="") as f:
        writer: csv.DictWriter | None = None

        def on_round(row: dict[str, float]) -> None:
            nonlocal writer, best
            if writer is None:
                evals = [k for k in ("eval_success", "eval_collision", "eval_time_to_goal") if k not in row]
                writer = csv.DictWriter(f, fieldnames=[*row.keys(), *evals], extrasaction="ignore")
                writer.writeheader()
            writer.writerow(row)
            f.flush()
            rounds.append(row)
            if "eval_success" in row:
                t = row["eval_time_to_goal"] if math.isfinite(row["eval_time_to_goal"]) else math.inf
                if row["eval_success"] > best[0] or (row["eval_success"] == best[0] and t < best[1]):
                    best = (float(row["eval_success"]), float(t))
                    run.save("best.pt", snapshot(row, rounds))

        log = dagger(world, env_cfg, cfg, icfg, ecfg, actor, stats, eval_core=eval_core, progress=progress,
                     on_round=on_round)
    collection.set_obs_stats(stats)
    final = snapshot(log.rounds[-1], log.rounds)
    for name in ("dagger.pt", "latest.pt"):
        run.save(name, final)
    hist.best_success, hist.best_time, hist.wall = best[0], best[1], float(log.rounds[-1]["time_s"])
    return {"frames": icfg.iterations * icfg.steps_per_iteration * cfg.num_envs, "time_s": hist.wall,
            "eval_success": hist.best_success,
            "eval_time_to_goal": hist.best_time if math.isfinite(hist.best_time) else None}
