"""Where a training run's time goes: collect, update and evaluation, against the TorchRL env's own rollout rate.

    python -m drone_nav.train --stop-after 4 --no-progress --run-dir /tmp/x     # fast preset, 4 iterations
    python eval/bench_train_shares.py /tmp/x

Reads the run's metrics.csv (collect_s, update_s per iteration; best of the iterations) and its latest
checkpoint, then measures, interleaved and best of 3: the TorchRL env (``DroneNavBatchEnv``) at the run's
``num_envs`` under random actions for one episode length, and one training evaluation (``eval_episodes``
deterministic episodes on the run's evaluation env). Prints the shares of collect / update / evaluation per
``eval_every`` iterations and the end-to-end frames/s as a fraction of the env's rollout rate. Only
measures; the training loop is drone_nav/train.py.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import torch

from drone_nav.envs.core import NavCore
from drone_nav.envs.torchrl_env import DroneNavBatchEnv
from drone_nav.rl.checkpoint import load_checkpoint
from drone_nav.rl.evaluate import evaluate
from drone_nav.rl.policy import PolicyPilot
from drone_nav.world import default_world


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    state = load_checkpoint(args.run_dir / "checkpoints" / "latest.pt")
    pilot = PolicyPilot.from_state(state)
    env_cfg, ppo = pilot.env_cfg, pilot.ppo_cfg
    if state["config"].get("world_source", {}).get("kind", "default") not in ("default", None):
        print("note: the evaluation here flies the default world, not the run's world source")
    torch.set_num_threads(ppo.torch_threads)
    n, steps = ppo.num_envs, env_cfg.max_episode_steps
    tenv = DroneNavBatchEnv(num_envs=n, env_cfg=env_cfg)
    tenv.rollout(5, break_when_any_done=False)
    eval_core = NavCore(default_world(), ppo.eval_episodes, env_cfg=env_cfg.for_evaluation(), seed=ppo.eval_seed)
    evaluate(eval_core, pilot, seed=ppo.eval_seed)  # warm-up
    roll, ev_s = 0.0, float("inf")
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        tenv.rollout(steps, break_when_any_done=False)
        roll = max(roll, n * steps / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        evaluate(eval_core, pilot, seed=ppo.eval_seed)
        ev_s = min(ev_s, time.perf_counter() - t0)
    with open(args.run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    collect, update = min(float(r["collect_s"]) for r in rows), min(float(r["update_s"]) for r in rows)
    fpb, k = ppo.frames_per_batch, max(1, ppo.eval_every)
    cycle = k * (collect + update) + (ev_s if ppo.eval_every else 0.0)
    print(f"TorchRL env rollout, N={n}, random actions: {roll:.0f} steps/s (best of {args.repeats})")
    print(f"one training evaluation ({ppo.eval_episodes} episodes): {ev_s:.2f} s (best of {args.repeats})")
    print(f"iteration: collect {collect:.2f} s ({fpb / collect:.0f} frames/s), update {update:.2f} s "
          f"(best of {len(rows)} iterations)")
    print(f"per {k} iterations + 1 evaluation: collect {k * collect / cycle:.0%}, update {k * update / cycle:.0%}, "
          f"evaluation {(cycle - k * (collect + update)) / cycle:.0%}")
    e2e = k * fpb / cycle
    print(f"end-to-end {e2e:.0f} frames/s = {e2e / roll:.2f}x the env rollout (metrics.csv fps, without evaluation: "
          f"{fpb / (collect + update):.0f} = {fpb / (collect + update) / roll:.2f}x)")


if __name__ == "__main__":
    main()
