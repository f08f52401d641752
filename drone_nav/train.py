"""Train the navigation policy with PPO: ``python -m drone_nav.train [--preset fast|paper] ...``.

The loop below reads top to bottom: set-up, then per iteration collect -> advantage -> update -> log ->
evaluate -> checkpoint. Builders live in :mod:`drone_nav.rl`. A run directory receives ``config.json``
(resolved), ``metrics.csv`` (one row per iteration), TensorBoard events (if ``tensorboard`` is installed),
``reward_curve.png`` (per-episode return and its 10-episode moving average, like the paper's Fig. 10) and
``checkpoints/latest.pt`` / ``checkpoints/best.pt``. ``--resume RUN_DIR`` continues a run exactly: each
iteration's randomness is derived from (seed, iteration) and every drone restarts at an iteration boundary.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import tyro
from torchrl.data import Bounded
from tqdm import tqdm

from drone_nav import task
from drone_nav.config import ConfigError, ControllerConfig, DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.expert import ExpertConfig, ImitationConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import env_config_from_dict, imitation_configs, load_preset
from drone_nav.config.world import WORLD_STYLES
from drone_nav.envs.core import NavCore
from drone_nav.envs.sources import MixedWorlds, world_source
from drone_nav.rl import ppo
from drone_nav.rl.checkpoint import CheckpointError, fits, load_checkpoint, save_checkpoint, world_description
from drone_nav.rl.collection import LocalCollection, WorkerLostError
from drone_nav.rl.evaluate import EvalResult, evaluate
from drone_nav.rl.models import make_actor, make_critic
from drone_nav.rl.policy import PolicyPilot
from drone_nav.usage import UsageError, check_output_dir, fail
from drone_nav.world import default_world, is_solvable
from drone_nav.world.layout import World, WorldError

PRESET_DIR = Path(__file__).resolve().parent.parent / "train"
"""Where ``--preset NAME`` finds ``NAME.toml``."""


@dataclass
class TrainArgs:
    """Command line of ``python -m drone_nav.train``; unset overrides keep the preset's value."""

    preset: Literal["fast", "paper"] = "fast"
    """Preset in train/: 'fast' (quickest wall-clock solve on 2 CPU cores) or 'paper' (Table 2)."""
    preset_file: Path | None = None
    """A preset TOML file instead of --preset (sections [ppo], [env]; see train/README.md)."""
    world_style: str | None = None
    """Generate the training world in this style (random, corridor, gaps, lattice, cluster, two_clusters)."""
    world_seed: int = 0
    """Seed of the generated world (with --world-style)."""
    world_file: Path | None = None
    """Train on a world file (.txt/.csv/.json) instead; default: the embedded default world."""
    obs_mode: Literal["paper", "ranger"] | None = None
    """Observation: 'paper' 4-D (goal - pos, vel; m, m/s) or 'ranger' (plus range rays)."""
    total_frames: int | None = None
    """Training budget, frames (control steps over all drones); also extends a resumed run."""
    num_envs: int | None = None
    """Parallel drones; frames per batch and minibatch size scale with it (steps per drone kept)."""
    seed: int | None = None
    """Run seed (network init, action noise, start perturbations)."""
    run_dir: Path | None = None
    """Output directory (default runs/<timestamp>)."""
    resume: Path | None = None
    """Continue the run in this directory from checkpoints/latest.pt (its config wins)."""
    init_from: Path | None = None
    """Start a new run from this checkpoint's actor, critic and observation statistics (fine-tuning; the
    network shapes must match). The optimiser and schedules start fresh."""
    stop_after: int | None = None
    """Stop this invocation after this many iterations (resume later with --resume)."""
    target_success: float | None = None
    """Stop once the deterministic evaluation success rate reaches this fraction (e.g. 0.95)."""
    progress: bool = True
    """Show the tqdm progress bar."""
    backend: Literal["local", "ray"] = "local"
    """Where experience is collected: this process, or Ray workers through TorchRL's RayCollector."""
    ray_address: str | None = None
    """Ray cluster to join ('auto', 'host:6379', 'ray://host:10001'); default: start a local one."""
    ray_workers: int = 2
    """Ray workers (remote collectors); num_envs is split evenly over them."""
    ray_cpus_per_worker: int = 1
    """CPUs per Ray worker (also its MuJoCo batch threads)."""
    ray_max_restarts: int = 2
    """Replace dead Ray workers this many times before stopping (the run stays resumable)."""
    allow_unsolvable: bool = False
    """Train even when the world has no collision-free path from start to goal for the drone's footprint
    (refused by default: every episode could only time out or collide)."""


