"""``python -m drone_nav.eval``: fly a trained policy and/or the classical baseline deterministically.

Examples::

    python -m drone_nav.eval --checkpoint runs/X/checkpoints/best.pt --episodes 100 --json out.json
    python -m drone_nav.eval --checkpoint CKPT --layout maps/forest.txt --plot fig12.png --video flight.mp4
    python -m drone_nav.eval --baseline pid --suite eval/suites/paper     # a directory of world files
    python -m drone_nav.eval --checkpoint CKPT --baseline pid --suite random:0,lattice:3
  python -m drone_nav.eval --checkpoint A.pt --ensemble B.pt C.pt --suite eval/suites/handmade  # mean of 3 policies

Worlds: ``--layout FILE`` (plain ``x,y[,radius]`` text, default start (0, 0), goal (10, 10), height
1 m; or the JSON form), ``--style S --world-seed K``, ``--suite`` (a directory of world files, or
``style:seed`` pairs), else the checkpoint's own training world (or the default world). ``--moving M``
adds moving cylinders to whichever world is flown.
Each world gets ``--episodes`` episodes with seeded start perturbations (``--seed``). The JSON schema is
documented in ``docs/eval.md``. Bad input (an option's value, a world file, a checkpoint, an output path, a
video size or an OpenGL backend that cannot work) is refused before anything is flown, with one line naming
the flag (exit status 2).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import tyro

if TYPE_CHECKING:
    from drone_nav.mintime import MinTimeResult

SCHEMA = "drone_nav.eval/1"

HELP = """Fly a trained policy and/or a classical pilot deterministically; print, and write, the metrics.

  python -m drone_nav.eval --checkpoint runs/X/checkpoints/best.pt --episodes 100 --json out.json
  python -m drone_nav.eval --checkpoint CKPT --layout my_map.txt --plot fig12.png --video flight.mp4
  python -m drone_nav.eval --baseline pid --suite eval/suites/paper      # a directory of world files
  python -m drone_nav.eval --checkpoint CKPT --baseline pid --suite random:0,lattice:3

Worlds: --layout FILE, --style S --world-seed K, or --suite; else the checkpoint's training world.

Bad input is refused before anything flies: one line naming the flag, exit status 2.

