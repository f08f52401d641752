"""The route check (``PPOConfig.route_check``): once a map is solved, a long way found is set against a practised one.

A specialist settles on its way round the posts where it first learns to fly, and keeps it. On three of ten fresh
random maps the default preset's policy goes round the clutter through open ground, a path 16-39 % longer than the
minimum-time reference's, and other seeds take the same way; practising the map on thinner posts first (every map,
not only the tight ones) makes it take the reference's way on two of the three, but costs the first solve on easy
maps (train/README.md, "Practising every map, for the way it takes"). So a run with ``route_check`` does that only
where the way turns out long:

1. the run trains as without the check up to its first evaluation at ``solve_success`` and stops there;
2. it flies the evaluation's episodes (deterministic): where the median path of those that arrive
   (:func:`path_ratio`) is at most ``route_check`` times the shortest way, it trains on as without the check;
3. else a second policy trains from scratch in ``RUN/practised`` with every map practised (the preset with
   ``practice_below_slack`` lifted), up to its own first solve (at most ``route_check_frames``);
4. where the practised policy's way is within ``route_check``, the run goes on with it, to where
   ``frames_after_solve`` stops it: it is moved up into ``RUN`` (the first goes to ``RUN/plain``);
5. where it is long too, and with ``route_check_reference`` (and ``EnvConfig.spread_reference`` > 0), a third
   policy trains from scratch in ``RUN/reference``: practised as the second, and with its share of spread-out
   starts from the minimum-time flight from its first batch (``spread_reference_after_solve`` false for it), so it
   meets the fast way from the start on, which neither long way met before its solve. Where its way is within
   ``route_check`` the run goes on with it (moved up into ``RUN``; the first and ``practised`` go to ``RUN/plain``);
6. otherwise (or where a trial did not solve the map) the first trains on, as without the check (the trials'
   directories stay, for inspection): two long ways at the solve differ by little that lasts (random-940005: 1.25
   and 1.24 at the solve, 3.43 s and 3.71 s trained on; train/README.md).

The decision is written into the run's config (``config.json``, checkpoints: key ``route_check``) and the run's
summary; a run interrupted anywhere resumes with ``--resume RUN`` (a trial in progress resumes from its own
checkpoint). Frames and the solve of the summary are the kept policy's own; ``route_check`` lists every trial's.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from drone_nav import task
from drone_nav.config import DroneConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import drone_config_from_dict, env_config_from_dict
from drone_nav.envs.core import NavCore
from drone_nav.envs.sources import MixedWorlds
from drone_nav.flights import Pilot, fly
from drone_nav.rl import loop
from drone_nav.rl.checkpoint import load_checkpoint, save_checkpoint
from drone_nav.rl.loop import LoopOptions
from drone_nav.rl.policy import PolicyPilot
from drone_nav.rl.run import RunDir
from drone_nav.world import widest_slack
from drone_nav.world.layout import World
from drone_nav.world.solvable import path_length_lower_bound, polyline_length

TRIAL_DIR = "practised"
"""Where the second policy (every map practised) trains, inside the run directory."""
REFERENCE_DIR = "reference"
"""Where the third policy (practised, and starts from the minimum-time flight from its first batch) trains."""
PLAIN_DIR = "plain"
"""Where the first policy goes when the practised one is kept."""


def path_ratio(world: World, pilot: Pilot, cfg: PPOConfig, env_cfg: Any, drone_cfg: DroneConfig) -> float:
    """The median, over the evaluation's episodes (``cfg.eval_episodes``, ``cfg.eval_seed``; deterministic for a
    policy) that arrive, of the horizontal path flown from the start to the goal disc over the shortest way there
    (:func:`~drone_nav.world.solvable.path_length_lower_bound` for the drone's footprint, less the goal radius);
    inf when none arrives."""
    footprint = drone_cfg.airframe.footprint_radius
    shortest = path_length_lower_bound(world, footprint)
    if shortest is None:
        return math.inf
    core = NavCore(world, cfg.eval_episodes, env_cfg=env_cfg.for_evaluation(), drone_cfg=drone_cfg,
                   nthread=cfg.env_threads, seed=cfg.eval_seed)
    f = fly(core, pilot)
    paths = [polyline_length(f.pos[i, :f.steps[i] + 1, :2]) for i in np.flatnonzero(f.outcome == task.ARRIVED)]
    if not paths:
        return math.inf
    return float(np.median(paths)) / max(shortest - world.goal_radius, 1e-6)


def applies(config: dict[str, Any], world: World | MixedWorlds, opts: LoopOptions) -> bool:
    """Whether the route check runs for this run: ``route_check`` set, one static map that the preset does not
    already practise (``practice_below_slack``), PPO from scratch (no DAgger, no ``--init-from``) collected in this
    process, and no ``--target-success`` (which stops the run at the solve anyway)."""
    cfg = PPOConfig.from_dict(config["ppo"])
    if cfg.route_check is None or not isinstance(world, World) or opts.ray is not None:
        return False
    if "imitation" in config or config.get("init_from") or opts.target_success is not None:
        return False
    if cfg.practice_below_slack is None:  # every map is practised already: the trial would be the run itself
        return False
    footprint = drone_config_from_dict(config.get("controller")).airframe.footprint_radius  # as the loop's gate
    return widest_slack(world, footprint) >= cfg.practice_below_slack


@dataclasses.dataclass
class _Solve:
    """How a phase that trains to the first solve ended."""

    ckpt: dict[str, Any] | None = None
    """The checkpoint at the solve (None: the budget ended first, or this invocation did)."""
    ended: dict[str, Any] | None = None
    """The loop's summary when the phase ended unsolved: its budget ran out, or ``--stop-after`` ended this
    invocation (``stopped``)."""
    stopped: bool = False
    """``--stop-after`` ended this invocation before the solve: the run resumes later (``--resume``)."""


def train(config: dict[str, Any], world: World | MixedWorlds, run: RunDir, ckpt: dict[str, Any] | None,
          opts: LoopOptions) -> dict[str, Any]:
    """:func:`drone_nav.rl.loop.train` with the route check (the module docstring) where it :func:`applies` and is
    not yet decided (``config`` has no ``route_check`` record); returns the run summary, with the record."""
    if "route_check" in config or not applies(config, world, opts):
        summary = loop.train(config, world, run, ckpt, opts)
        return {**summary, **({"route_check": config["route_check"]} if "route_check" in config else {})}
    assert isinstance(world, World)
    cfg = PPOConfig.from_dict(config["ppo"])
    say = _notice(opts)
    first = _to_solve(config, world, run, ckpt, opts)
    if first.ckpt is None:  # unsolved in the whole budget (nothing to choose), or stopped by --stop-after
        assert first.ended is not None
        return first.ended
    ratio_a = _ratio(world, first.ckpt)
    record: dict[str, Any] = {"threshold": cfg.route_check, "plain": _trial_record(first.ckpt, ratio_a),
                              "practised": None, "reference": None, "kept": "plain"}
    if ratio_a <= cfg.route_check:
        say(f"route check: the solved policy flies {ratio_a:.2f}x the shortest way (route_check = "
            f"{cfg.route_check}): it trains on")
        return _go_on(config, record, world, run, first.ckpt, opts)
    long_way = f"over route_check = {cfg.route_check}"
    say(f"route check: the solved policy flies {ratio_a:.2f}x the shortest way ({long_way}): a second policy trains "
        f"from scratch in {run.path / TRIAL_DIR}, the map practised with its posts {cfg.practice_shrink} m thinner "
        f"first, up to its own solve (at most {cfg.route_check_frames} frames); the run goes on with it if its way "
        "is within route_check")
    trials = [(TRIAL_DIR, False)]
    if cfg.route_check_reference and env_config_from_dict(config["env"]).spread_reference > 0:
        trials.append((REFERENCE_DIR, True))
    for name, reference in trials:
        trial_dir = run.path / name
        trial_ckpt = _latest(trial_dir)
        trial_config = trial_ckpt["config"] if trial_ckpt is not None else trial_config_of(config, reference)
        solve = _to_solve(trial_config, world, RunDir(trial_dir), trial_ckpt, opts)
        if solve.stopped:
            assert solve.ended is not None
            return solve.ended
        if solve.ckpt is None:
            record[name] = {"path_ratio": None, "solved_frames": None, "frames": _frames(_latest(trial_dir))}
            say(f"route check: the {name} policy did not solve the map: the first trains on")
            return _go_on(config, record, world, run, first.ckpt, opts)
        ratio_b = _ratio(world, solve.ckpt)
        record[name] = _trial_record(solve.ckpt, ratio_b)
        if ratio_b <= cfg.route_check:
            break
        if name == TRIAL_DIR and len(trials) > 1:
            say(f"route check: the practised policy flies {ratio_b:.2f}x the shortest way, {long_way} too: a third "
                f"trains from scratch in {run.path / REFERENCE_DIR}, practised and with starts from the minimum-time "
                "flight from its first batch")
    else:  # every trial long too: the first, which had the head start, trains on
        say(f"route check: the trials fly {long_way} too: the first trains on")
        return _go_on(config, record, world, run, first.ckpt, opts)
    record["kept"] = name
    say(f"route check: the {name} policy flies {ratio_b:.2f}x the shortest way: the run goes on with it (the first "
        f"is now in {run.path / PLAIN_DIR})")
    # The trial run's own budget again (route_check_frames capped it) and the decision, written into its
    # checkpoint before it moves up: a run cut short from here on resumes as the kept one.
    kept = copy.deepcopy(trial_config)
    kept["ppo"]["total_frames"] = config["ppo"]["total_frames"]
    kept["route_check"] = record
    solve.ckpt["config"] = kept
    save_checkpoint(trial_dir / "checkpoints" / "latest.pt", solve.ckpt)
    promote(run.path, name)
    return _go_on(kept, record, world, run, _latest(run.path), opts)


def trial_config_of(config: dict[str, Any], reference: bool = False) -> dict[str, Any]:
    """A trial policy's config: ``config`` with every map practised (``practice_below_slack`` lifted), no route
    check of its own, and a budget of ``route_check_frames``; with ``reference`` (the third policy) the starts from
    the minimum-time flight from its first batch (``spread_reference_after_solve`` false)."""
    cfg = PPOConfig.from_dict(config["ppo"])
    out = copy.deepcopy(config)
    budget = max(cfg.frames_per_batch, min(cfg.total_frames, cfg.route_check_frames))
    out["ppo"] = PPOConfig.from_dict({**out["ppo"], "practice_below_slack": None, "route_check": None,
                                      "total_frames": budget}).to_dict()
    if reference:
        out["env"]["spread_reference_after_solve"] = False
    return out


def promote(path: Path, trial_name: str = TRIAL_DIR) -> None:
    """Move the run directory's files into ``PLAIN_DIR`` and the kept trial's (``trial_name``: ``TRIAL_DIR`` or
    ``REFERENCE_DIR``) up in their place.

    Each step is a rename: the first policy's files (and a trial not kept) gather in ``PLAIN_DIR.partial``, renamed
    ``PLAIN_DIR`` once all are there, then the trial's move up and its directory goes. A promotion cut short is
    finished by calling this again (``--resume`` does, :func:`finish_promotion`): nothing is lost or moved twice."""
    plain, partial, trial = path / PLAIN_DIR, path / f"{PLAIN_DIR}.partial", path / trial_name
    if not plain.exists():
        partial.mkdir(exist_ok=True)
        for entry in sorted(path.iterdir()):
            if entry.name not in (PLAIN_DIR, partial.name, trial_name):
                entry.rename(partial / entry.name)
        partial.rename(plain)
    if trial.exists():
        for entry in sorted(trial.iterdir()):
            entry.rename(path / entry.name)
        trial.rmdir()


def finish_promotion(path: Path) -> bool:
    """Finish a :func:`promote` of run directory ``path`` that was cut short (True), else do nothing (False).

    A third policy (``REFERENCE_DIR``) trains only once the second's way was long, and a promotion moves the
    second into ``PLAIN_DIR`` with the first: so where ``REFERENCE_DIR`` is there, it is the one moving up."""
    trial_name = REFERENCE_DIR if (path / REFERENCE_DIR).is_dir() else TRIAL_DIR
    started = (path / f"{PLAIN_DIR}.partial").is_dir() or (
        (path / PLAIN_DIR).is_dir() and (path / trial_name).is_dir())
    if started:
        promote(path, trial_name)
    return started


# ---------------------------------------------------------------------------------------------- the steps
def _notice(opts: LoopOptions) -> Callable[[str], None]:
    """A one-line notice to stderr (when the progress bar is on)."""
    def say(text: str) -> None:
        if opts.progress:
            print(text, file=sys.stderr, flush=True)
    return say


def _latest(path: Path) -> dict[str, Any] | None:
    f = path / "checkpoints" / "latest.pt"
    return load_checkpoint(f) if f.is_file() else None


def _frames(ckpt: dict[str, Any] | None) -> int:
    return 0 if ckpt is None else int(ckpt["frames"])


def _trial_record(ckpt: dict[str, Any], ratio: float) -> dict[str, Any]:
    return {"path_ratio": round(ratio, 4) if math.isfinite(ratio) else None,
            "solved_frames": ckpt["history"]["solved_frames"], "frames": int(ckpt["frames"])}


def _ratio(world: World, ckpt: dict[str, Any]) -> float:
    """:func:`path_ratio` of the checkpoint's policy, under the configs it was trained with."""
    pilot = PolicyPilot.from_state(ckpt)
    return path_ratio(world, pilot, pilot.ppo_cfg, pilot.env_cfg, pilot.drone_cfg)


def _to_solve(config: dict[str, Any], world: World, run: RunDir, ckpt: dict[str, Any] | None,
              opts: LoopOptions) -> _Solve:
    """Train ``config``'s run (resumed from ``ckpt``) up to its first solve, where it stops."""
    if ckpt is not None and ckpt["history"].get("solved_frames") is not None:
        return _Solve(ckpt=ckpt)
    summary = loop.train(config, world, run, ckpt, dataclasses.replace(opts, stop_at_solve=True))
    if summary["solved_frames"] is not None:
        return _Solve(ckpt=_latest(run.path))
    # Fewer iterations than the budget's: --stop-after ended this invocation first.
    return _Solve(ended=summary, stopped=summary["iterations"] < PPOConfig.from_dict(config["ppo"]).iterations)


def _go_on(config: dict[str, Any], record: dict[str, Any], world: World, run: RunDir, ckpt: dict[str, Any] | None,
           opts: LoopOptions) -> dict[str, Any]:
    """Train the kept policy on (``ckpt``: its checkpoint at the solve) with the decision in its config."""
    assert ckpt is not None
    decided = {**copy.deepcopy(config), "route_check": record}
    return {**loop.train(decided, world, run, ckpt, opts), "route_check": record}