class TrainingStoppedError(RuntimeError):
    """The run cannot go on (e.g. Ray workers lost); checkpoints/latest.pt holds every finished iteration."""


RESUME_FIXED = ("preset", "preset_file", "world_style", "world_seed", "world_file", "obs_mode", "num_envs", "seed",
                "run_dir", "init_from", "allow_unsolvable")
"""TrainArgs fields that a resumed run takes from its checkpoint: giving them with --resume is refused."""


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_args(args: TrainArgs) -> None:
    """Refuse option values that cannot apply, before anything is built (see :class:`UsageError`).

    Raises:
        UsageError: naming the flag: ``--stop-after`` < 1, ``--target-success`` outside (0, 1], an unknown
            ``--world-style`` or one given with ``--world-file``, with ``--resume`` any option the checkpoint
            fixes (:data:`RESUME_FIXED`), a ``--run-dir`` that is a file, unwritable, or already holds files.
    """
    if args.stop_after is not None and args.stop_after < 1:
        raise UsageError("--stop-after", f"must be >= 1 iteration, got {args.stop_after}")
    if args.target_success is not None and not 0.0 < args.target_success <= 1.0:
        raise UsageError("--target-success", f"is a success fraction in (0, 1] (e.g. 0.95), got {args.target_success}")
    if args.world_style is not None and args.world_file is not None:
        raise UsageError("--world-style", "give either --world-style or --world-file, not both")
    if args.world_style is not None and args.world_style not in WORLD_STYLES:
        raise UsageError("--world-style", f"unknown style {args.world_style!r} (one of {', '.join(WORLD_STYLES)})")
    if args.resume is not None:
        default = TrainArgs()
        given = [_flag(k) for k in RESUME_FIXED if getattr(args, k) != getattr(default, k)]
        if given:
            raise UsageError(given[0], f"cannot change a resumed run (its checkpoint fixes {', '.join(given)}); "
                             "drop them, or start a new run with --run-dir NEW_DIR")
        if not (args.resume / "checkpoints" / "latest.pt").is_file():
            raise UsageError("--resume", f"{args.resume} holds no checkpoints/latest.pt (not a run directory)")
    if args.run_dir is not None:
        check_output_dir("--run-dir", args.run_dir)
        if args.run_dir.is_dir() and any(args.run_dir.iterdir()):
            raise UsageError("--run-dir", f"{args.run_dir} is not empty (it would be overwritten); continue that run "
                             f"with --resume {args.run_dir}, or give a new directory")


def _world_flag(source: dict[str, Any]) -> str:
    return {"file": "--world-file", "style": "--world-style"}.get(source["kind"], "--preset-file")


def check_solvable(world: World | MixedWorlds, source: dict[str, Any]) -> None:
    """Refuse a fixed training world that has no collision-free path for the drone's footprint.

    Raises:
        UsageError: naming the flag that chose the world, with the hint ``--allow-unsolvable``.
    """
    if not isinstance(world, World):
        return
    from drone_nav.config import AirframeConfig

    footprint = AirframeConfig().footprint_radius
    if not is_solvable(world, footprint):
        raise UsageError(_world_flag(source), f"world {world.name!r} has no collision-free path from start to goal "
                         f"for the drone's {footprint:.3g} m footprint: every episode could only time out or "
                         "collide (--allow-unsolvable trains on it anyway)")