Docs: docs/eval.md (options, JSON schema, plot and video)."""
"""The ``--help`` description."""


def pilot_flags(checkpoints: Sequence[str], baseline: bool, expert: bool = False) -> list[tuple[str, list[str]]]:
    """(label, eval flags) per pilot from ``LABEL=PATH`` checkpoint items (and the PID baseline, and the
    privileged expert): the pilots of the sweep scripts in ``eval/``. Raises ValueError on an item without
    ``=PATH``."""
    out: list[tuple[str, list[str]]] = []
    for item in checkpoints:
        label, _, path = item.partition("=")
        if not label or not path:
            raise ValueError(f"--checkpoint needs LABEL=PATH, got {item!r}")
        out.append((label, ["--checkpoint", path]))
    if baseline:
        out.append(("baseline", ["--baseline", "pid"]))
    if expert:
        out.append(("expert", ["--baseline", "expert"]))
    if not out:
        raise ValueError("give --checkpoint LABEL=PATH, --baseline and/or --expert")
    return out


def pilot_title(kind: str, speed: float | None = None, imitation: bool = False) -> str:
    """What a pilot is, in a few words, for plot legends and tables: ``kind`` 'policy' (a trained
    checkpoint; ``imitation``: taught by DAgger), 'pid' or 'expert' (cruise ``speed`` cap, m/s)."""
    if kind == "policy":
        return "DAgger-trained policy" if imitation else "PPO policy"
    if kind == "pid":
        return f"PID baseline {speed:g} m/s"
    if kind == "expert":
        return f"map-aware expert {speed:g} m/s"
    raise ValueError(f"unknown pilot kind {kind!r} (policy, pid, expert)")


@dataclass(frozen=True)
class EvalArgs:
    """Command line of ``python -m drone_nav.eval`` (tyro, like ``python -m drone_nav.train``)."""

    checkpoint: Path | None = None
    """Policy checkpoint (.pt) written by drone_nav.train."""
    ensemble: tuple[Path, ...] = ()
    """More checkpoints that fly with --checkpoint as one pilot: each step every policy acts on the same observation
    and the drone flies the mean (--ensemble-reduce) of their actions. They must observe and command alike (same
    rays, guide, command scale, drone); the task flown is --checkpoint's."""
    ensemble_reduce: Literal["mean", "median"] = "mean"
    """How --ensemble combines the actions, element-wise."""
    shield: bool = False
    """Fly the policy behind the safety shield (``drone_nav.shield.SafetyShield``, the default ``ShieldConfig``): each
    command is predicted 1 s ahead against the movers within 6 m (positions, velocities, radii: what an on-board
    tracker reports) and 0.5 s against the posts along the range rays, and where it would come within 0.1 m of a
    mover or reach a post, replaced by the nearest command that keeps clear of both. Needs the analytic rays."""
    shield_posts: bool = True
    """With --shield, replace commands that would reach a post too (--no-shield-posts: only those heading into a
    mover)."""
    baseline: Literal["pid", "expert"] | None = None
    """Also (or only) fly a classical pilot: pid = planner + PID tracker (the paper's baseline), expert = the
    privileged map-aware cost-to-go expert (the DAgger teacher)."""
    baseline_speed: float | None = None
    """Baseline cruise speed limit, m/s, up to the command limit (default: pid 3, expert 10)."""
    expert_law: Literal["track", "trace", "mintime"] | None = None
    """The expert's law (``ExpertConfig.law``; default: its default, ``track``): ``mintime`` plans each world's
    minimum-time flight once (seconds per world) and tracks it."""
    expert_guard: float | None = None
    """The trace law's look-ahead guard, s (``ExpertConfig.guard_horizon``; default 0, off): it slows where its own
    flight, predicted through the velocity loop, would come within 0.05 m of a post. Needs --expert-law trace."""
    expert_guard_clearance: float | None = None
    """Clearance beyond the footprint the guard's predicted flight must keep, m (``ExpertConfig.guard_clearance``;
    default 0.05). Needs --expert-guard."""
    expert_a_lat: float | None = None
    """Lateral acceleration the expert's turn speed law allows, m/s^2 (``ExpertConfig.a_lat``; default 5; higher:
    faster turns, less margin). Needs --baseline expert."""
    layout: Path | None = None
    """World file (.txt/.csv plain map, or .json)."""
    style: str | None = None
    """Generator style (with --world-seed): the six of Figure 2 (random, corridor, gaps, lattice, cluster, two_clusters)
    or one beyond it (structures, switchbacks; docs/worlds.md)."""
    world_seed: int = 0
    """Generator seed for --style."""
    suite: str | None = None
    """Directory of world files, or comma-separated style:seed pairs."""
    moving: int = 0
    """Moving cylinders added to every world (generated, loaded or the default), seeded per world; count."""
    moving_speed: float = 1.0
    """Their speed, m/s."""
    episodes: int = 100
    """Episodes per world."""
    seed: int = 0
    """Seed of the start perturbations."""
    start_noise: float | None = None
    """Start perturbation, +-m per horizontal axis (refused if it can leave the arena or start inside a
    cylinder; default: the checkpoint's or EnvConfig's)."""
    max_steps: int | None = None
    """Control steps per episode, 20 ms each (default: config, 400 = 8 s)."""
    latency: float | None = None
    """Observation and action latency, s each, 0-1 (rounded to 20 ms control periods)."""
    randomize: bool = False
    """Keep the checkpoint's training randomisation (default: the nominal drone, exact sensors)."""
    hold: float = 0.0
    """Keep flying this long after arrival and report the goal overshoot, s."""
    min_time: bool = False
    """Also solve each world's minimum-time reference (``drone_nav.mintime``: the fastest point mass under the
    drone's acceleration limit, Max_speed and tilt-rate jerk limit, round the world's cylinders) and report
    ``min_time_s`` and ``time_over_min_time``, and the flown path over the reference's (``path_over_min_time``:
    which way round the posts it went); 10-110 s per world on a 2-core machine."""
    json: Path | None = None
    """Write the metrics here (JSON; schema: docs/eval.md)."""
    plot: Path | None = None
    """Figure 12/13b-style plot of the first world (PNG)."""
    video: Path | None = None
    """MP4 of episode 0 of the first world (50 fps, real time; views: --video-view)."""
    video_view: Literal["both", "chase", "top"] = "both"
    """Views in the video: the chase camera and the top view (with the trail flown so far) side by side,
    or one of them."""
    video_size: Annotated[tuple[int, int], tyro.conf.arg(metavar="W H")] = (640, 480)
    """Pixels of each view, within the model's offscreen buffer (1280 x 720)."""


