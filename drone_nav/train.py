"""Train the navigation policy with PPO: ``python -m drone_nav.train [--preset fast|paper] ...``.

This module is the command line only: :class:`TrainArgs` -> checks -> the resolved run config
(:func:`resolve_config`: the preset, parsed by :mod:`drone_nav.config.preset`, with the overrides) -> the
loop, :func:`drone_nav.rl.loop.train` (collect -> advantages -> update -> log -> evaluate -> checkpoint),
which writes the run directory through :mod:`drone_nav.rl.run` (``config.json``, ``metrics.csv``,
TensorBoard, ``reward_curve.png``, ``checkpoints/latest.pt`` and ``best.pt``). ``--resume RUN_DIR``
continues a run exactly: each iteration's randomness is derived from (seed, iteration) and every drone
restarts at an iteration boundary.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import tyro

from drone_nav.config import AirframeConfig, ConfigError, DroneConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import PRESET_DIR, load_preset
from drone_nav.config.world import ALL_STYLES
from drone_nav.envs.sources import MixedWorlds, world_source
from drone_nav.rl import routecheck
from drone_nav.rl.checkpoint import CheckpointError, load_checkpoint
from drone_nav.rl.collection import RayOptions
from drone_nav.rl.loop import LoopOptions, TrainingStoppedError
from drone_nav.rl.run import RunDir, new_run_dir
from drone_nav.usage import UsageError, check_output_dir, fail
from drone_nav.world import is_solvable
from drone_nav.world.layout import World, WorldError

__all__ = ["PRESET_DIR", "TrainArgs", "TrainingStoppedError", "check_args", "cli", "main", "resolve_config", "train"]

@dataclass
class TrainArgs:
    """Command line of ``python -m drone_nav.train``; unset overrides keep the preset's value."""

    preset: Literal["fast", "paper"] = "fast"
    """Preset in train/: 'fast' (quickest wall-clock solve on 2 CPU cores) or 'paper' (Table 2)."""
    preset_file: Path | None = None
    """A preset TOML file instead of --preset (sections [ppo], [env]; `base` builds on another; train/README.md)."""
    world_style: str | None = None
    """Generate the training world in this style: one of Figure 2 (random, corridor, gaps, lattice, cluster,
    two_clusters) or beyond it (structures, switchbacks; docs/worlds.md)."""
    world_seed: int = 0
    """Seed of the generated world (with --world-style)."""
    world_file: Path | None = None
    """Train on a world file (.txt/.csv/.json) instead; default: the embedded default world."""
    obs_mode: Literal["paper", "ranger"] | None = None
    """Observation: 'paper' 4-D (goal - pos, vel; m, m/s) or 'ranger' (plus range rays)."""
    total_frames: int | None = None
    """Training budget, frames (control steps over all drones); also extends a resumed run."""
    frames_after_solve: int | None = None
    """Stop this many frames past the first evaluation at >= the preset's solve_success (0: train the whole
    budget); with --resume it extends (or ends) a run the preset stopped: e.g. --frames-after-solve 6000000
    --total-frames 9000000 trains a solved map on to 6 M frames past its solve."""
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
    background_eval: Literal["auto", "on", "off"] = "auto"
    """Fly each evaluation but the run's last in a worker process beside the next collection (the same
    figures as in turn, less wall time on 2+ cores); 'auto': when an evaluation is >= 10,000 env steps."""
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
    print_config: bool = False
    """Print the resolved run config (JSON: the preset over its ``base`` presets, with the options given) and
    exit, training nothing and writing nothing."""


RESUME_FIXED = ("preset", "preset_file", "world_style", "world_seed", "world_file", "obs_mode", "num_envs", "seed",
                "run_dir", "init_from", "allow_unsolvable")
"""TrainArgs fields that a resumed run takes from its checkpoint: giving them with --resume is refused."""


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_args(args: TrainArgs) -> None:
    """Refuse option values that cannot apply, before anything is built (see :class:`UsageError`).

    Raises:
        UsageError: naming the flag: ``--stop-after`` < 1, ``--frames-after-solve`` < 0, ``--target-success``
            outside (0, 1], an unknown ``--world-style`` or one given with ``--world-file``, with ``--resume`` any
            option the checkpoint fixes (:data:`RESUME_FIXED`), a ``--run-dir`` that is a file, unwritable, or
            already holds files.
    """
    if args.stop_after is not None and args.stop_after < 1:
        raise UsageError("--stop-after", f"must be >= 1 iteration, got {args.stop_after}")
    if args.frames_after_solve is not None and args.frames_after_solve < 0:
        raise UsageError("--frames-after-solve", f"must be >= 0 frames (0: off), got {args.frames_after_solve}")
    if args.target_success is not None and not 0.0 < args.target_success <= 1.0:
        raise UsageError("--target-success", f"is a success fraction in (0, 1] (e.g. 0.95), got {args.target_success}")
    if args.world_style is not None and args.world_file is not None:
        raise UsageError("--world-style", "give either --world-style or --world-file, not both")
    if args.world_style is not None and args.world_style not in ALL_STYLES:
        raise UsageError("--world-style", f"unknown style {args.world_style!r} (one of {', '.join(ALL_STYLES)})")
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
    footprint = AirframeConfig().footprint_radius
    if not is_solvable(world, footprint):
        raise UsageError(_world_flag(source), f"world {world.name!r} has no collision-free path from start to goal "
                         f"for the drone's {footprint:.3g} m footprint: every episode could only time out or "
                         "collide (--allow-unsolvable trains on it anyway)")


