"""How tight and how winding are a suite's worlds against a preset's training worlds? Two measures, compared.

A world's slack (:func:`drone_nav.world.widest_slack`) is the most the drone's footprint could grow, a side, and
still fly from start to goal: 0.14 m where every way through is a 1.0 m gap between posts, 1 m (the cap) in open
worlds. Its way back (:func:`drone_nav.world.way_back`) is how many metres of the shortest way head more than 90
degrees from the goal (a chicane's U-turn; 0 in most worlds). A preset's training worlds are sampled as its
``[world]`` table draws them (every density band of a curriculum equally: ``MixedWorlds.sample`` without a level);
each suite world is then given the share of those training worlds at least as tight as it ("coverage": 0 % says
that training never flew so narrow a way) and, where it has a way back, the share with at least as long a one.

    python eval/slack_coverage.py --preset train/generalist_structures.toml --suite eval/suites/handmade
    python eval/slack_coverage.py --preset A.toml --preset B.toml --suite eval/suites/heldout --worlds 300 --json F

Prints, per preset, the quantiles of the training slack, the share of training worlds below a few slacks and with a
way back; then, per suite world, its slack, way back and each preset's coverage of both.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from drone_nav.config import ConfigError
from drone_nav.config.airframe import AirframeConfig
from drone_nav.config.preset import load_preset
from drone_nav.envs.sources import MixedWorlds, world_source
from drone_nav.eval import suite_worlds
from drone_nav.usage import UsageError
from drone_nav.world import World, WorldError, way_back, widest_slack

MOST_M = 1.0
"""Slacks are found up to this many metres a side (wider ways count as this)."""
BELOW_M = (0.1, 0.2, 0.3, 0.5)
"""The training share below each of these slacks is printed, m."""
BACK_M = (0.5, 2.0)
"""... and the share with a way back longer than these, m."""


def slack(world: World, footprint: float) -> float:
    """The world's widest-way slack, m (0 when there is no way at all)."""
    s = widest_slack(world, footprint, most=MOST_M)
    return 0.0 if s is None else float(s)


def back(world: World, footprint: float) -> float:
    """Metres of the world's shortest way heading away from the goal (0 when there is no way at all)."""
    b = way_back(world, footprint)
    return 0.0 if b is None else float(b)


def training_measures(source: MixedWorlds, n: int, seed: int, footprint: float) -> tuple[np.ndarray, np.ndarray]:
    """Slacks and ways back of ``n`` worlds drawn from ``source`` with ``seed``, each (n,) m."""
    rng = np.random.default_rng(seed)
    worlds = [source.sample(rng) for _ in range(n)]
    return np.array([slack(w, footprint) for w in worlds]), np.array([back(w, footprint) for w in worlds])


def coverage(train: np.ndarray, world_slack: float) -> float:
    """Share of the training slacks ``train`` at or below ``world_slack`` (as tight or tighter)."""
    return float(np.mean(train <= world_slack + 1e-9))


def back_coverage(train: np.ndarray, world_back: float) -> float | None:
    """Share of the training ways back ``train`` at least ``world_back`` long; None where the world has none."""
    return None if world_back <= 0.0 else float(np.mean(train >= world_back - 1e-9))


def report(presets: list[Path], suites: list[str], n: int, seed: int) -> dict[str, Any]:
    """The figures :func:`main` prints, as a dict (JSON-ready). Raises UsageError naming the bad argument."""
    footprint = AirframeConfig().footprint_radius
    train: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for p in presets:
        preset = load_preset(p)
        if preset.world is None:
            raise UsageError("--preset", f"{p} has no [world] table: its worlds come from the command line")
        source = world_source({"kind": "mixed", **preset.world})
        assert isinstance(source, MixedWorlds)
        train[str(p)] = training_measures(source, n, seed, footprint)
    rows = []
    for suite, w in ((s, w) for s in suites for w in suite_worlds(s)):
        ws, wb = slack(w, footprint), back(w, footprint)
        rows.append({"suite": suite, "name": w.name, "slack_m": ws, "way_back_m": wb,
                     "coverage": {p: coverage(t[0], ws) for p, t in train.items()},
                     "back_coverage": {p: back_coverage(t[1], wb) for p, t in train.items()}})
    return {
        "footprint_m": footprint, "most_m": MOST_M, "worlds_per_preset": n, "seed": seed,
        "presets": {p: {"quantiles_m": {f"{q:g}": float(np.quantile(t[0], q)) for q in (0.05, 0.25, 0.5)},
                        "share_below": {f"{b:g}": float(np.mean(t[0] < b)) for b in BELOW_M},
                        "share_back_over": {f"{b:g}": float(np.mean(t[1] > b)) for b in BACK_M}}
                    for p, t in train.items()},
        "worlds": rows,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", action="append", type=Path, required=True,
                    help="a preset with a [world] table (repeat to compare)")
    ap.add_argument("--suite", action="append", default=[], help="a suite directory or style:seed (repeatable)")
    ap.add_argument("--worlds", type=int, default=200, help="training worlds sampled per preset")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if args.worlds < 1:
        ap.error(f"--worlds must be >= 1, got {args.worlds}")
    try:
        doc = report(args.preset, args.suite, args.worlds, args.seed)
    except (UsageError, ConfigError, WorldError) as err:  # a bad preset or suite: named, no traceback
        ap.error(str(err))
    names = list(doc["presets"])
    print(f"footprint {doc['footprint_m']:.4f} m; slack capped at {MOST_M:g} m; {args.worlds} training worlds each")
    for i, p in enumerate(names):
        d = doc["presets"][p]
        q = "  ".join(f"q{float(k) * 100:.0f} {v:.2f}" for k, v in d["quantiles_m"].items())
        b = "  ".join(f"<{k} m {v * 100:.1f} %" for k, v in d["share_below"].items())
        r = "  ".join(f">{k} m {v * 100:.1f} %" for k, v in d["share_back_over"].items())
        print(f"[{i}] {p}: slack {q} m; {b}; way back {r}")
    if doc["worlds"]:
        print(f"{'world':<34}{'slack m':>8}" + "".join(f"{f'cov[{i}]':>9}" for i in range(len(names)))
              + f"{'back m':>8}" + "".join(f"{f'bcov[{i}]':>9}" for i in range(len(names))))
        for w in doc["worlds"]:
            bc = ["-" if w["back_coverage"][p] is None else f"{w['back_coverage'][p] * 100:.1f}%" for p in names]
            print(f"{w['name']:<34}{w['slack_m']:>8.2f}" + "".join(f"{w['coverage'][p] * 100:>8.1f}%" for p in names)
                  + f"{w['way_back_m']:>8.2f}" + "".join(f"{c:>9}" for c in bc))
    if args.json:
        from drone_nav.world.files import atomic_write

        atomic_write(args.json, (json.dumps(doc, indent=1) + "\n").encode())
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