def _parse(argv: Sequence[str] | None) -> EvalArgs:
    """Parse and check the command line (``argv`` defaults to ``sys.argv[1:]``); ``--help`` exits.

    Raises:
        UsageError: naming the flag whose value cannot work (one line, before anything is built).
    """
    from drone_nav.usage import UsageError, check_number, check_output_file

    args = tyro.cli(EvalArgs, prog="python -m drone_nav.eval", description=HELP,
                    args=sys.argv[1:] if argv is None else list(argv))
    if args.checkpoint is None and args.baseline is None:
        raise UsageError("--checkpoint", "give --checkpoint and/or --baseline pid|expert")
    if args.ensemble and args.checkpoint is None:
        raise UsageError("--ensemble", "needs --checkpoint (the first policy of the ensemble)")
    if args.shield and args.checkpoint is None:
        raise UsageError("--shield", "needs --checkpoint (the shield guards the policy's commands)")
    if not args.shield_posts and not args.shield:
        raise UsageError("--no-shield-posts", "needs --shield")
    if args.episodes < 1:
        raise UsageError("--episodes", f"must be >= 1, got {args.episodes}")
    check_number("--hold", args.hold, ">= 0 s")
    if args.moving < 0:
        raise UsageError("--moving", f"must be >= 0 cylinders, got {args.moving}")
    check_number("--moving-speed", args.moving_speed, "a finite speed >= 0 m/s")
    check_number("--start-noise", args.start_noise, "a finite distance >= 0 m")
    if args.max_steps is not None and args.max_steps < 1:
        raise UsageError("--max-steps", f"must be >= 1 control step, got {args.max_steps}")
    check_number("--latency", args.latency, "in [0, 1] s", high=1.0)
    check_number("--baseline-speed", args.baseline_speed, "a finite speed > 0 m/s", above=True)
    if args.baseline_speed is not None and args.baseline is None:
        raise UsageError("--baseline-speed", "needs --baseline pid or --baseline expert")
    if args.expert_law is not None and args.baseline != "expert":
        raise UsageError("--expert-law", "needs --baseline expert")
    if args.expert_guard is not None and (args.baseline != "expert" or args.expert_law != "trace"):
        raise UsageError("--expert-guard", "needs --baseline expert --expert-law trace")
    check_number("--expert-guard", args.expert_guard, "a finite time >= 0 s")
    if args.expert_guard_clearance is not None and not args.expert_guard:
        raise UsageError("--expert-guard-clearance", "needs --expert-guard > 0 (the guard keeps the clearance)")
    check_number("--expert-guard-clearance", args.expert_guard_clearance, "a finite distance >= 0 m")
    if args.expert_a_lat is not None and args.baseline != "expert":
        raise UsageError("--expert-a-lat", "needs --baseline expert")
    check_number("--expert-a-lat", args.expert_a_lat, "a finite acceleration > 0 m/s^2", above=True)
    if min(args.video_size) < 1:
        raise UsageError("--video-size", f"W and H must be >= 1 pixel, got {' '.join(map(str, args.video_size))}")
    if sum(x is not None for x in (args.layout, args.style, args.suite)) > 1:
        raise UsageError("--layout", "give at most one of --layout, --style, --suite")
    from drone_nav.config.world import ALL_STYLES

    if args.style is not None and args.style not in ALL_STYLES:
        raise UsageError("--style", f"unknown style {args.style!r} (one of {', '.join(ALL_STYLES)})")
    for flag in ("json", "plot", "video"):
        if getattr(args, flag) is not None:
            check_output_file(f"--{flag}", getattr(args, flag))
    return args


