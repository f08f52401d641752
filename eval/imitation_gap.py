"""Where a DAgger student departs from its teacher: the command error along the student's own flights, by the
gap to the nearest moving cylinder (or, ``--by clearance``, to the nearest cylinder of any kind), and what each
failed episode ran into.

The student (a checkpoint trained with ``[imitation]``) flies every world of the suite (movers placed as
``drone_nav.eval --suite S --moving M --moving-speed V --seed K`` places them); at every control step its
preset's teacher (``[imitation.expert]``, which sees the map and the movers) labels the state, as a DAgger round
would. Prints, per band of the footprint-to-surface gap to the nearest mover, the share of steps and the RMS
difference between the two commands (m/s); then the outcomes, a collision counted against a mover when a mover
was the nearest obstacle (the drone's footprint edge to the cylinder surface) at the collision step.

    python eval/imitation_gap.py --checkpoint runs/X/checkpoints/best.pt --suite eval/suites/heldout \\
        --moving 4 --moving-speed 2 --episodes 5 --seed 0 --json gap.json
    python eval/imitation_gap.py --checkpoint runs/X/checkpoints/best.pt --suite eval/suites/handmade \\
        --moving 0 --by clearance     # close to the posts, static worlds
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from drone_nav import task
from drone_nav.config.preset import imitation_configs
from drone_nav.envs.core import NavCore
from drone_nav.eval import suite_worlds
from drone_nav.expert import ExpertPilot
from drone_nav.flights import Pilot
from drone_nav.rl.checkpoint import CheckpointError, load_checkpoint
from drone_nav.rl.policy import PolicyPilot

BANDS_M = (0.0, 0.25, 0.5, 1.0, 2.0, float("inf"))
"""Edges of the gap bands, m (by mover gap, the last band also holds the steps of worlds without movers)."""
BY = ("mover", "clearance")
"""What the bands measure: the footprint-to-surface gap to the nearest mover, or to the nearest cylinder."""


def imitation_gap(state: dict[str, Any], worlds: list[Any], episodes: int, seed: int,
                  student: Pilot | None = None, by: str = "mover") -> dict[str, Any]:
    """Fly ``episodes`` per world under the checkpoint ``state``'s student (or ``student``, e.g. another pilot
    on the checkpoint's drone and observation), labelled by its teacher; the command error per band of ``by``
    (``BY``) and the outcomes (see the module docstring)."""
    if by not in BY:
        raise ValueError(f"--by: {by!r} is not one of {', '.join(BY)}")
    if not state["config"].get("imitation"):
        raise ValueError("the checkpoint has no [imitation] table: no teacher to compare the student with")
    pilot = PolicyPilot.from_state(state)
    flyer: Pilot = pilot if student is None else student
    _, ecfg = imitation_configs(state["config"]["imitation"])
    vmax = pilot.env_cfg.max_command_speed
    nb = len(BANDS_M) - 1
    sq, steps = np.zeros(nb), np.zeros(nb, dtype=np.int64)
    outcome = {"arrived": 0, "collided_mover": 0, "collided_static": 0, "out_of_bounds": 0, "timeout": 0}
    for world in worlds:
        core = NavCore(world, episodes, env_cfg=pilot.env_cfg, drone_cfg=pilot.drone_cfg, seed=seed)
        teacher = ExpertPilot(ecfg)
        obs = core.reset()
        teacher.reset(core, np.arange(episodes))
        flyer.reset(core, np.arange(episodes))
        live = np.ones(episodes, dtype=bool)
        while live.any():
            label, act = teacher(core, obs), flyer(core, obs)
            gap = core.mover_gap() if by == "mover" else core.clearance()
            band = np.clip(np.searchsorted(BANDS_M, gap, side="right") - 1, 0, nb - 1)
            err = ((label - act) ** 2).sum(axis=1) * vmax**2
            np.add.at(sq, band[live], err[live])
            np.add.at(steps, band[live], 1)
            obs, _, _, code = core.step(np.where(live[:, None], act, 0.0))
            ended = np.flatnonzero(live & (code != task.RUNNING))
            if ended.size:
                mover_nearest = core.mover_gap() <= core.clearance() + 1e-9
            for i in ended:
                live[i] = False
                c = int(code[i])
                key = {task.ARRIVED: "arrived", task.OUT_OF_BOUNDS: "out_of_bounds", task.TIMEOUT: "timeout"}.get(
                    c, "collided_mover" if mover_nearest[i] else "collided_static")
                outcome[key] += 1
    bands = [{"gap_m": [BANDS_M[j], BANDS_M[j + 1]], "steps": int(steps[j]),
              "share": float(steps[j] / max(steps.sum(), 1)),
              "rms_command_error_mps": float(np.sqrt(sq[j] / steps[j])) if steps[j] else None} for j in range(nb)]
    return {"episodes": len(worlds) * episodes, "by": by, "outcomes": outcome, "bands": bands}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--suite", default="eval/suites/heldout")
    ap.add_argument("--moving", type=int, default=4)
    ap.add_argument("--moving-speed", type=float, default=2.0)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--by", choices=BY, default="mover",
                    help="band the steps by the gap to the nearest mover, or to the nearest cylinder of any kind")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {args.episodes}")
    try:
        state = load_checkpoint(args.checkpoint)
        res = imitation_gap(state, suite_worlds(args.suite, args.moving, args.moving_speed, args.seed),
                            args.episodes, args.seed, by=args.by)
    except (ValueError, OSError, CheckpointError) as err:  # UsageError and ConfigError are ValueErrors
        ap.error(str(err))
    res.update(checkpoint=str(args.checkpoint), suite=args.suite, moving=args.moving,
               moving_speed_mps=args.moving_speed, seed=args.seed)
    what = "mover" if args.by == "mover" else "cylinder"
    print(f"{f'gap to the nearest {what}, m':<30}{'steps':>8}{'share':>8}{'RMS command error, m/s':>25}")
    for b in res["bands"]:
        lo, hi = b["gap_m"]
        rms = "-" if b["rms_command_error_mps"] is None else f"{b['rms_command_error_mps']:.3f}"
        print(f"{f'[{lo:g}, {hi:g})':<30}{b['steps']:>8}{b['share']:>8.3f}{rms:>25}")
    o = res["outcomes"]
    print(f"{res['episodes']} episodes: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in o.items()))
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(res, indent=2))
        tmp.replace(args.json)
    return res


if __name__ == "__main__":
    main()
