"""What the safety shield costs per control step, against the same policy unshielded, measured in one run.

Flies a checkpoint on a few worlds of a suite (one episode per drone, ``--envs`` drones each), with and without
``drone_nav.shield.SafetyShield``, alternating, ``--repeats`` times, with and without movers, and prints the wall time
of the flights (the policy's forward pass, the physics and the shield; imports and model building excluded), the
ratio shielded / unshielded, and how many commands the shield checked and replaced. The first repeat also warms the
JIT-compiled parts up and is not counted.

    python eval/bench_shield.py [--checkpoint generalist] [--suite eval/suites/heldout] [--worlds 6] [--envs 8]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from statistics import median
from typing import Any

import numpy as np

from drone_nav.config.shield import ShieldConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import NavCore
from drone_nav.flights import fly
from drone_nav.rl.policy import load_pilot
from drone_nav.shield import SafetyShield
from drone_nav.world import load_world
from drone_nav.world.files import atomic_write
from drone_nav.world.generate import add_movers

ROOT = Path(__file__).resolve().parents[1]


def _flights(pilot: Any, worlds: list, env_cfg: Any, drone_cfg: Any, envs: int) -> float:
    """Seconds to fly one episode of ``envs`` drones in each of ``worlds`` (the NavCores built beforehand)."""
    cores = [NavCore(w, envs, env_cfg=env_cfg, drone_cfg=drone_cfg, seed=0) for w in worlds]
    t0 = time.perf_counter()
    for core in cores:
        fly(core, pilot)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="generalist")
    ap.add_argument("--suite", type=Path, default=ROOT / "eval" / "suites" / "heldout")
    ap.add_argument("--worlds", type=int, default=6, help="the suite's first worlds, in name order")
    ap.add_argument("--envs", type=int, default=8, help="drones per world")
    ap.add_argument("--movers", type=int, default=4, help="movers added for the second half (at 2 m/s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-steps", type=int, help="control steps per episode (default: the policy's, 8 s)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    for flag in ("worlds", "envs", "repeats", *(("max_steps",) if args.max_steps is not None else ())):
        if getattr(args, flag) < 1:
            ap.error(f"--{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    policy, _ = load_pilot(args.checkpoint)
    env_cfg = policy.env_cfg.for_evaluation()
    if args.max_steps is not None:
        env_cfg = dataclasses.replace(env_cfg, max_episode_steps=args.max_steps)
    files = sorted(args.suite.glob("*.json"))[:args.worlds]
    if not files:
        ap.error(f"--suite {args.suite}: no .json worlds")
    static = [load_world(f) for f in files]
    moving = [add_movers(WorldConfig(moving=args.movers, moving_speed=2.0), w, np.random.default_rng(i))
              for i, w in enumerate(static)]
    results: dict[str, Any] = {"checkpoint": args.checkpoint, "worlds": [f.stem for f in files], "envs": args.envs}
    print(f"{args.checkpoint}: {len(files)} worlds x {args.envs} drones, one episode each, {args.repeats} repeats")
    print(f"{'worlds':<16}{'unshielded s':>14}{'shielded s':>12}{'ratio':>8}{'checked':>10}{'replaced':>10}")
    for name, worlds in (("static", static), (f"{args.movers} movers", moving)):
        plain, guarded = [], []
        shield = SafetyShield(policy, ShieldConfig())
        for r in range(args.repeats + 1):  # repeat 0 warms up
            t_plain = _flights(policy, worlds, env_cfg, policy.drone_cfg, args.envs)
            shield.commands = shield.shielded = shield.for_posts = 0
            t_guard = _flights(shield, worlds, env_cfg, policy.drone_cfg, args.envs)
            if r:
                plain.append(t_plain)
                guarded.append(t_guard)
        row = {"unshielded_s": median(plain), "shielded_s": median(guarded),
               "ratio": median(g / p for g, p in zip(guarded, plain, strict=True)),
               "commands_checked": shield.commands, "commands_replaced": shield.shielded}
        results[name] = row
        print(f"{name:<16}{row['unshielded_s']:>14.2f}{row['shielded_s']:>12.2f}{row['ratio']:>8.2f}"
              f"{row['commands_checked']:>10}{row['commands_replaced']:>10}")
    if args.json:
        atomic_write(args.json, json.dumps(results, indent=2).encode())
    return results


if __name__ == "__main__":
    main()
