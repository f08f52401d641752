"""Success and goal overshoot against latency, for several checkpoints and the baseline, in one run.

Each pilot flies ``--episodes`` episodes of one world at each latency (observation and action latency
both set to L, rounded to 20 ms control periods; nominal drone), and keeps flying ``--hold`` s after
arrival so the overshoot past the goal is measured (``drone_nav.eval --hold``). Prints a table, writes
the JSON and a two-panel plot.

    python eval/latency_sweep.py --checkpoint paper=runs/A/checkpoints/best.pt \\
        --checkpoint randomized=runs/B/checkpoints/best.pt --baseline \\
        --latencies 0 0.02 0.04 0.06 0.08 0.1 --json out.json --plot docs/figures/latency_overshoot.png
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
    ap.add_argument("--expert", action="store_true", help="also fly the privileged expert")
    ap.add_argument("--latencies", type=float, nargs="+", default=[0.0, 0.02, 0.04, 0.06, 0.08, 0.1])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--hold", type=float, default=2.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--from-json", type=Path, help="only re-plot a JSON this script wrote")
    args = ap.parse_args()
    if args.from_json is not None:
        if args.plot is None:
            ap.error("--from-json needs --plot")
        plot(json.loads(args.from_json.read_text()), args.plot)
        return
    try:
        pilots = pilot_flags(args.checkpoint, args.baseline, args.expert)
    except ValueError as err:
        ap.error(str(err))
    res: dict[str, Any] = {"latencies_s": args.latencies, "hold_s": args.hold, "episodes": args.episodes, "pilots": {}}
    for label, flags in pilots:
        rows = []
        for lat in args.latencies:
            doc = eval_main([*flags, "--episodes", str(args.episodes), "--latency", str(lat), "--hold", str(args.hold)])
            o = doc["overall"]
            rows.append({"latency_s": lat, **{k: o.get(k) for k in (
                "success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal_s", "mean_overshoot_m",
                "max_overshoot_m", "hold_collision_rate", "max_speed_mps")}})
        res["pilots"][label] = rows
    print(f"{'pilot':<12}{'latency ms':>11}{'success':>9}{'t_goal s':>9}{'overshoot m':>12}{'max m':>7}{'hold hit':>9}")
    for label, rows in res["pilots"].items():
        for r in rows:
            def f(v: Any, fmt: str = ".2f") -> str:
                return "-" if v is None else format(v, fmt)
            print(f"{label:<12}{r['latency_s'] * 1000:>11.0f}{f(r['success_rate']):>9}{f(r['mean_time_to_goal_s']):>9}"
                  f"{f(r['mean_overshoot_m']):>12}{f(r['max_overshoot_m']):>7}{f(r['hold_collision_rate']):>9}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    if args.plot:
        plot(res, args.plot)


def plot(res: dict[str, Any], path: Path) -> None:
    """Time to goal (with success) and overshoot against latency, one colour per pilot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    for (label, rows), colour in zip(res["pilots"].items(), plt.rcParams["axes.prop_cycle"].by_key()["color"],
                                     strict=False):
        ms = [r["latency_s"] * 1000 for r in rows]
        a.plot(ms, [r["mean_time_to_goal_s"] or float("nan") for r in rows], "o-", color=colour,
               label=f"{label} (success {min(r['success_rate'] for r in rows):.0%}"
                     f"–{max(r['success_rate'] for r in rows):.0%})")
        b.plot(ms, [r["mean_overshoot_m"] if r["mean_overshoot_m"] is not None else float("nan") for r in rows],
               "o-", color=colour, label=f"{label}: mean")
        b.plot(ms, [r["max_overshoot_m"] if r["max_overshoot_m"] is not None else float("nan") for r in rows],
               "x--", color=colour, alpha=0.6, label=f"{label}: max")
    a.set(xlabel="observation + action latency, ms (each)", ylabel="mean time to goal, s")
    b.set(xlabel="observation + action latency, ms (each)",
          ylabel=f"overshoot past the goal, m ({res['hold_s']:g} s hold)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"plot: {path}")


if __name__ == "__main__":
    main()
