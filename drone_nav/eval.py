"""``python -m drone_nav.eval``: fly a trained policy and/or the classical baseline deterministically.

Examples::

    python -m drone_nav.eval --checkpoint runs/X/checkpoints/best.pt --episodes 100 --json out.json
    python -m drone_nav.eval --checkpoint CKPT --layout maps/forest.txt --plot fig12.png --video flight.mp4
    python -m drone_nav.eval --baseline pid --suite eval/suites/paper     # a directory of world files
    python -m drone_nav.eval --checkpoint CKPT --baseline pid --suite random:0,lattice:3

Worlds: ``--layout FILE`` (plain ``x,y[,radius]`` text, default start (0, 0), goal (10, 10), height
1 m; or the JSON form), ``--style S --seed K``, ``--suite`` (a directory of world files, or
``style:seed`` pairs), else the checkpoint's own training world (or the default world).
Each world gets ``--episodes`` episodes with seeded start perturbations (``--seed``). The JSON schema is
documented in ``docs/eval.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SCHEMA = "drone_nav.eval/1"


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


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m drone_nav.eval", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, help="policy checkpoint (.pt) written by drone_nav.train")
    ap.add_argument("--baseline", choices=["pid", "expert"],
                    help="also (or only) fly a classical pilot: pid = planner + PID tracker (the paper's baseline), "
                         "expert = the privileged cost-to-go expert (the DAgger teacher)")
    ap.add_argument("--baseline-speed", type=float, default=None,
                    help="baseline cruise speed limit, m/s (default: pid 3, expert 8)")
    ap.add_argument("--layout", type=Path, help="world file (.txt/.csv plain map, or .json)")
    ap.add_argument("--style", help="generator style (with --seed-world)")
    ap.add_argument("--world-seed", type=int, default=0, help="generator seed for --style")
    ap.add_argument("--suite", help="directory of world files, or comma-separated style:seed pairs")
    ap.add_argument("--moving", type=int, default=0,
                    help="moving cylinders added to every world (generated or loaded), seeded per world")
    ap.add_argument("--moving-speed", type=float, default=1.0, help="their speed, m/s")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per world")
    ap.add_argument("--seed", type=int, default=0, help="seed of the start perturbations")
    ap.add_argument("--start-noise", type=float, default=None, help="start perturbation, +-m per axis")
    ap.add_argument("--max-steps", type=int, default=None, help="control steps per episode (default: config)")
    ap.add_argument("--latency", type=float, default=None,
                    help="observation and action latency, s each (rounded to 20 ms control periods)")
    ap.add_argument("--randomize", action="store_true",
                    help="keep the checkpoint's training randomisation (default: the nominal drone, exact sensors)")
    ap.add_argument("--hold", type=float, default=0.0,
                    help="keep flying this long (s) after arrival and report the goal overshoot")
    ap.add_argument("--json", type=Path, help="write the metrics here (schema: docs/eval.md)")
    ap.add_argument("--plot", type=Path, help="Figure 12/13b-style plot of the first world (PNG)")
    ap.add_argument("--video", type=Path, help="MP4 of episode 0 of the first world (chase + top views)")
    ap.add_argument("--video-size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    args = ap.parse_args(argv)
    if args.checkpoint is None and args.baseline is None:
        ap.error("give --checkpoint and/or --baseline pid")
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    if not args.hold >= 0.0:
        ap.error("--hold must be >= 0 s")
    if sum(x is not None for x in (args.layout, args.style, args.suite)) > 1:
        ap.error("give at most one of --layout, --style, --suite")
    return args


def _worlds(args: argparse.Namespace, fallback: Any) -> list[Any]:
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

    if args.layout is not None:
        return [with_movers(load_world(args.layout), 0)]
    if args.style is not None:
        return [styled(args.style, args.world_seed)]
    if args.suite is not None:
        p = Path(args.suite)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix in (".txt", ".csv", ".json"))
            if not files:
                raise SystemExit(f"error: suite directory {p} has no .txt/.csv/.json world files")
            return [with_movers(load_world(f), k) for k, f in enumerate(files)]
        out = []
        for item in args.suite.split(","):
            style, _, seed = item.partition(":")
            out.append(styled(style.strip(), int(seed or 0)))
        return out
    return [fallback]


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
            **({"mean_overshoot_m": wavg("mean_overshoot_m"),
                "max_overshoot_m": max((r["max_overshoot_m"] for r in rows if r["max_overshoot_m"] is not None),
                                       default=None),
                "hold_collision_rate": wavg("hold_collision_rate")} if "mean_overshoot_m" in rows[0] else {})}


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
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    import dataclasses

    from drone_nav.analysis import accel_time_bound
    from drone_nav.baseline import BaselinePilot
    from drone_nav.config.baseline import BaselineConfig
    from drone_nav.config.env import EnvConfig, RandomizationConfig
    from drone_nav.envs.core import NavCore
    from drone_nav.flights import fly, summarize
    from drone_nav.world import default_world, path_length_lower_bound

    pilots: dict[str, Any] = {}
    env_cfg = EnvConfig()
    fallback = default_world()
    meta: dict[str, Any] = {}
    if args.checkpoint is not None:
        from drone_nav.rl.policy import PolicyPilot

        policy = PolicyPilot.from_checkpoint(args.checkpoint)
        pilots["policy"] = policy
        env_cfg = policy.env_cfg
        fallback = policy.world
        meta["checkpoint"] = str(args.checkpoint)
    if args.baseline is not None:
        if args.baseline == "expert":
            from drone_nav.config.expert import ExpertConfig
            from drone_nav.expert import ExpertPilot

            bcfg = ExpertConfig() if args.baseline_speed is None else ExpertConfig(speed=args.baseline_speed)
            pilots["baseline"] = ExpertPilot(bcfg)
        else:
            bcfg = BaselineConfig() if args.baseline_speed is None else BaselineConfig(speed=args.baseline_speed)
            pilots["baseline"] = BaselinePilot(bcfg)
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
    env_cfg = dataclasses.replace(env_cfg, **changes)
    worlds = _worlds(args, fallback)
    from drone_nav.config import AirframeConfig

    footprint = AirframeConfig().footprint_radius  # frame + rotors, m
    doc: dict[str, Any] = {"schema": SCHEMA, "meta": {**meta, "episodes_per_world": args.episodes, "seed": args.seed,
                                                     "env": dataclasses.asdict(env_cfg), "footprint_m": footprint},
                           "pilots": {}}
    first_flights: dict[str, Any] = {}
    for label, pilot in pilots.items():
        rows = []
        for wi, world in enumerate(worlds):
            core = NavCore(world, args.episodes, env_cfg=env_cfg, seed=args.seed)
            flights = fly(core, pilot, hold_steps=round(args.hold * core.drone_cfg.controller.velocity_hz))
            row = summarize(flights, world.name, footprint)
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
            rows.append(row)
            if wi == 0:
                first_flights[label] = flights
        overall = _overall(rows)
        doc["pilots"][label] = {"overall": overall, "worlds": rows}
        print(_table(label, rows, overall))
    primary = "policy" if "policy" in pilots else "baseline"
    doc["overall"] = doc["pilots"][primary]["overall"]
    doc["worlds"] = doc["pilots"][primary]["worlds"]
    if args.json is not None:
        from drone_nav.world.files import atomic_write

        atomic_write(args.json, json.dumps(doc, indent=2).encode())
        print(f"metrics: {args.json}")
    if args.plot is not None:
        from drone_nav.render import plot_flights

        plot_flights(first_flights, args.plot)
        print(f"plot: {args.plot}")
    if args.video is not None:
        from drone_nav.render import render_frames, write_video

        frames = render_frames(first_flights[primary], 0, *args.video_size)
        write_video(frames, args.video)
        print(f"video: {args.video} ({len(frames)} frames at 50 fps)")
    return doc


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        sys.exit(130)
