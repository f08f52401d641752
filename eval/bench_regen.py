"""Training throughput with a new world every episode vs one fixed world (issue 6 benchmark), in one run.

Trains the generalist preset (range rays, 64 drones, 25,600 frames per iteration) for ``--iterations``
iterations three ways, alternating, and reports frames/s over the iterations after the first:
  mixed   the preset's world source: a freshly generated world of a random style and 8-40 cylinders for
          every episode (generation, geometry upload and set_const at every reset)
  fixed   one generated random-style world (34 cylinders) for every episode (a model with 34 cylinder
          slots; the mixed source compiles 54, parked below the floor when unused)

    python eval/bench_regen.py [--preset train/generalist.toml] [--iterations 5] [--repeats 2]
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
from pathlib import Path
from statistics import median

import numpy as np

from drone_nav.train import PRESET_DIR
from drone_nav.train import main as train_main


def _fps(run: Path) -> float:
    with open(run / "metrics.csv") as f:
        rows = list(csv.DictReader(f))[1:]
    return 25600 * len(rows) / sum(float(r["collect_s"]) + float(r["update_s"]) for r in rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", type=Path, default=PRESET_DIR / "generalist.toml")
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    from drone_nav.config.world import WorldConfig
    from drone_nav.world import generate, save_world

    res: dict[str, list[float]] = {"mixed": [], "fixed": []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        world = generate(WorldConfig(style="random", count=34), np.random.default_rng(0))
        wfile = tmp / "fixed.json"
        save_world(world, wfile)
        frames = str(args.iterations * 25600)
        for _ in range(args.repeats):
            for kind in res:
                run = tmp / f"{kind}_{len(res[kind])}"
                extra = {"mixed": [], "fixed": ["--world-file", str(wfile)]}
                train_main(["--preset-file", str(args.preset), "--run-dir", str(run), "--no-progress",
                            "--total-frames", frames, *extra[kind]])
                res[kind].append(_fps(run))
    out = {k: {"frames_per_s": median(v), "runs": v} for k, v in res.items()}
    for k, v in out.items():
        print(f"{k:8s} {v['frames_per_s']:8.0f} frames/s (runs {[round(x) for x in v['runs']]})")
    print(f"mixed / fixed = {out['mixed']['frames_per_s'] / out['fixed']['frames_per_s']:.3f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
