"""PPO end to end against the TorchRL env's own rollout rate, measured in one run (issue 16).

    python eval/bench_train.py [--iterations 8] [--repeats 2] [--preset fast]

Interleaved, ``--repeats`` rounds of: the TorchRL env (``DroneNavBatchEnv``, the preset's env and
``num_envs``, random actions) for one episode length; then a training run of the preset for
``--iterations`` iterations with the evaluation in a worker process (``--background-eval on``), and one
with it in turn (``off``), each a fresh ``python -m drone_nav.train`` process. A run's end-to-end rate is
its frames over its loop time from its own metrics.csv: collection + update of every iteration, plus the
evaluations it waited for (all of them in turn; only the last with the worker, whose others overlap the
next collection). Best of the rounds. The last line is the end-to-end rate with the worker as a fraction of
the rollout rate.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from drone_nav.config.preset import load_preset
from drone_nav.envs.torchrl_env import DroneNavBatchEnv

ROOT = Path(__file__).resolve().parent.parent


def rollout_rate(preset: Path) -> float:
    """TorchRL env steps/s (all drones) for one episode length under random actions."""
    p = load_preset(preset)
    torch.set_num_threads(p.ppo.torch_threads)
    env = DroneNavBatchEnv(num_envs=p.ppo.num_envs, env_cfg=p.env, nthread=p.ppo.env_threads)
    env.rollout(5, break_when_any_done=False)
    steps = p.env.max_episode_steps
    t0 = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return p.ppo.num_envs * steps / (time.perf_counter() - t0)


def training_rate(preset: Path, iterations: int, background: str) -> tuple[float, float, float]:
    """(end-to-end frames/s, evaluation seconds waited for, process wall s) of a fresh training run."""
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "drone_nav.train", "--preset-file", str(preset), "--stop-after",
                        str(iterations), "--no-progress", "--background-eval", background, "--run-dir", str(run)],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(ROOT)})
        wall = time.perf_counter() - t0
        with open(run / "metrics.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    busy = sum(float(r["collect_s"]) + float(r["update_s"]) for r in rows)
    evals = [float(r["eval_s"]) for r in rows if r["eval_s"]]
    waited = sum(evals) if background == "off" else evals[-1]
    frames = int(rows[-1]["frames"])  # a fresh run: every frame it collected
    return frames / (busy + waited), waited, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="fast", help="preset name in train/ (default fast)")
    ap.add_argument("--iterations", type=int, default=8, help="PPO iterations per training run")
    ap.add_argument("--repeats", type=int, default=2, help="interleaved rounds (best of)")
    a = ap.parse_args()
    preset = ROOT / "train" / f"{a.preset}.toml"
    best = {"rollout": 0.0, "on": 0.0, "off": 0.0}
    for r in range(a.repeats):
        roll = rollout_rate(preset)
        best["rollout"] = max(best["rollout"], roll)
        line = f"round {r}: rollout {roll:8.0f} steps/s"
        for bg in ("on", "off"):
            fps, waited, wall = training_rate(preset, a.iterations, bg)
            best[bg] = max(best[bg], fps)
            line += (f" | eval {bg:3s}: end to end {fps:7.0f} frames/s (evaluation waited {waited:5.1f} s, "
                     f"process {wall:5.1f} s)")
        print(line, flush=True)
    print(f"best of {a.repeats}: rollout {best['rollout']:.0f} steps/s, end to end with the evaluation worker "
          f"{best['on']:.0f}, in turn {best['off']:.0f} frames/s (worker/in turn {best['on'] / best['off']:.2f}x)")
    print(f"PPO end to end / TorchRL env rollout: {best['on'] / best['rollout']:.2f}x "
          f"(evaluation in turn: {best['off'] / best['rollout']:.2f}x)")


if __name__ == "__main__":
    main()
