"""Benchmark: the minimum-time reference (``drone_nav.mintime``) on a set of maps, as ``eval --min-time`` solves it.

For every world it prints whether the solver converged, the flight time, the path length, the least clearance
and the solver's wall time. ``--json OUT`` stores the rows; ``--against OLD.json`` (rows stored by another run,
e.g. of an older checkout put first on ``PYTHONPATH``) adds the time and wall-time ratios of this run to that one,
so that a change of the solver is judged side by side on the same maps::

    python eval/bench_mintime.py --json new.json
    PYTHONPATH=/tmp/old python eval/bench_mintime.py --json old.json
    python eval/bench_mintime.py --against old.json

Maps: the embedded default world, ``eval/suites/paper`` and ``eval/suites/handmade`` (``--suites``), and freshly
generated ones (``--generated``, ``STYLE:COUNT:RADIUS:SEED`` each; the defaults below were never tuned on).
Wall times vary with the machine: compare them only within one run or between runs made side by side.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

SUITES = Path(__file__).resolve().parent / "suites"
GENERATED = ("random:34:0.25:920000", "random:50:0.25:920001", "random:70:0.25:920002", "lattice:34:0.25:920003",
             "gaps:34:0.25:920004", "random:45:0.35:920005")
"""Fresh maps: style, cylinder count, radius (m), generator seed."""


def worlds(suites: list[str], generated: list[str]) -> list[Any]:
    """The default world, every world file of ``suites`` (folder names under eval/suites, or paths) and the
    ``generated`` specs."""
    from drone_nav.config import ConfigError
    from drone_nav.config.world import WorldConfig
    from drone_nav.world import default_world, generate, load_world

    out = [default_world()]
    for s in suites:
        folder = Path(s) if Path(s).is_dir() else SUITES / s
        if not folder.is_dir():
            raise SystemExit(f"bench_mintime: --suites {s!r}: no such folder (nor eval/suites/{s})")
        out += [load_world(f) for f in sorted(folder.glob("*.json"))]
    for spec in generated:
        try:
            style, count, radius, seed = spec.split(":")
            cfg = dataclasses.replace(WorldConfig(), style=style, count=int(count), radius=float(radius))
            int(seed)
        except (ValueError, ConfigError) as err:
            raise SystemExit(f"bench_mintime: --generated {spec!r}: need STYLE:COUNT:RADIUS:SEED ({err})") from None
        w = generate(cfg, np.random.default_rng(int(seed)))
        out.append(w.replace(name=f"{style}-{count}-{radius}-{seed}"))
    return out


def solve(world: Any) -> dict[str, Any]:
    """``eval --min-time``'s reference of ``world`` for the default drone and task, with its wall time."""
    from drone_nav.config import AirframeConfig, DroneConfig
    from drone_nav.config.env import EnvConfig
    from drone_nav.eval import min_time_reference

    t0 = time.perf_counter()
    found = min_time_reference(world, DroneConfig().controller, EnvConfig().speed_limit,
                               AirframeConfig().footprint_radius)
    wall = time.perf_counter() - t0
    if found is None:
        return {"world": world.name, "converged": False, "time_s": None, "path_m": None, "clear_m": None,
                "wall_s": wall}
    return {"world": world.name, "converged": found.converged, "time_s": found.time_s,
            "path_m": found.path_length_m, "clear_m": found.min_clearance_m, "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suites", nargs="*", default=["paper", "handmade"])
    ap.add_argument("--generated", nargs="*", default=list(GENERATED))
    ap.add_argument("--only", nargs="*", help="solve just the worlds with these names")
    ap.add_argument("--json", type=Path, help="store the rows here")
    ap.add_argument("--against", type=Path, help="rows of another run: print this run's ratios to them")
    args = ap.parse_args()
    try:
        old = {r["world"]: r for r in json.loads(args.against.read_text())} if args.against else {}
    except (OSError, ValueError, KeyError, TypeError) as err:
        ap.error(f"--against {args.against}: not rows stored by --json ({err})")
    rows = []
    print(f"{'world':<28}{'ok':>4}{'T s':>8}{'path m':>8}{'clear m':>9}{'wall s':>8}"
          + (f"{'T/old':>8}{'wall/old':>10}" if old else ""), flush=True)
    for w in worlds(args.suites, args.generated):
        if args.only and w.name not in args.only:
            continue
        r = solve(w)
        rows.append(r)
        line = (f"{r['world'][:27]:<28}{'y' if r['converged'] else 'n':>4}"
                + "".join(f"{'-' if r[k] is None else format(r[k], '.3f'):>{n}}"
                          for k, n in (("time_s", 8), ("path_m", 8), ("clear_m", 9)))
                + f"{r['wall_s']:>8.1f}")
        o = old.get(r["world"])
        if o is not None:
            ratio = (f"{r['time_s'] / o['time_s']:>8.3f}" if r["converged"] and o["converged"] else f"{'-':>8}")
            line += ratio + f"{r['wall_s'] / o['wall_s']:>10.2f}"
        print(line, flush=True)
    ok = [r for r in rows if r["converged"]]
    print(f"converged {len(ok)}/{len(rows)}, solver wall {sum(r['wall_s'] for r in rows):.1f} s in all")
    both = [(r, old[r["world"]]) for r in ok if r["world"] in old and old[r["world"]]["converged"]]
    if both:
        print(f"where both converged ({len(both)}): wall {sum(r['wall_s'] for r, _ in both):.1f} s against "
              f"{sum(o['wall_s'] for _, o in both):.1f} s; faster flight on "
              f"{sum(r['time_s'] < 0.999 * o['time_s'] for r, o in both)}, slower on "
              f"{sum(r['time_s'] > 1.001 * o['time_s'] for r, o in both)}")
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        tmp.replace(args.json)


if __name__ == "__main__":
    main()
