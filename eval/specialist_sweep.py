"""Per-world specialists (issue 13, points 2-3): train one policy per world with a preset, fly it, print the table.

For each world: ``python -m drone_nav.train --world-file W --target-success 0.95`` (stops at the first
evaluation with >= 95 % deterministic success, or at the budget), then ``python -m drone_nav.eval`` of its
best.pt beside the PID baseline and the privileged expert (100 episodes each). The table gives frames and
wall time to 95 %, success, time to goal, and time over the acceleration-aware bound (``accel_bound_s``,
under the run's own controller envelope); with a preset that practises tight maps on thinner posts
(``practice_shrink``), the map's widest way's slack a side and the frames practised.

    python eval/specialist_sweep.py --suite eval/suites/paper --random 10 --out runs/sweep
    python eval/specialist_sweep.py --world eval/suites/paper/paper-lattice.json --preset paper

``--full-budget`` trains every world as a user runs the preset (unchanged): up to ``--frames``, or until the
preset's ``frames_after_solve`` stops a solved run (the default: 3 M frames past its first evaluation at
>= 95 %), and still reports the first evaluation at ``--target`` (frames, wall s) from the run's metrics.csv.

``--extra-frames N`` (a second pass over a finished sweep) resumes every world's run for N more frames
after its solve and flies its best.pt again (best = highest success, then the fastest): how fast the
specialist gets once it has found the way (columns ``+N``).

``--random K`` adds K freshly generated random-style worlds (seeds ``--random-seed`` + 0 .. K-1, listed in
the table; never used to tune anything). A benchmark, not a test: each world can take minutes. The JSON
written to ``--out``/sweep.json holds every row; an interrupted sweep skips worlds already in it.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _fresh_random(k: int, seed0: int, out: Path) -> list[Path]:
    from drone_nav.config.world import WorldConfig
    from drone_nav.world import generate, save_world

    paths = []
    for i in range(k):
        seed = seed0 + i
        w = generate(dataclasses.replace(WorldConfig(), style="random"), np.random.default_rng(seed))
        p = out / "worlds" / f"random-{seed}.json"
        p.parent.mkdir(parents=True, exist_ok=True)
        save_world(w.replace(name=f"random-{seed}"), p)
        paths.append(p)
    return paths


def _run(cmd: list[str]) -> str:
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stderr[-2000:]}")
    return res.stdout


def _summary(stdout: str) -> dict[str, Any]:
    """The JSON summary train prints last."""
    start = stdout.rindex("\n{") + 1 if "\n{" in stdout else stdout.index("{")
    return json.loads(stdout[start:])


def sweep_world(world: Path, args: argparse.Namespace) -> dict[str, Any]:
    run_dir = args.out / world.stem
    if run_dir.exists():  # an interrupted world of this sweep: start it again
        shutil.rmtree(run_dir)
    preset = ["--preset-file", str(args.preset_file)] if args.preset_file else ["--preset", args.preset]
    stop = [] if args.full_budget else ["--target-success", str(args.target)]
    train = _summary(_run([sys.executable, "-m", "drone_nav.train", *preset, "--world-file", str(world), *stop,
                           "--total-frames", str(args.frames), "--seed", str(args.seed), "--run-dir",
                           str(run_dir), "--no-progress"]))
    ev_json = run_dir / "eval.json"
    o = _evaluate(run_dir, world, args.episodes, ev_json, args.min_time)
    doc = json.loads(ev_json.read_text())
    first = first_solve(run_dir / "metrics.csv", args.target)
    row = {"world": world.stem, "solved": first is not None, "frames": train["frames"],
           "solved_frames": None if first is None else first[0], "train_s": train["time_s"],
           "solved_s": None if first is None else first[1], "success": o["success_rate"],
           "collision": o["collision_rate"], "time_s": o["mean_time_to_goal_s"],
           "accel_bound_s": doc["worlds"][0]["accel_bound_s"], "over_accel": o.get("time_over_accel_bound"),
           "max_speed": o.get("max_speed_mps"), **practice_columns(train)}
    if args.min_time:
        row.update(min_time_s=doc["worlds"][0]["min_time_s"], over_min_time=o.get("time_over_min_time"),
                   path_over_min_time=o.get("path_over_min_time"))
    for kind in ("pid", "expert") if args.baselines else ():
        b_json = run_dir / f"{kind}.json"
        _run([sys.executable, "-m", "drone_nav.eval", "--checkpoint", str(run_dir / "checkpoints" / "best.pt"),
              "--baseline", kind, "--layout", str(world), "--episodes", str(args.episodes), "--json", str(b_json),
              *(["--expert-law", args.expert_law] if kind == "expert" and args.expert_law else [])])
        bo = json.loads(b_json.read_text())["pilots"]["baseline"]["overall"]
        row[f"{kind}_success"], row[f"{kind}_time_s"] = bo["success_rate"], bo["mean_time_to_goal_s"]
    return row


def practice_columns(train: dict[str, Any]) -> dict[str, Any]:
    """From train's summary (``PPOConfig.practice_shrink``): the map's widest way's slack a side (m; None where not
    measured) and the frames it practised on thinner posts (0 where it did not; None where practice is off); with
    ``PPOConfig.route_check``, the first policy's path over the shortest way at its solve (``route_plain``), the
    practised policy's where one was trained (``route_practised``), the third's (``route_reference``, practised
    with the fast flight's starts from its first batch), which the run kept (``route_kept``) and the frames of the
    policies it dropped (``route_dropped_frames``, beside the kept one's ``frames``)."""
    out = {"slack_m": train.get("widest_slack_m"), "practice_frames": train.get("practice_frames")}
    rc = train.get("route_check")
    if rc:
        trial, third = rc.get("practised"), rc.get("reference")
        dropped = sum((rc.get(k) or {}).get("frames", 0) for k in ("plain", "practised", "reference")
                      if k != rc["kept"])
        out.update(route_plain=rc["plain"]["path_ratio"], route_trial=trial is not None,
                   route_practised=(trial or {}).get("path_ratio"), route_reference=(third or {}).get("path_ratio"),
                   route_third=third is not None, route_kept=rc["kept"], route_dropped_frames=dropped)
    return out


def first_solve(metrics: Path, target: float) -> tuple[int, float] | None:
    """(frames, wall s) of the first logged evaluation of the map (not of a practice map, ``PPOConfig.practice_shrink``)
    with success >= ``target`` in a run's metrics.csv."""
    with metrics.open() as f:
        for rec in csv.DictReader(f):
            if rec.get("eval_success") and rec.get("practice") != "1.0" and float(rec["eval_success"]) >= target:
                return int(rec["frames"]), float(rec["time_s"])
    return None


def _evaluate(run_dir: Path, world: Path, episodes: int, out: Path, min_time: bool = False) -> dict[str, Any]:
    _run([sys.executable, "-m", "drone_nav.eval", "--checkpoint", str(run_dir / "checkpoints" / "best.pt"),
          "--layout", str(world), "--episodes", str(episodes), "--json", str(out),
          *(["--min-time"] if min_time else [])])
    return json.loads(out.read_text())["overall"]


def speed_pass(row: dict[str, Any], world: Path, args: argparse.Namespace) -> None:
    """Resume ``row``'s run for ``args.extra_frames`` more frames, fly best.pt again, add the ``speed_*`` keys."""
    run_dir = args.out / world.stem
    total = int(row["frames"]) + args.extra_frames
    train = _summary(_run([sys.executable, "-m", "drone_nav.train", "--resume", str(run_dir), "--total-frames",
                           str(total), "--no-progress"]))
    o = _evaluate(run_dir, world, args.episodes, run_dir / "eval_speed.json", args.min_time)
    row.update(speed_frames=train["frames"], speed_train_s=train["time_s"], speed_success=o["success_rate"],
               speed_time_s=o["mean_time_to_goal_s"], speed_over_accel=o.get("time_over_accel_bound"),
               speed_max_speed=o.get("max_speed_mps"), speed_over_min_time=o.get("time_over_min_time"))


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def _slack(m: float | None) -> str:
    """The widest way's slack a side (``drone_nav.world.widest_slack``, measured up to 1 m), or - where not measured."""
    return "-" if m is None else ("≥ 1.00 m" if m >= 1.0 else f"{m:.2f} m")


def _route(r: dict[str, Any]) -> str:
    """``PPOConfig.route_check``: the first policy's path over the shortest way, the practised one's and the third's
    (where trained), and the one kept, e.g. ``1.41 > 1.01 practised``, ``1.33 > 1.30 > 1.20 reference``; - without
    the check."""
    if "route_kept" not in r:
        return "-"
    trial = f" > {_fmt(r.get('route_practised'), '.2f')}" if r.get("route_trial") else ""
    third = f" > {_fmt(r.get('route_reference'), '.2f')}" if r.get("route_third") else ""
    return f"{_fmt(r.get('route_plain'), '.2f')}{trial}{third} {r['route_kept']}"


def print_table(rows: list[dict[str, Any]]) -> None:
    head = (f"{'world':<22}{'95 % at':>9}{'(wall s)':>9}{'frames':>10}{'train s':>9}{'success':>9}{'coll':>6}"
            f"{'time s':>8}{'bound s':>9}{'x bound':>9}{'ref s':>7}{'x ref':>7}{'path x':>7}{'vmax':>6}{'pid s':>7}"
            f"{'expert s':>9}{'slack':>10}{'practised':>10}{'route':>30}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['world']:<22}{_fmt(r.get('solved_frames'), 'd'):>9}{_fmt(r.get('solved_s'), '.0f'):>9}"
              f"{r['frames']:>10}{r['train_s']:>9.0f}"
              f"{r['success']:>9.2f}{r['collision']:>6.2f}{_fmt(r['time_s'], '.2f'):>8}"
              f"{_fmt(r['accel_bound_s'], '.2f'):>9}{_fmt(r['over_accel'], '.2f'):>9}"
              f"{_fmt(r.get('min_time_s'), '.2f'):>7}{_fmt(r.get('over_min_time'), '.2f'):>7}"
              f"{_fmt(r.get('path_over_min_time'), '.2f'):>7}{_fmt(r['max_speed'], '.1f'):>6}"
              f"{_fmt(r.get('pid_time_s'), '.2f'):>7}{_fmt(r.get('expert_time_s'), '.2f'):>9}"
              f"{_slack(r.get('slack_m')):>10}{_fmt(r.get('practice_frames') or None, 'd'):>10}{_route(r):>30}")
    if any("speed_frames" in r for r in rows):
        print(f"\n{'world':<22}{'frames':>10}{'success':>9}{'time s':>8}{'x bound':>9}{'vmax':>6}"
              "   (after the extra frames)")
        for r in rows:
            if "speed_frames" in r:
                print(f"{r['world']:<22}{r['speed_frames']:>10}{r['speed_success']:>9.2f}"
                      f"{_fmt(r['speed_time_s'], '.2f'):>8}{_fmt(r['speed_over_accel'], '.2f'):>9}"
                      f"{_fmt(r['speed_max_speed'], '.1f'):>6}")
    solved = sum(r["solved"] for r in rows)
    print(f"{solved} of {len(rows)} worlds reached the target success within the budget")


def print_markdown(rows: list[dict[str, Any]]) -> None:
    """The table as Markdown (docs/figures.md's form); times in s, speeds in m/s."""
    print("| world | ≥ 95 % after | wall | trained | success | time to goal | × accel bound | min-time reference "
          "| × reference | path × reference's | max speed | PID | expert | slack | practised | route check |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        f = r.get("solved_frames")
        solved = "not within the budget" if f is None else f"{f / 1e6:.2f} M frames"
        wall = "-" if r.get("solved_s") is None else f"{r['solved_s']:.0f} s"
        pid = ("-" if "pid_success" not in r else
               f"{100 * r['pid_success']:.0f} % / {_fmt(r['pid_time_s'], '.2f')} s")
        expert = ("-" if "expert_success" not in r else
                  f"{100 * r['expert_success']:.0f} % / {_fmt(r['expert_time_s'], '.2f')} s")
        print(f"| {r['world']} | {solved} | {wall} | {r['frames'] / 1e6:.2f} M | {100 * r['success']:.0f} % | "
              f"{_fmt(r['time_s'], '.2f')} s | "
              f"{_fmt(r['over_accel'], '.2f')} | {_fmt(r.get('min_time_s'), '.2f')} s | "
              f"{_fmt(r.get('over_min_time'), '.2f')} | {_fmt(r.get('path_over_min_time'), '.2f')} | "
              f"{_fmt(r['max_speed'], '.1f')} m/s | {pid} | {expert} | {_slack(r.get('slack_m'))} | "
              f"{'-' if not r.get('practice_frames') else format(r['practice_frames'] / 1e6, '.2f') + ' M frames'} | "
              f"{_route(r)} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", type=Path, action="append", default=[], help="directory of world files")
    ap.add_argument("--world", type=Path, action="append", default=[], help="one world file (repeatable)")
    ap.add_argument("--random", type=int, default=0, help="also K fresh random-style worlds")
    ap.add_argument("--random-seed", type=int, default=700_001, help="seed of the first fresh random world")
    ap.add_argument("--preset", default="fast", help="preset name (train/NAME.toml)")
    ap.add_argument("--preset-file", type=Path, default=None, help="preset file instead of --preset")
    ap.add_argument("--frames", type=int, default=5_000_000, help="training budget per world, frames")
    ap.add_argument("--target", type=float, default=0.95, help="stop training at this evaluation success")
    ap.add_argument("--full-budget", action="store_true", help="train every world as the preset runs "
                    "(unchanged, as a user would: up to --frames, or until its frames_after_solve stops it) "
                    "instead of stopping at --target; the table still gives the frames and wall time of the "
                    "first evaluation at --target")
    ap.add_argument("--seed", type=int, default=0, help="training seed (one run per world)")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes per pilot")
    ap.add_argument("--min-time", action="store_true", help="also solve each world's minimum-time reference "
                    "(drone_nav.eval --min-time) and give the time over it")
    ap.add_argument("--no-baselines", dest="baselines", action="store_false", help="skip the pid/expert flights")
    ap.add_argument("--expert-law", choices=("track", "trace", "mintime"), default=None,
                    help="the expert's law (drone_nav.eval --expert-law; default: ExpertConfig's, track)")
    ap.add_argument("--out", type=Path, default=Path("runs/sweep"), help="run directories and sweep.json")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown too")
    ap.add_argument("--extra-frames", type=int, default=0, help="second pass: resume each finished world for N "
                    "more frames and fly it again")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    worlds = [*args.world, *(p for s in args.suite for p in sorted(s.glob("*.json")))]
    worlds += _fresh_random(args.random, args.random_seed, args.out)
    if not worlds:
        ap.error("give --suite, --world and/or --random")
    store = args.out / "sweep.json"
    rows: list[dict[str, Any]] = json.loads(store.read_text()) if store.exists() else []
    done = {r["world"] for r in rows}
    for w in worlds:
        if w.stem in done:
            row = next(r for r in rows if r["world"] == w.stem)
            if args.extra_frames and "speed_frames" not in row:
                speed_pass(row, w, args)
                store.write_text(json.dumps(rows, indent=2))
                print(f"speed {w.stem}: {row}", flush=True)
            continue
        rows.append(sweep_world(w, args))
        store.write_text(json.dumps(rows, indent=2))
        print(f"done {w.stem}: {rows[-1]}", flush=True)
    print_table(rows)
    if args.markdown:
        print_markdown(rows)


if __name__ == "__main__":
    main()