def resolve_config(args: TrainArgs) -> dict[str, Any]:
    """Preset + command-line overrides -> the resolved run config (plain JSON)."""
    preset_path = args.preset_file or PRESET_DIR / f"{args.preset}.toml"
    preset = load_preset(preset_path)
    ppo_d = preset.ppo.to_dict()
    if args.num_envs is not None:  # keep steps per drone and minibatches per epoch
        old = preset.ppo
        ppo_d.update(num_envs=args.num_envs, frames_per_batch=args.num_envs * old.steps_per_env,
                     minibatch_size=args.num_envs * old.steps_per_env // old.minibatches)
    if args.total_frames is not None:
        ppo_d["total_frames"] = args.total_frames
    if args.seed is not None:
        ppo_d["seed"] = args.seed
    env_cfg = preset.env if args.obs_mode is None else dataclasses.replace(preset.env, obs_mode=args.obs_mode)
    if args.world_file is not None:
        source: dict[str, Any] = {"kind": "file", "path": str(args.world_file.resolve())}
    elif args.world_style is not None:
        source = {"kind": "style", "style": args.world_style, "seed": args.world_seed}
    elif preset.world is not None:
        source = {"kind": "mixed", **preset.world}
    else:
        source = {"kind": "default"}
    out = {"preset": str(preset_path), "ppo": PPOConfig.from_dict(ppo_d).to_dict(),
           "env": json.loads(json.dumps(asdict(env_cfg))), "world_source": source,
           "control_period": 1.0 / DroneConfig().controller.velocity_hz,
           # The low-level controller the policy flies on (a preset's [controller] table over the agile defaults).
           "controller": preset.controller.to_dict()}
    if ppo_d["total_frames"] == 0 and (preset.imitation is None or args.init_from is not None):
        raise ConfigError("PPOConfig", "total_frames", "0 (no PPO) only makes sense after DAgger: give a preset "
                          "with an [imitation] table (and no --init-from), or a budget of at least one batch")
    if preset.imitation is not None and args.init_from is None:
        icfg, ecfg = preset.imitation
        if env_cfg.obs_mode != "ranger":
            raise ConfigError("preset", "imitation", "DAgger needs [env] obs_mode = 'ranger'")
        icfg.check_round(out["ppo"]["num_envs"])  # before the run directory exists
        out["imitation"] = {**asdict(icfg), "expert": asdict(ecfg)}
        out["freeze_obs_stats"] = True
        out["critic_warmup"] = icfg.critic_warmup
    return out


METRIC_FIELDS = ["iteration", "frames", "time_s", "fps", "collect_s", "update_s", "episodes", "return_mean",
                 "success", "collision", "out_of_bounds", "timeout", "world_cylinders", "loss_objective",
                 "loss_critic", "loss_entropy", "entropy", "lr", "action_std",
                 *[f"reward/{k}" for k in task.REWARD_TERMS],
                 "eval_success", "eval_collision", "eval_timeout", "eval_return", "eval_time_to_goal",
                 "broadcast_s", "transfer_s", "worker_collect_s", "policy_lag"]


def open_metrics(path: Path, keep_iterations: int) -> tuple[Any, csv.DictWriter]:
    """metrics.csv for appending, truncated to the first ``keep_iterations`` rows (rows past a checkpoint go)."""
    rows: list[dict[str, str]] = []
    if keep_iterations and path.exists():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["iteration"]) < keep_iterations]
    f = open(path, "w", newline="")  # noqa: SIM115 -- kept open for the whole run
    writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    f.flush()
    return f, writer


def make_writer(run_dir: Path) -> Any:
    """A TensorBoard SummaryWriter, or None when the ``tensorboard`` package is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(run_dir / "tb"))


def plot_reward_curve(returns: list[float], path: Path) -> None:
    """Per-episode return and its 10-episode moving average (Fig. 10 style) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    r = np.asarray(returns, dtype=float)
    if r.size:
        ax.plot(np.arange(r.size), r, lw=0.5, alpha=0.4, label="episode return")
        k = min(10, r.size)
        ax.plot(np.arange(k - 1, r.size), np.convolve(r, np.ones(k) / k, mode="valid"), lw=1.5,
                label="10-episode average")
        ax.legend()
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _mean(x: torch.Tensor) -> float:
    return float(x.float().mean()) if x.numel() else float("nan")


