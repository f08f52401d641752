"""Success against the speed of moving obstacles, on a frozen suite, in one run.

Every world of the suite gets ``--moving`` moving cylinders (seeded per world, the same places and
headings at every speed), all at speed v; each pilot flies ``--episodes`` episodes per world per speed
(``drone_nav.eval --moving M --moving-speed v``). Prints a table, writes the JSON and a plot.

    python eval/speed_curve.py --checkpoint moving=runs/X/checkpoints/best.pt --checkpoint static=CKPT \\
        --baseline --suite eval/suites/heldout --speeds 0 0.5 1 1.5 2 --json out.json --plot speed.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from drone_nav.eval import main as eval_main
from drone_nav.eval import pilot_flags


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", action="append", default=[], metavar="LABEL=PATH")
    ap.add_argument("--baseline", action="store_true", help="also fly the planner + PID baseline")
    ap.add_argument("--expert", action="store_true", help="also fly the privileged expert (sees the movers)")
    ap.add_argument("--suite", default="eval/suites/heldout")
    ap.add_argument("--moving", type=int, default=4)
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5, 2.0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--add", type=Path, action="append", default=[], metavar="JSON",
                    help="pilots of an earlier run of this script to show beside these (same suite, movers, "
                         "speeds and episodes)")
    args = ap.parse_args()
    try:
        pilots = pilot_flags(args.checkpoint, args.baseline, args.expert) if (
            args.checkpoint or args.baseline or args.expert or not args.add) else []
    except ValueError as err:
        ap.error(str(err))
    res: dict[str, Any] = {"suite": args.suite, "moving": args.moving, "episodes_per_world": args.episodes,
                           "speeds_mps": args.speeds, "pilots": {}}
    for path in args.add:
        old = json.loads(path.read_text())
        same = {k: old.get(k) for k in ("suite", "moving", "episodes_per_world", "speeds_mps")}
        mine = {k: res[k] for k in same}
        if same != mine:
            ap.error(f"--add {path}: recorded with {same}, this run is {mine}")
        res["pilots"].update(old["pilots"])
    for label, flags in pilots:
        rows = []
        for v in args.speeds:
            doc = eval_main([*flags, "--suite", args.suite, "--episodes", str(args.episodes),
                             "--moving", str(args.moving), "--moving-speed", str(v)])
            o = doc["overall"]
            rows.append({"speed_mps": v, **{k: o[k] for k in ("success_rate", "collision_rate", "timeout_rate",
                                                              "mean_time_to_goal_s", "episodes")}})
        res["pilots"][label] = rows
    print(f"{'pilot':<12}" + "".join(f"{v:>8.1f}" for v in args.speeds) + "   (success at obstacle speed, m/s)")
    for label, rows in res["pilots"].items():
        print(f"{label:<12}" + "".join(f"{r['success_rate']:>8.2f}" for r in rows))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4))
        for label, rows in res["pilots"].items():
            ax.plot([r["speed_mps"] for r in rows], [r["success_rate"] for r in rows], "o-", label=label)
        ax.set(xlabel=f"speed of the {args.moving} moving cylinders, m/s", ylabel="success rate",
               ylim=(-0.02, 1.02), title=f"{Path(args.suite).name}: {args.episodes} episodes per world and speed")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