def _suite_items(text: str) -> list[tuple[str, int]]:
    """``style:seed`` pairs of ``--suite`` (seed default 0). Raises UsageError naming ``--suite``."""
    from drone_nav.config.world import ALL_STYLES
    from drone_nav.usage import UsageError

    out = []
    for item in text.split(","):
        style, _, seed = item.strip().partition(":")
        if style not in ALL_STYLES:
            looks_like_path = "/" in text or os.sep in text or Path(text).suffix or Path(text).exists()
            if looks_like_path:
                what = "is not a directory" if Path(text).exists() else "no such directory"
                raise UsageError("--suite", f"{text}: {what} (give a directory of world files, or style:seed pairs)")
            raise UsageError("--suite", f"{item.strip()!r}: unknown style {style!r} (one of {', '.join(ALL_STYLES)}; "
                             "or give a directory of world files)")
        try:
            out.append((style, int(seed or 0)))
        except ValueError:
            raise UsageError("--suite", f"{item.strip()!r}: the seed after ':' must be an integer, "
                             f"got {seed!r}") from None
    return out


def _worlds(args: EvalArgs, fallback: Any) -> list[Any]:
    import numpy as np

    from drone_nav.config.world import WorldConfig
    from drone_nav.world import generate, load_world

    def styled(style: str, seed: int) -> Any:
        cfg = WorldConfig(style=style, moving=args.moving, moving_speed=args.moving_speed)
        w = generate(cfg, np.random.default_rng(seed))
        return w.replace(name=f"{style}:{seed}")

    def with_movers(world: Any, k: int) -> Any:
        if not args.moving:
            return world
        from drone_nav.world.generate import add_movers

        cfg = WorldConfig(moving=args.moving, moving_speed=args.moving_speed)
        return add_movers(cfg, world, np.random.default_rng([args.seed, k, 7]))

    from drone_nav.usage import UsageError
    from drone_nav.world.layout import WorldError

    def loaded(path: Path, flag: str) -> Any:
        try:
            return load_world(path)
        except WorldError as err:
            raise UsageError(flag, str(err)) from err

    if args.layout is not None:
        return [with_movers(loaded(args.layout, "--layout"), 0)]
    if args.style is not None:
        return [styled(args.style, args.world_seed)]
    if args.suite is not None:
        p = Path(args.suite)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix in (".txt", ".csv", ".json"))
            if not files:
                raise UsageError("--suite", f"directory {p} has no .txt/.csv/.json world files")
            return [with_movers(loaded(f, "--suite"), k) for k, f in enumerate(files)]
        return [styled(style, seed) for style, seed in _suite_items(args.suite)]
    return [with_movers(fallback, 0)]


def suite_worlds(suite: str, moving: int = 0, moving_speed: float = 1.0, seed: int = 0) -> list[Any]:
    """The worlds ``python -m drone_nav.eval --suite SUITE --moving M --moving-speed V --seed S`` flies, with the
    same mover layouts (for scripts that fly a suite their own way). Raises UsageError as the CLI does."""
    return _worlds(EvalArgs(suite=suite, moving=moving, moving_speed=moving_speed, seed=seed), None)


def _check_starts(worlds: list[Any], noise: float, footprint: float) -> None:
    """Every perturbed start (start +- ``noise`` m in x and y) lies in the arena with the drone's footprint
    inside it, and outside every cylinder. Raises UsageError naming ``--start-noise``."""
    import numpy as np

    from drone_nav.usage import UsageError

    for w in worlds:
        x, y = float(w.start[0]), float(w.start[1])
        b = w.bounds
        if x - noise - footprint < b[0] or x + noise + footprint > b[2] or y - noise - footprint < b[1] \
                or y + noise + footprint > b[3]:
            raise UsageError("--start-noise", f"{noise} m would start the drone outside the arena of world "
                             f"{w.name!r} (start ({x}, {y}), bounds {tuple(b.tolist())}, footprint {footprint:.3g} m)")
        if len(w.cylinders):
            c = w.cylinders
            # Nearest point of the start square [x +- noise] x [y +- noise] to each cylinder axis.
            nx = np.clip(c[:, 0], x - noise, x + noise)
            ny = np.clip(c[:, 1], y - noise, y + noise)
            inside = np.hypot(c[:, 0] - nx, c[:, 1] - ny) < c[:, 2]
            if inside.any():
                k = int(np.argmax(inside))
                raise UsageError("--start-noise", f"{noise} m can start the drone inside the cylinder at "
                                 f"({c[k, 0]}, {c[k, 1]}) in world {w.name!r} (start ({x}, {y}))")