# ---------------------------------------------------------------------------------------------- the training run
def train(args: TrainArgs) -> dict[str, Any]:
    """Run (or resume) one training run; returns a summary (frames, time, best and last evaluation)."""
    # ---- set-up: config, run dir, world, env, networks, PPO pieces
    check_args(args)
    ckpt = None
    if args.resume is not None:
        run_dir = args.resume
        ckpt = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
        config = ckpt["config"]
        if args.total_frames is not None:
            config["ppo"]["total_frames"] = args.total_frames
    else:
        config = resolve_config(args)
        if args.init_from is not None:
            config["init_from"] = str(args.init_from)
        run_dir = args.run_dir or _new_run_dir()
    cfg = PPOConfig.from_dict(config["ppo"])
    env_cfg = env_config_from_dict(config["env"])
    try:
        world = world_source(config["world_source"])
    except WorldError as err:
        raise UsageError("--resume" if ckpt is not None else _world_flag(config["world_source"]), str(err)) from err
    if ckpt is None and not args.allow_unsolvable:
        check_solvable(world, config["world_source"])
    # The world a checkpoint describes (eval's fallback): the training world, or the default world for a mix.
    shown = world if isinstance(world, World) else default_world()
    backend = _backend_description(args)

    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    # Evaluation draws from the whole count range whatever the curriculum's state: the same worlds each time.
    judged = dataclasses.replace(world, levels=0) if isinstance(world, MixedWorlds) else world
    # A config without a controller table predates the agile envelope: its drone keeps the legacy limits.
    drone_cfg = DroneConfig(controller=ControllerConfig.from_dict(config.get("controller")))
    eval_core = NavCore(judged, cfg.eval_episodes, env_cfg=env_cfg.for_evaluation(), drone_cfg=drone_cfg,
                        nthread=cfg.env_threads,
                        seed=cfg.eval_seed)
    obs_dim = env_cfg.obs_dim
    actor = make_actor(cfg, obs_dim, Bounded(low=-1.0, high=1.0, shape=(cfg.num_envs, 2), dtype=torch.float32))
    critic = make_critic(cfg, obs_dim)
    advantage = ppo.make_advantage(cfg, critic)
    loss_fn = ppo.make_loss(cfg, actor, critic)
    optimizer = ppo.make_optimizer(cfg, loss_fn)
    buffer = ppo.make_buffer(cfg)
    stats = ppo.RunningStats(obs_dim) if cfg.normalize_obs else None
    start_iter, frames, wall, returns, best_success, solved_s = 0, 0, 0.0, [], -1.0, None
    best_time = math.inf  # tie-break of best.pt: at equal success, the faster policy
    # A DAgger student keeps the standardisation it was fit under, and V is fitted before the actor moves.
    if ckpt is None and args.init_from is not None:
        warm = _init_from(args.init_from, actor, critic, stats)
        if warm is not None:
            config["freeze_obs_stats"] = True
            config["critic_warmup"] = warm
    if ckpt is not None:
        with fits(run_dir / "checkpoints" / "latest.pt"):
            actor.load_state_dict(ckpt["actor"])
            critic.load_state_dict(ckpt["critic"])
            optimizer.load_state_dict(ckpt["optimizer"])
            if stats is not None:
                stats.load_state_dict(ckpt["obs_stats"])
            start_iter, frames, wall = int(ckpt["iteration"]), int(ckpt["frames"]), float(ckpt["wall_time"])
            hist = ckpt["history"]
            returns, best_success = hist["returns"].tolist(), float(hist["best_success"])
            best_time = float(hist.get("best_time", math.inf))
            solved_s = hist.get("solved_s")
    if args.backend == "ray":
        from drone_nav.rl.collection import RayCollection, RayOptions

        opts = RayOptions(workers=args.ray_workers, address=args.ray_address,
                          cpus_per_worker=args.ray_cpus_per_worker, max_restarts=args.ray_max_restarts)
        collection: LocalCollection | RayCollection = RayCollection(config["world_source"], config["env"], cfg,
                                                                    actor, opts, config.get("controller"))
    else:
        collection = LocalCollection(world, cfg, env_cfg, actor, start_iter, drone_cfg)
    collection.set_obs_stats(stats)
    # Only now, with everything built and checked, does the run directory appear.
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps({**config, "world": world_description(shown),
                                                     "backend": backend}, indent=2))
    if ckpt is not None:
        torch.set_rng_state(ckpt["rng"])  # (each iteration reseeds from (seed, iteration) anyway)
    metrics_file, metrics = open_metrics(run_dir / "metrics.csv", start_iter)
    writer = make_writer(run_dir)
    last_eval: EvalResult | None = None
    done_here = 0  # iterations run by this invocation
    last = start_iter

    def state(it: int) -> dict[str, Any]:
        return {"config": config, "world": world_description(shown), "iteration": it, "frames": frames,
                "wall_time": wall, "actor": actor.state_dict(), "critic": critic.state_dict(),
                "optimizer": optimizer.state_dict(), "obs_stats": stats.state_dict() if stats else {},
                "rng": torch.get_rng_state(),
                "history": {"returns": torch.tensor(returns, dtype=torch.float64), "best_success": best_success,
                            "best_time": best_time, "solved_s": solved_s}}

    warmup = int(config.get("critic_warmup", 0))  # PPO iterations that train only the critic (after DAgger)
    dagger_summary: dict[str, Any] | None = None
    if "imitation" in config:
        icfg, ecfg = imitation_configs(config["imitation"])
        if ckpt is None:
            best_success, best_time, wall = _run_dagger(run_dir, world, env_cfg, cfg, icfg, ecfg, actor, stats,
                                                        eval_core, args.progress, collection, state)
            dagger_summary = {"frames": icfg.iterations * icfg.steps_per_iteration * cfg.num_envs, "time_s": wall,
                              "eval_success": best_success,
                              "eval_time_to_goal": best_time if math.isfinite(best_time) else None}

    bar = tqdm(total=cfg.iterations * cfg.frames_per_batch, initial=frames, unit="frame", unit_scale=True,
               dynamic_ncols=True, disable=not args.progress)
    for it in range(start_iter, cfg.iterations):
        # ---- collect: every drone restarts (reseeded from (seed, it)), steps_per_env steps each
        t0 = time.perf_counter()
        try:
            data = collection.next_batch(it)  # (num_envs, steps_per_env)
        except WorkerLostError as err:
            bar.close()
            collection.shutdown()
            metrics_file.close()
            if writer is not None:
                writer.close()
            raise TrainingStoppedError(f"{err}. Nothing is lost: {run_dir / 'checkpoints' / 'latest.pt'} holds the "
                                  f"first {it} iterations ({frames} frames); continue with "
                                  f"python -m drone_nav.train --resume {run_dir}") from err
        t_collect = time.perf_counter() - t0

        # ---- advantage: GAE (lambda = 1: the paper's rewards-to-go minus V)
        t1 = time.perf_counter()
        with torch.no_grad():
            advantage(data)

        # ---- update: `epochs` passes of minibatches over the batch
        if cfg.anneal_lr:
            for g in optimizer.param_groups:
                g["lr"] = cfg.lr * (1.0 - it / cfg.iterations)
        buffer.empty()
        buffer.extend(data.reshape(-1))
        logs: dict[str, list[float]] = {"loss_objective": [], "loss_critic": [], "loss_entropy": [], "entropy": []}
        for _ in range(cfg.epochs * cfg.minibatches):
            out = loss_fn(buffer.sample())
            if it < warmup:  # after DAgger: fit V to the imitated policy before it moves
                loss = out["loss_critic"]
            else:
                loss = out["loss_objective"] + out["loss_critic"]
                if "loss_entropy" in out.keys():  # noqa: SIM118 -- TensorDict membership
                    loss = loss + out["loss_entropy"]
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if math.isfinite(cfg.max_grad_norm):
                torch.nn.utils.clip_grad_norm_(loss_fn.parameters(), cfg.max_grad_norm)
            optimizer.step()
            for k in logs:
                if k in out.keys():  # noqa: SIM118
                    logs[k].append(float(out[k].detach()))
        if stats is not None and not config.get("freeze_obs_stats"):  # running statistics, frozen during the
            # next collection; after DAgger they stay as the student was fit under (else its inputs shift)
            loc, scale = collection.obs_norm()
            stats.update(data["observation"].double() * scale.double() + loc.double())
            collection.set_obs_stats(stats)
        t_update = time.perf_counter() - t1
        frames += cfg.frames_per_batch
        wall += t_collect + t_update

        # ---- log: finished episodes of this batch (in order of completion), reward terms, losses
        flat = ppo.flat_time_major(data)
        done = flat["next", "done"].reshape(-1)
        ep_ret = flat["next", "episode_reward"].reshape(-1)[done]
        ep_out = flat["next", "outcome"].reshape(-1)[done]
        ep_cyl = flat["next", "world_cylinders"].reshape(-1)[done].double()
        returns.extend(ep_ret.tolist())
        row: dict[str, Any] = {
            "iteration": it, "frames": frames, "time_s": round(wall, 3),
            "fps": round(cfg.frames_per_batch / (t_collect + t_update), 1), "collect_s": round(t_collect, 3),
            "update_s": round(t_update, 3), "episodes": int(done.sum()), "return_mean": _mean(ep_ret),
            "success": _mean(ep_out == task.ARRIVED), "collision": _mean(ep_out == task.COLLISION),
            "out_of_bounds": _mean(ep_out == task.OUT_OF_BOUNDS), "timeout": _mean(ep_out == task.TIMEOUT),
            "world_cylinders": _mean(ep_cyl),
            **{k: (float(np.mean(v)) if v else float("nan")) for k, v in logs.items()},
            "lr": optimizer.param_groups[0]["lr"], "action_std": float(data["scale"].mean()),
            **{f"reward/{k}": _mean(flat["next", "reward_terms", k]) for k in task.REWARD_TERMS},
            **{k: round(v, 4) for k, v in collection.last_timing.items()
               if k in ("broadcast_s", "transfer_s", "worker_collect_s")},
        }
        if "policy_version" in data.keys():  # noqa: SIM118 -- Ray: which weights collected this batch
            row["policy_lag"] = int(it - data["policy_version"].min())

        # ---- evaluate: deterministic policy, eval_episodes fixed start perturbations
        final = it == cfg.iterations - 1 or (args.stop_after is not None and done_here + 1 >= args.stop_after)
        ev = None
        if final or (cfg.eval_every and (it + 1) % cfg.eval_every == 0):
            loc, scale = collection.obs_norm()
            pilot = PolicyPilot(actor, loc, scale, env_cfg, cfg)
            ev = last_eval = evaluate(eval_core, pilot, seed=cfg.eval_seed)
            row.update(eval_success=ev.success, eval_collision=ev.collision, eval_timeout=ev.timeout,
                       eval_return=ev.mean_return, eval_time_to_goal=ev.mean_time_to_goal)
            if args.target_success is not None and solved_s is None and ev.success >= args.target_success:
                solved_s = wall
        metrics.writerow(row)
        metrics_file.flush()
        if writer is not None:
            for k, v in row.items():
                if k != "iteration" and isinstance(v, (int, float)) and math.isfinite(v):
                    writer.add_scalar(k if "/" in k else f"train/{k}", v, frames)
        bar.update(cfg.frames_per_batch)
        bar.set_postfix(ret=f"{row['return_mean']:.2f}", succ=f"{row['success']:.2f}",
                        coll=f"{row['collision']:.2f}", eval=f"{ev.success:.2f}" if ev else "-", refresh=False)

        # ---- checkpoint: latest every iteration (atomic), best on a new best evaluation success
        last = it + 1
        t_goal = ev.mean_time_to_goal if ev is not None and math.isfinite(ev.mean_time_to_goal) else math.inf
        if ev is not None and (ev.success > best_success or (ev.success == best_success and t_goal < best_time)):
            best_success, best_time = ev.success, t_goal
            save_checkpoint(run_dir / "checkpoints" / "best.pt", state(last))
        save_checkpoint(run_dir / "checkpoints" / "latest.pt", state(last))
        if ev is not None:
            plot_reward_curve(returns, run_dir / "reward_curve.png")
        done_here = it + 1 - start_iter
        if (args.stop_after is not None and done_here >= args.stop_after) or (
                args.target_success is not None and solved_s is not None):
            break

    bar.close()
    collection.shutdown()
    metrics_file.close()
    if writer is not None:
        writer.close()
    plot_reward_curve(returns, run_dir / "reward_curve.png")
    return {"run_dir": str(run_dir), "iterations": last, "frames": frames, "time_s": wall,
            "fps": frames / ppo_wall if (ppo_wall := wall - (dagger_summary or {}).get("time_s", 0.0)) > 0
            else float("nan"),  # PPO frames over PPO time (time_s includes any DAgger phase)
            "best_success": best_success, "solved_s": solved_s,
            "last_eval": last_eval.to_dict() if last_eval else None, "backend": backend,
            **({"dagger": dagger_summary} if dagger_summary else {})}


