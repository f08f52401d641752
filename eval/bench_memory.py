"""Peak memory (RSS) of N batched environments: builds NavCore (or the TorchRL env) with N drones on the
default world, steps it, and prints the process's VmRSS / VmHWM (Linux /proc/self/status).

    python eval/bench_memory.py [--num-envs 1024] [--steps 100] [--torchrl]
"""

from __future__ import annotations

import argparse

import numpy as np


def status_mib() -> dict[str, float]:
    """VmRSS and VmHWM (peak RSS) of this process, MiB."""
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) / 1024.0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--torchrl", action="store_true", help="the TorchRL env (DroneNavBatchEnv.rollout)")
    args = ap.parse_args()
    base = status_mib()
    if args.torchrl:
        from drone_nav.envs.torchrl_env import DroneNavBatchEnv

        env = DroneNavBatchEnv(num_envs=args.num_envs)
        built = status_mib()
        env.rollout(args.steps, break_when_any_done=False)
    else:
        from drone_nav.envs.core import NavCore
        from drone_nav.world import default_world

        core = NavCore(default_world(), args.num_envs, seed=0)
        built = status_mib()
        rng = np.random.default_rng(0)
        for _ in range(args.steps):
            _, _, _, code = core.step(rng.uniform(-1, 1, (args.num_envs, 2)))
            done = np.flatnonzero(code)
            if done.size:
                core.reset(done)
    end = status_mib()
    what = "DroneNavBatchEnv" if args.torchrl else "NavCore"
    print(f"{what} N={args.num_envs}, {args.steps} steps: RSS after imports {base['VmRSS']:.0f} MiB, after building "
          f"{built['VmRSS']:.0f} MiB, after stepping {end['VmRSS']:.0f} MiB; peak (VmHWM) {end['VmHWM']:.0f} MiB")


if __name__ == "__main__":
    main()
