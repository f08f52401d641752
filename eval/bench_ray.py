"""Benchmark of the Ray backend against local training, in one run (``--backend ray``, docs/distributed.md).

    python eval/bench_ray.py throughput [--iterations 6] [--json OUT]
    python eval/bench_ray.py learning [--seeds 0 1 2] [--frames 1000000] [--workers 2] [--json OUT]

throughput: the fast preset (64 drones, 12,800 frames per iteration) trained locally, on Ray with 1 worker
  and with 2 workers; frames/s over the iterations after the first (start-up excluded) and, for Ray, the
  per-iteration weight broadcast, the slowest worker's own collection time, the rest of the collection
  wait (serialisation, transfer, scheduling: "transfer") and the batch size in bytes, from metrics.csv.
learning: final deterministic success (100 episodes) and time to goal of the fast preset per seed,
  local vs Ray, same seed and config (the learning curves should agree statistically, not bitwise:
  each worker draws its own random streams).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import tempfile
import time
from pathlib import Path
from statistics import mean
from typing import Any

from drone_nav.train import PRESET_DIR
from drone_nav.train import main as train_main


def _preset(tmp: Path, eval_every: int) -> Path:
    text, n = re.subn(r"(?m)^eval_every = \d+.*$", f"eval_every = {eval_every}", (PRESET_DIR / "fast.toml").read_text())
    if n != 1:
        raise RuntimeError(f"{PRESET_DIR / 'fast.toml'}: expected one 'eval_every = N' line, found {n}")
    path = tmp / f"fast_eval{eval_every}.toml"
    path.write_text(text)
    return path


def _backend_args(backend: str) -> list[str]:
    if backend == "local":
        return []
    workers = backend.removeprefix("ray")
    return ["--backend", "ray", "--ray-workers", workers]


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "metrics.csv") as f:
        return list(csv.DictReader(f))


def throughput(iterations: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        preset = _preset(tmp, 0)
        for backend in ("local", "ray1", "ray2"):
            run = tmp / backend
            t0 = time.perf_counter()
            train_main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress",
                        "--total-frames", str(iterations * 25600), *_backend_args(backend)])
            total = time.perf_counter() - t0
            rows = _rows(run)[1:]  # the first iteration includes worker start-up
            frames = sum(25600 for _ in rows)
            busy = sum(float(r["collect_s"]) + float(r["update_s"]) for r in rows)
            res: dict[str, Any] = {"frames_per_s": frames / busy,
                                   "collect_s": mean(float(r["collect_s"]) for r in rows),
                                   "update_s": mean(float(r["update_s"]) for r in rows),
                                   "process_wall_s": total, "startup_iteration_s": float(_rows(run)[0]["collect_s"])}
            if backend != "local":
                for k in ("broadcast_s", "transfer_s", "worker_collect_s"):
                    res[k] = mean(float(r[k]) for r in rows)
            out[backend] = res
    local = out["local"]["frames_per_s"]
    for k, r in out.items():
        r["vs_local"] = r["frames_per_s"] / local
        extra = "".join(f"  {m} {r[m] * 1000:7.1f} ms" for m in ("broadcast_s", "transfer_s", "worker_collect_s")
                        if m in r)
        print(f"{k:6s} {r['frames_per_s']:9.0f} frames/s ({r['vs_local']:.2f}x local)  collect {r['collect_s']:.3f} s"
              f"  update {r['update_s']:.3f} s{extra}")
    return out


def learning(seeds: list[int], frames: int, workers: int) -> dict[str, Any]:
    out: dict[str, Any] = {"frames": frames, "runs": []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        preset = _preset(tmp, 0)  # one deterministic evaluation, at the end
        for seed in seeds:
            for backend in ("local", f"ray{workers}"):
                run = tmp / f"{backend}_{seed}"
                s = train_main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress", "--seed",
                                str(seed), "--total-frames", str(frames), *_backend_args(backend)])
                ev = s["last_eval"]
                rec = {"backend": backend, "seed": seed, "success": ev["success"],
                       "time_to_goal_s": ev["mean_time_to_goal"], "train_s": s["time_s"],
                       "last_return": float(_rows(run)[-1]["return_mean"])}
                out["runs"].append(rec)
                print(json.dumps(rec), flush=True)
    for backend in ("local", f"ray{workers}"):
        rs = [r for r in out["runs"] if r["backend"] == backend]
        out[backend] = {"mean_success": mean(r["success"] for r in rs), "mean_train_s": mean(r["train_s"] for r in rs)}
        print(f"{backend}: success {[round(r['success'], 2) for r in rs]} mean {out[backend]['mean_success']:.2f}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["throughput", "learning"])
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    res = throughput(args.iterations) if args.what == "throughput" else learning(args.seeds, args.frames, args.workers)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