def _run_dagger(run_dir: Path, world: Any, env_cfg: EnvConfig, cfg: PPOConfig, icfg: ImitationConfig,
                ecfg: ExpertConfig, actor: torch.nn.Module, stats: ppo.RunningStats | None, eval_core: NavCore,
                progress: bool, collection: Any, state: Any) -> tuple[float, float, float]:
    """DAgger before PPO (:mod:`drone_nav.rl.imitation`): writes ``dagger.csv``, ``checkpoints/best.pt`` at
    every better evaluated round (success, then time to goal), and at the end ``checkpoints/dagger.pt`` and
    ``latest.pt`` (iteration 0); returns (best success, its time to goal, DAgger wall time s)."""
    from drone_nav.rl.imitation import dagger

    with torch.no_grad():  # DAgger fits the mean only; PPO will explore around it with a small std
        actor[0].module[1].log_std.fill_(math.log(icfg.ppo_std))  # type: ignore[index]
    best = (-1.0, math.inf)

    def snapshot(row: dict[str, float], rounds: list[dict[str, float]]) -> dict[str, Any]:
        snap = state(0)
        snap["wall_time"] = float(row["time_s"])
        snap["history"].update(best_success=best[0], best_time=best[1], dagger=rounds)
        return snap

    rounds: list[dict[str, float]] = []
    with open(run_dir / "dagger.csv", "w", newline="") as f:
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
                    save_checkpoint(run_dir / "checkpoints" / "best.pt", snapshot(row, rounds))

        log = dagger(world, env_cfg, cfg, icfg, ecfg, actor, stats, eval_core=eval_core, progress=progress,
                     on_round=on_round)
    collection.set_obs_stats(stats)
    final = snapshot(log.rounds[-1], log.rounds)
    for name in ("dagger.pt", "latest.pt"):
        save_checkpoint(run_dir / "checkpoints" / name, final)
    return best[0], best[1], float(log.rounds[-1]["time_s"])


