"""Policy evaluation during training: N drones, one episode each, mean action (no exploration noise)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import numpy as np

from drone_nav import task
from drone_nav.envs.core import NavCore
from drone_nav.flights import Flights, Pilot, fly


@dataclass(frozen=True)
class EvalResult:
    """Outcome rates over ``episodes`` episodes (fractions in [0, 1]) and times (s)."""

    episodes: int
    """Episodes evaluated."""
    success: float
    """Fraction that arrived at the goal without collision."""
    collision: float
    """Fraction that crashed (contact or too low)."""
    out_of_bounds: float
    """Fraction that left the arena."""
    timeout: float
    """Fraction still flying at the episode limit."""
    mean_return: float
    """Mean episode return."""
    mean_time_to_goal: float
    """Mean flight time of the successful episodes, s (nan if none)."""
    failed_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False, compare=False)
    """(M, 2) m: where the episodes that did not arrive flew, every :data:`FLOWN_EVERY` s from their start to
    their end (``EnvConfig.spread_flown``); not part of :meth:`to_dict`."""

    def to_dict(self) -> dict[str, float]:
        """Plain dict of the rates and times."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "failed_xy"}


FLOWN_EVERY = 0.1
"""s between the recorded points of a failed evaluation flight (:attr:`EvalResult.failed_xy`)."""


def evaluate(core: NavCore, pilot: Pilot, seed: int | None = None) -> EvalResult:
    """Fly one episode in each of ``core``'s N drones with ``pilot`` (deterministic for a policy).

    The same flight loop as the eval CLI (:func:`drone_nav.flights.fly`), so training-time and
    CLI evaluations agree. ``seed`` reseeds the start perturbations (and worlds) first: the same
    episodes at every evaluation.
    """
    if seed is not None:
        core.seed(seed)
    f = fly(core, pilot)
    arrived = f.outcome == task.ARRIVED
    return EvalResult(
        episodes=core.nsim,
        success=float(arrived.mean()),
        collision=float((f.outcome == task.COLLISION).mean()),
        out_of_bounds=float((f.outcome == task.OUT_OF_BOUNDS).mean()),
        timeout=float((f.outcome == task.TIMEOUT).mean()),
        mean_return=float(f.returns.mean()),
        mean_time_to_goal=float(f.steps[arrived].mean() * f.dt) if arrived.any() else float("nan"),
        failed_xy=failed_flights(f, ~arrived),
    )


def failed_flights(f: Flights, failed: np.ndarray) -> np.ndarray:
    """(M, 2) m: the horizontal positions of episodes ``failed`` (N,) bool, every :data:`FLOWN_EVERY` s from
    each one's start to its end."""
    every = max(1, round(FLOWN_EVERY / f.dt))
    return np.concatenate([f.pos[i, :f.steps[i] + 1:every, :2] for i in np.flatnonzero(failed)] or [np.zeros((0, 2))])


def timed_evaluate(core: NavCore, pilot: Pilot, seed: int | None = None) -> tuple[EvalResult, float]:
    """:func:`evaluate` and the wall time it took, s (rounded to ms: metrics.csv's ``eval_s``)."""
    t = time.perf_counter()
    ev = evaluate(core, pilot, seed)
    return ev, round(time.perf_counter() - t, 3)
