"""Benchmark of the task environments: control steps/s with random actions, and the ratio to raw physics.

For N = 1, 64, 256 on all cores, in one run:
  physics   BatchSimulation.step_control only (controller inside mj_step, no task code)
  env       NavCore.step + partial resets (observation, reward terms, termination), fixed world
  env+gen   the same with a freshly generated world per episode (reset cost included)
  torchrl   DroneNavBatchEnv.rollout (TensorDict overhead included), fixed world
and the per-episode reset cost (world generation + geometry write + set_const).

    python eval/bench_env.py [--steps 300] [--sizes 1 64 256] [--repeats 3] [--json OUT]

Each figure is the best of ``--repeats`` rounds that run physics, env, env+gen and torchrl in turn.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from drone_nav.config.env import EnvConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import GeneratedWorlds, NavCore
from drone_nav.world import default_world


def env_rate(core: NavCore, steps: int, rng: np.random.Generator) -> float:
    """Env steps/s of ``core`` (all its environments) under random actions with partial resets."""
    core.reset()
    actions = rng.uniform(-1, 1, (steps, core.nsim, 2))
    t0 = time.perf_counter()
    for k in range(steps):
        _, _, _, code = core.step(actions[k])
        done = np.flatnonzero(code != 0)
        if done.size:
            core.reset(done)
    return core.nsim * steps / (time.perf_counter() - t0)


def _run_physics(core: NavCore, steps: int) -> float:
    core.reset()
    core.sim.set_setpoints(np.zeros((core.nsim, 2)))
    t0 = time.perf_counter()
    for _ in range(steps):
        core.sim.step_control(1)
    return core.nsim * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="control steps per measurement")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 256])
    ap.add_argument("--obs-mode", default="paper", choices=["paper", "ranger"])
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats of physics/env/gen/torchrl, best kept")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    cfg = EnvConfig(obs_mode=args.obs_mode)
    rows = []
    for n in args.sizes:
        steps = max(50, args.steps // max(1, n // 64)) if n > 64 else args.steps
        from drone_nav.envs.torchrl_env import DroneNavBatchEnv

        fixed = NavCore(default_world(), n, env_cfg=cfg, seed=0)
        generating = NavCore(GeneratedWorlds(WorldConfig()), n, env_cfg=cfg, seed=0)
        tenv = DroneNavBatchEnv(num_envs=n, env_cfg=cfg)
        tenv.rollout(5, break_when_any_done=False)
        _run_physics(fixed, 10)
        env_rate(fixed, 10, rng)  # warm-up (numba compilation of the task loops)

        def torchrl_rate(tenv: DroneNavBatchEnv = tenv, n: int = n, steps: int = steps) -> float:
            t0 = time.perf_counter()
            tenv.rollout(steps, break_when_any_done=False)
            return n * steps / (time.perf_counter() - t0)

        phys = env = gen = trl = 0.0
        for _ in range(args.repeats):  # interleaved, best of each: the ratios come from the same minutes
            phys = max(phys, _run_physics(fixed, steps))
            env = max(env, env_rate(fixed, steps, rng))
            gen = max(gen, env_rate(generating, steps, rng))
            trl = max(trl, torchrl_rate())
        rows.append({"num_envs": n, "physics_steps_per_s": phys, "env_steps_per_s": env,
                     "env_generated_steps_per_s": gen, "torchrl_steps_per_s": trl,
                     "env_over_physics": env / phys, "generated_over_fixed": gen / env})
    # Reset cost, per episode, with and without a new world.
    core = NavCore(GeneratedWorlds(WorldConfig()), 64, env_cfg=cfg, seed=0)
    t0 = time.perf_counter()
    for i in range(64):
        core.reset(np.array([i]))
    gen_reset_ms = (time.perf_counter() - t0) / 64 * 1e3
    core = NavCore(default_world(), 64, env_cfg=cfg, seed=0)
    t0 = time.perf_counter()
    for i in range(64):
        core.reset(np.array([i]))
    fixed_reset_ms = (time.perf_counter() - t0) / 64 * 1e3

    print(f"obs_mode={args.obs_mode}; control steps/s (1 step = 0.02 s = 20 physics steps), random actions")
    print(f"{'N':>5} {'physics':>10} {'env':>10} {'env/phys':>9} {'env+gen':>10} {'gen/fixed':>9} {'torchrl':>10}")
    for r in rows:
        print(f"{r['num_envs']:>5} {r['physics_steps_per_s']:>10.0f} {r['env_steps_per_s']:>10.0f} "
              f"{r['env_over_physics']:>9.2f} {r['env_generated_steps_per_s']:>10.0f} "
              f"{r['generated_over_fixed']:>9.2f} {r['torchrl_steps_per_s']:>10.0f}")
    print(f"reset per episode: fixed world {fixed_reset_ms:.2f} ms, new generated world {gen_reset_ms:.2f} ms")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "reset_ms": {"fixed": fixed_reset_ms, "generated": gen_reset_ms}}, f, indent=2)


if __name__ == "__main__":
    main()