def _init_from(path: Path, actor: torch.nn.Module, critic: torch.nn.Module,
               stats: ppo.RunningStats | None) -> int | None:
    """Load a checkpoint's networks and statistics. For a DAgger student (frozen observation statistics)
    returns the critic warm-up its own run used (PPO iterations fitting only V), else None."""
    src = load_checkpoint(path)
    try:
        actor.load_state_dict(src["actor"])
        critic.load_state_dict(src["critic"])
    except RuntimeError as err:
        raise ConfigError("TrainArgs", "init_from", f"{path}: its networks do not fit this config "
                          f"(observation size or hidden layers differ): {str(err).splitlines()[0]}") from err
    if stats is not None and src.get("obs_stats"):
        stats.load_state_dict(src["obs_stats"])
    if not (src["config"].get("freeze_obs_stats") or "imitation" in src["config"]):
        return None
    return int(src["config"].get("critic_warmup", ImitationConfig().critic_warmup))


def _new_run_dir() -> Path:
    """runs/<timestamp>, with a -2, -3, ... suffix when a run started in the same second."""
    base = Path("runs") / datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    check_output_dir("--run-dir", path)
    return path


def _backend_description(args: TrainArgs) -> dict[str, Any]:
    if args.backend == "local":
        return {"kind": "local"}
    return {"kind": "ray", "address": args.ray_address, "workers": args.ray_workers,
            "cpus_per_worker": args.ray_cpus_per_worker, "max_restarts": args.ray_max_restarts}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """CLI entry point (``argv`` defaults to ``sys.argv[1:]``); returns the run summary."""
    args = tyro.cli(TrainArgs, args=sys.argv[1:] if argv is None else argv,
                    description=__doc__.splitlines()[0])
    try:
        summary = train(args)
    except TrainingStoppedError as err:
        raise SystemExit(f"drone_nav.train stopped: {err}") from err
    print(json.dumps(summary, indent=2))
    return summary


def cli() -> None:
    """``python -m drone_nav.train`` / ``drone-nav-train``: :func:`main`, with bad input (option, config, preset,
    world file, checkpoint, run directory) reported as one line naming the problem instead of a traceback
    (exit status 2, :mod:`drone_nav.usage`)."""
    try:
        main()
    except (UsageError, ConfigError, CheckpointError, WorldError) as err:
        fail("drone_nav.train", err)


if __name__ == "__main__":
    cli()