def _budget_overrides(args: TrainArgs, ppo: dict[str, Any]) -> None:
    """Set ``--total-frames`` and ``--frames-after-solve`` in the ``ppo`` table (a new run's or a resumed one's)."""
    if args.total_frames is not None:
        ppo["total_frames"] = args.total_frames
    if args.frames_after_solve is not None:
        ppo["frames_after_solve"] = args.frames_after_solve


def resolve_config(args: TrainArgs) -> dict[str, Any]:
    """Preset + command-line overrides -> the resolved run config (plain JSON)."""
    preset_path = args.preset_file or PRESET_DIR / f"{args.preset}.toml"
    preset = load_preset(preset_path)
    ppo_d = preset.ppo.to_dict()
    if args.num_envs is not None:  # keep steps per drone and minibatches per epoch
        old = preset.ppo
        ppo_d.update(num_envs=args.num_envs, frames_per_batch=args.num_envs * old.steps_per_env,
                     minibatch_size=args.num_envs * old.steps_per_env // old.minibatches)
    _budget_overrides(args, ppo_d)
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


# ---------------------------------------------------------------------------------------------- the run
def train(args: TrainArgs) -> dict[str, Any]:
    """Run (or resume) one training run: args -> resolved config -> :func:`drone_nav.rl.routecheck.train` (the loop,
    :func:`drone_nav.rl.loop.train`, with ``PPOConfig.route_check`` where it applies); returns the
    run summary (frames, time, best and last evaluation)."""
    if args.resume is not None:  # a route check's move of its practised run, if it was cut short
        routecheck.finish_promotion(args.resume)
    check_args(args)
    config, ckpt = _run_config(args)
    run_dir = args.resume if args.resume is not None else args.run_dir or new_run_dir()
    try:
        world = world_source(config["world_source"])
    except WorldError as err:
        raise UsageError("--resume" if ckpt is not None else _world_flag(config["world_source"]), str(err)) from err
    if ckpt is None and not args.allow_unsolvable:
        check_solvable(world, config["world_source"])
    ray = None
    if args.backend == "ray":
        ray = RayOptions(workers=args.ray_workers, address=args.ray_address, cpus_per_worker=args.ray_cpus_per_worker,
                         max_restarts=args.ray_max_restarts)
    opts = LoopOptions(progress=args.progress, stop_after=args.stop_after, target_success=args.target_success,
                       init_from=args.init_from if ckpt is None else None, ray=ray,
                       background_eval=args.background_eval, backend=_backend_description(args))
    return routecheck.train(config, world, RunDir(run_dir), ckpt, opts)


def _run_config(args: TrainArgs) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The run config a (checked) command line trains, and the checkpoint it resumes (None for a new run)."""
    if args.resume is not None:
        ckpt = load_checkpoint(args.resume / "checkpoints" / "latest.pt")
        config = ckpt["config"]
        _budget_overrides(args, config["ppo"])
        return config, ckpt
    config = resolve_config(args)
    if args.init_from is not None:
        config["init_from"] = str(args.init_from)
    return config, None


def _backend_description(args: TrainArgs) -> dict[str, Any]:
    if args.backend == "local":
        return {"kind": "local"}
    return {"kind": "ray", "address": args.ray_address, "workers": args.ray_workers,
            "cpus_per_worker": args.ray_cpus_per_worker, "max_restarts": args.ray_max_restarts}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """CLI entry point (``argv`` defaults to ``sys.argv[1:]``); returns the run summary (the resolved run config
    with ``--print-config``)."""
    args = tyro.cli(TrainArgs, args=sys.argv[1:] if argv is None else argv,
                    description=__doc__.splitlines()[0])
    if args.print_config:
        check_args(args)
        config, _ = _run_config(args)
        print(json.dumps(config, indent=2))
        return config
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
