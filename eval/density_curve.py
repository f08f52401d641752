"""Success rate against obstacle density from an eval JSON of the held-out suite (eval/suites/heldout).

World names there are ``<style>-<count>-<seed>``. Prints a table and writes a plot.

    python -m drone_nav.eval --checkpoint CKPT --suite eval/suites/heldout --episodes 20 --json heldout.json
    python eval/density_curve.py heldout.json --plot docs/figures/generalist_density.png
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("json", help="eval JSON (schema drone_nav.eval/1)")
    ap.add_argument("--pilot", default=None, help="'policy' or 'baseline' (default: the primary pilot)")
    ap.add_argument("--plot", default=None, help="write the curve here (PNG)")
    args = ap.parse_args()
    with open(args.json) as f:
        doc = json.load(f)
    worlds = doc["pilots"][args.pilot]["worlds"] if args.pilot else doc["worlds"]
    by: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for w in worlds:
        style, count, _ = w["name"].rsplit("-", 2)
        by[style][int(count)].append(w["success_rate"])
        by["all"][int(count)].append(w["success_rate"])
    counts = sorted({c for d in by.values() for c in d})
    print(f"{'style':<14}" + "".join(f"{c:>8}" for c in counts))
    for style, d in sorted(by.items()):
        print(f"{style:<14}" + "".join(f"{sum(d[c]) / len(d[c]):>8.2f}" if c in d else f"{'-':>8}" for c in counts))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4))
        for style, d in sorted(by.items()):
            xs = sorted(d)
            ax.plot([x / 196.0 for x in xs], [sum(d[x]) / len(d[x]) for x in xs], "o-",
                    lw=3 if style == "all" else 1, label=style)
        ax.set(xlabel="density (cylinders per m², 14 x 14 m area)", ylabel="success rate", ylim=(-0.02, 1.02),
               title="held-out worlds: success vs density")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