def _overall(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = sum(r["episodes"] for r in rows)

    def wavg(key: str) -> float | None:
        vals = [(r[key], r["episodes"]) for r in rows if r[key] is not None]
        return sum(v * k for v, k in vals) / sum(k for _, k in vals) if vals else None

    return {"worlds": len(rows), "episodes": n, "success_rate": wavg("success_rate"),
            "collision_rate": wavg("collision_rate"), "timeout_rate": wavg("timeout_rate"),
            "mean_time_to_goal_s": wavg("mean_time_to_goal_s"), "max_speed_mps": max(r["max_speed_mps"] for r in rows),
            "mean_speed_mps": wavg("mean_speed_mps"), "mean_path_length_m": wavg("mean_path_length_m"),
            "mean_energy_proxy": wavg("mean_energy_proxy"), "min_clearance_m": min(r["min_clearance_m"] for r in rows),
            "time_over_bound": wavg("time_over_bound"), "time_over_accel_bound": wavg("time_over_accel_bound"),
            **({"time_over_min_time": wavg("time_over_min_time"), "path_over_min_time": wavg("path_over_min_time")}
               if "time_over_min_time" in rows[0] else {}),
            **({"mean_overshoot_m": wavg("mean_overshoot_m"),
                "max_overshoot_m": max((r["max_overshoot_m"] for r in rows if r["max_overshoot_m"] is not None),
                                       default=None),
                "hold_collision_rate": wavg("hold_collision_rate")} if "mean_overshoot_m" in rows[0] else {})}


def min_time_reference(world: Any, controller: Any, speed_limit: float, footprint: float) -> MinTimeResult | None:
    """``--min-time``'s solve of ``world`` for a drone with ``controller``'s ``max_acc_xy`` and tilt rate (its jerk
    limit, :func:`drone_nav.mintime.airframe_jerk`) under the task's ``speed_limit``, footprint ``footprint`` m:
    :func:`drone_nav.mintime.min_time_trajectory`'s result, converged or not (None: no path). Static cylinders only.
    ``eval/bench_mintime.py`` solves the same."""
    from drone_nav.mintime import airframe_jerk, min_time_trajectory

    return min_time_trajectory(world, controller.max_acc_xy, speed_limit, footprint,
                               j_max=airframe_jerk(controller.max_acc_xy, controller.max_rate_rp))


def _min_time(world: Any, controller: Any, env_cfg: Any, footprint: float) -> MinTimeResult | None:
    """The world's minimum-time reference for the drone flown (a :class:`drone_nav.mintime.MinTimeResult`), or
    None (movers, meshes, no path, or the solver did not converge: then a warning names the world)."""
    if len(world.movers) or len(world.meshes):
        return None
    found = min_time_reference(world, controller, env_cfg.speed_limit, footprint)
    if found is None or not found.converged:
        print(f"drone_nav.eval: warning: no minimum-time reference for world {world.name!r}"
              + ("" if found is None else f" (solver: {found.message})"), file=sys.stderr)
        return None
    return found


def _table(label: str, rows: list[dict[str, Any]], overall: dict[str, Any]) -> str:
    def f(v: float | None, fmt: str = ".2f") -> str:
        return "-" if v is None else format(v, fmt)

    lines = [f"{label}", f"{'world':<28}{'eps':>5}{'success':>9}{'collide':>9}{'timeout':>9}{'t_goal s':>10}"
             f"{'v_max':>7}{'v_mean':>8}{'path m':>8}{'clear m':>9}"]
    for r in [*rows, {"name": "overall", **overall}]:
        lines.append(f"{r['name'][:27]:<28}{r['episodes']:>5}{f(r['success_rate']):>9}{f(r['collision_rate']):>9}"
                     f"{f(r['timeout_rate']):>9}{f(r['mean_time_to_goal_s']):>10}{f(r['max_speed_mps'], '.1f'):>7}"
                     f"{f(r['mean_speed_mps'], '.1f'):>8}{f(r['mean_path_length_m'], '.1f'):>8}"
                     f"{f(r['min_clearance_m']):>9}"
                     + (f"   overshoot mean {f(r['mean_overshoot_m'])} m, max {f(r['max_overshoot_m'])} m"
                        if "mean_overshoot_m" in r else ""))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the evaluation; returns the JSON document that ``--json`` writes."""
    args = _parse(argv)
    from drone_nav import gl

    gl.choose_headless()  # before MuJoCo is imported; an unusable backend only matters with --video
    import dataclasses

    from drone_nav.analysis import accel_time_bound
    from drone_nav.baseline import BaselinePilot
    from drone_nav.config import DroneConfig
    from drone_nav.config.baseline import BaselineConfig
    from drone_nav.config.env import EnvConfig, RandomizationConfig
    from drone_nav.envs.core import NavCore
    from drone_nav.flights import fly, summarize
    from drone_nav.world import default_world, path_length_lower_bound

    pilots: dict[str, Any] = {}
    titles: dict[str, str] = {}  # what each pilot is, for the plot and the tables
    env_cfg = EnvConfig()
    drone_cfg = DroneConfig()
    fallback = default_world()
    meta: dict[str, Any] = {}
    if args.checkpoint is not None:
        from drone_nav.rl.policy import EnsembleError, load_pilot
        from drone_nav.usage import UsageError

        try:
            policy, configs = load_pilot(args.checkpoint, args.ensemble, args.ensemble_reduce)
        except EnsembleError as err:
            raise UsageError("--ensemble", str(err)) from err
        taught = [c.get("imitation") is not None for c in configs]  # DAgger from the expert
        if args.ensemble:
            meta["ensemble"] = {"checkpoints": [str(p) for p in (args.checkpoint, *args.ensemble)],
                                "reduce": args.ensemble_reduce}
        pilots["policy"] = policy
        titles["policy"] = pilot_title("policy", imitation=all(taught))
        if args.ensemble:
            titles["policy"] = f"{titles['policy']}, {args.ensemble_reduce} of {len(configs)}"
        if args.shield:
            from drone_nav.config.shield import ShieldConfig
            from drone_nav.shield import SafetyShield

            shield = SafetyShield(policy, ShieldConfig(guard_posts=args.shield_posts))
            pilots["policy"] = shield
            meta["shield"] = dataclasses.asdict(shield.cfg)
            titles["policy"] += ", safety shield" if args.shield_posts else ", mover shield"
        env_cfg = policy.env_cfg.for_evaluation()  # from the world's start, whatever training did
        if args.shield and env_cfg.ray_inflate <= 0:
            raise UsageError("--shield", "the shield checks the posts along the analytic rays, but this policy was "
                             f"trained with MuJoCo's (ray_inflate = {env_cfg.ray_inflate})")
        drone_cfg = policy.drone_cfg  # every pilot flies the drone the policy was trained on
        fallback = policy.world
        meta["checkpoint"] = str(args.checkpoint)
    if args.baseline is not None:
        if args.baseline == "expert":
            from drone_nav.config.expert import ExpertConfig
            from drone_nav.expert import ExpertPilot

            flags = {"speed": args.baseline_speed, "law": args.expert_law, "guard_horizon": args.expert_guard,
                     "guard_clearance": args.expert_guard_clearance, "a_lat": args.expert_a_lat}
            bcfg = ExpertConfig(**{field: value for field, value in flags.items() if value is not None})
            pilots["baseline"] = ExpertPilot(bcfg)
        else:
            bcfg = BaselineConfig() if args.baseline_speed is None else BaselineConfig(speed=args.baseline_speed)
            pilots["baseline"] = BaselinePilot(bcfg)
        titles["baseline"] = pilot_title(args.baseline, speed=bcfg.speed)
        meta["baseline"] = {"kind": args.baseline, **dataclasses.asdict(bcfg)}
    changes: dict[str, Any] = {}
    if not args.randomize:
        changes["randomization"] = RandomizationConfig()
    if args.start_noise is not None:
        changes["start_noise"] = args.start_noise
    if args.max_steps is not None:
        changes["max_episode_steps"] = args.max_steps
    if args.latency is not None:
        lat = (args.latency, args.latency)
        changes["randomization"] = dataclasses.replace(changes.get("randomization", env_cfg.randomization),
                                                       obs_latency=lat, action_latency=lat)
    from drone_nav.config import AirframeConfig, ConfigError
    from drone_nav.usage import UsageError
    from drone_nav.world import is_solvable

    try:
        env_cfg = dataclasses.replace(env_cfg, **changes)
    except ConfigError as err:
        flag = {"start_noise": "--start-noise", "max_episode_steps": "--max-steps", "obs_latency": "--latency",
                "action_latency": "--latency"}.get(err.field, "--checkpoint")
        raise UsageError(flag, err.reason) from err
    if args.baseline_speed is not None and args.baseline_speed > env_cfg.max_command_speed:
        raise UsageError("--baseline-speed", f"{args.baseline_speed} m/s is above the command limit "
                         f"{env_cfg.max_command_speed} m/s (EnvConfig.max_command_speed): the drone could not fly it")
    worlds = _worlds(args, fallback)
    footprint = AirframeConfig().footprint_radius  # frame + rotors, m
    _check_starts(worlds, env_cfg.start_noise, footprint)
    solvable = [is_solvable(w, footprint) for w in worlds]
    for w, ok in zip(worlds, solvable, strict=True):
        if not ok:
            if env_cfg.obs_guide:
                raise UsageError("--checkpoint", f"the policy observes the map's way to the goal (EnvConfig.obs_guide) "
                                 f"and world {w.name!r} has none for the drone's {footprint:.3g} m footprint")
            if args.baseline == "pid":
                raise UsageError("--baseline", f"pid: world {w.name!r} has no collision-free path from start to goal "
                                 f"for the drone's {footprint:.3g} m footprint, so the planner has nothing to track")
            print(f"drone_nav.eval: warning: world {w.name!r} has no collision-free path from start to goal for the "
                  f"drone's {footprint:.3g} m footprint: its episodes can only time out or collide", file=sys.stderr)
    if args.video is not None:
        _check_video(worlds[0], *args.video_size)
    doc: dict[str, Any] = {"schema": SCHEMA, "meta": {**meta, "episodes_per_world": args.episodes, "seed": args.seed,
                                                     "env": dataclasses.asdict(env_cfg), "footprint_m": footprint,
                                                     "controller": drone_cfg.controller.to_dict()},
                           "pilots": {}}
    first_flights: dict[str, Any] = {}
    min_times: dict[int, MinTimeResult | None] = {}  # per world, solved once for all pilots
    for label, pilot in pilots.items():
        rows = []
        for wi, world in enumerate(worlds):
            core = NavCore(world, args.episodes, env_cfg=env_cfg, drone_cfg=drone_cfg, seed=args.seed)
            flights = fly(core, pilot, hold_steps=round(args.hold * core.drone_cfg.controller.velocity_hz))
            row = summarize(flights, world.name, footprint)
            row["solvable"] = solvable[wi]  # a collision-free path exists for the footprint (checked before flying)
            row["moving_cylinders"] = len(world.movers)
            # Minimum-time bound: shortest collision-free path for the footprint / Max_speed (Eq. 16).
            length = path_length_lower_bound(world.replace(start=flights.pos[0, 0].copy()), footprint)
            row["min_time_bound_s"] = None if length is None else length / env_cfg.speed_limit
            row["time_over_bound"] = (row["mean_time_to_goal_s"] / row["min_time_bound_s"]
                                      if row["mean_time_to_goal_s"] and row["min_time_bound_s"] else None)
            # The same path flown from hover by a point mass at the controller's acceleration limit, to the
            # goal disc's edge: what the airframe could do at best (the bound above ignores acceleration).
            row["accel_bound_s"] = (None if length is None else
                                    accel_time_bound(max(length - world.goal_radius, 0.0), env_cfg.speed_limit,
                                                     core.drone_cfg.controller.max_acc_xy))
            row["time_over_accel_bound"] = (row["mean_time_to_goal_s"] / row["accel_bound_s"]
                                            if row["mean_time_to_goal_s"] and row["accel_bound_s"] else None)
            if args.min_time:
                if wi not in min_times:  # from episode 0's start, like the bounds above
                    min_times[wi] = _min_time(world.replace(start=flights.pos[0, 0].copy()),
                                              core.drone_cfg.controller, env_cfg, footprint)
                ref = min_times[wi]
                row["min_time_s"] = None if ref is None else ref.time_s
                row["time_over_min_time"] = (row["mean_time_to_goal_s"] / row["min_time_s"]
                                             if row["mean_time_to_goal_s"] and row["min_time_s"] else None)
                # Which way it went: the flown path over the reference's (> 1: a longer way round the posts,
                # or wider turns; the time ratio above splits into this and the speed along the way).
                row["min_time_path_m"] = None if ref is None else ref.path_length_m
                row["path_over_min_time"] = (row["mean_path_length_m"] / row["min_time_path_m"]
                                             if row["mean_path_length_m"] and row["min_time_path_m"] else None)
            rows.append(row)
            if wi == 0:
                first_flights[label] = flights
        overall = _overall(rows)
        doc["pilots"][label] = {"overall": overall, "worlds": rows}
        if getattr(pilot, "shielded", None) is not None:  # the safety shield: how often it stepped in
            doc["pilots"][label]["shield"] = {"commands_checked": pilot.commands, "commands_replaced": pilot.shielded,
                                              "replaced_for_posts": pilot.for_posts}
        print(_table(f"{label}: {titles[label]}", rows, overall))
    primary = "policy" if "policy" in pilots else "baseline"
    doc["overall"] = doc["pilots"][primary]["overall"]
    doc["worlds"] = doc["pilots"][primary]["worlds"]
    if args.json is not None:
        from drone_nav.world.files import atomic_write

        atomic_write(args.json, json.dumps(doc, indent=2).encode())
        print(f"metrics: {args.json}")
    if args.plot is not None:
        from drone_nav.render import plot_flights

        plot_flights({titles[k]: f for k, f in first_flights.items()}, args.plot)
        print(f"plot: {args.plot}")
    if args.video is not None:
        from drone_nav.render import render_frames, write_video

        frames = render_frames(first_flights[primary], 0, *args.video_size, view=args.video_view)
        write_video(frames, args.video)
        print(f"video: {args.video} ({len(frames)} frames at 50 fps)")
    return doc


def _check_video(world: Any, width: int, height: int) -> None:
    """Before flying: the view size fits the model's offscreen buffer and an offscreen GL context opens.
    Raises UsageError naming ``--video-size`` or ``--video``."""
    from drone_nav import gl
    from drone_nav.usage import UsageError
    from drone_nav.world.build import build_model

    model = build_model(world).model  # the offscreen buffer is the airframe's (assets/iris.xml)
    try:
        gl.check_size(model, width, height)
    except ValueError as err:
        raise UsageError("--video-size", str(err)) from err
    try:
        gl.make_renderer(model, width, height).close()
    except gl.RenderError as err:
        raise UsageError("--video", str(err)) from err


def cli(argv: Sequence[str] | None = None) -> None:
    """``python -m drone_nav.eval``: :func:`main`, with bad input (option, world file, checkpoint, output path,
    video size, OpenGL backend) reported as one line naming the flag instead of a traceback (exit status 2)."""
    from drone_nav.config import ConfigError
    from drone_nav.gl import RenderError
    from drone_nav.rl.checkpoint import CheckpointError
    from drone_nav.usage import UsageError, fail
    from drone_nav.world.layout import WorldError

    try:
        main(argv)
    except KeyboardInterrupt:
        sys.exit(130)
    except (UsageError, ConfigError, CheckpointError, WorldError, RenderError) as err:
        fail("drone_nav.eval", err)


if __name__ == "__main__":
    cli()
