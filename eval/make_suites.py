"""Write the frozen evaluation suites under eval/suites/ (run once; the files are committed).

heldout/  6 styles x densities (15, 25, 34 cylinders in 14 x 14 m) x 2 seeds, start (0, 0), goal
          (10, 10): worlds no training run sees (seeds 900000+, training draws from SeedSequence spawns).
paper/    the six Figure-2 styles at the paper's density (34), one world each.
structures/  the "structures" style (walls, bends, arcs; beyond Figure 2) x the same densities x 4 seeds.
switchbacks/ the "switchbacks" style (walls from alternate arena walls; beyond Figure 2), the same grid.

    python eval/make_suites.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from drone_nav.config.world import WORLD_STYLES, WorldConfig
from drone_nav.world import generate, save_world

ROOT = Path(__file__).resolve().parent / "suites"
DENSITIES = (15, 25, 34)
SEEDS = (900_001, 900_002)
STRUCTURE_SEEDS = (900_001, 900_002, 900_003, 900_004)


def _grid(styles: tuple[str, ...], seeds: tuple[int, ...], sub: str) -> None:
    """One world per style x density x seed under ``sub``, named ``style-count-seed``."""
    for style in styles:
        for count in DENSITIES:
            for seed in seeds:
                cfg = dataclasses.replace(WorldConfig(), style=style, count=count)
                w = generate(cfg, np.random.default_rng(seed)).replace(name=f"{style}-{count}-{seed}")
                save_world(w, ROOT / sub / f"{w.name}.json")


def main() -> None:
    for sub in ("heldout", "paper", "structures", "switchbacks"):
        (ROOT / sub).mkdir(parents=True, exist_ok=True)
    _grid(WORLD_STYLES, SEEDS, "heldout")
    for style in WORLD_STYLES:
        w = generate(dataclasses.replace(WorldConfig(), style=style), np.random.default_rng(800_000))
        save_world(w.replace(name=f"paper-{style}"), ROOT / "paper" / f"paper-{style}.json")
    _grid(("structures",), STRUCTURE_SEEDS, "structures")
    _grid(("switchbacks",), STRUCTURE_SEEDS, "switchbacks")
    print(f"wrote {len(list((ROOT / 'heldout').glob('*.json')))} held-out, "
          f"{len(list((ROOT / 'paper').glob('*.json')))} paper, "
          f"{len(list((ROOT / 'structures').glob('*.json')))} structures and "
          f"{len(list((ROOT / 'switchbacks').glob('*.json')))} switchbacks worlds under {ROOT}")

if __name__ == "__main__":
    main()
