"""Run bookkeeping: everything a training run writes into its directory, in one place.

A run directory holds ``config.json`` (the resolved run config, its world and backend), ``metrics.csv``
(one row per PPO iteration, columns :data:`METRIC_FIELDS`), TensorBoard events under ``tb/`` (if
``tensorboard`` is installed), ``reward_curve.png`` (per-episode return and its 10-episode moving average,
the paper's Fig. 10), ``checkpoints/latest.pt`` (every iteration), ``checkpoints/best.pt`` (the best
evaluation: success, then time to goal) and, after DAgger, ``dagger.csv`` and ``checkpoints/dagger.pt``.
Checkpoints are written atomically (:mod:`drone_nav.rl.checkpoint`).
"""

from __future__ import annotations

import csv
import datetime
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from drone_nav import task
from drone_nav.rl.checkpoint import save_checkpoint
from drone_nav.usage import check_output_dir

METRIC_FIELDS = ["iteration", "frames", "time_s", "fps", "collect_s", "update_s", "eval_s", "episodes", "return_mean",
                 "success", "collision", "out_of_bounds", "timeout", "world_cylinders", "loss_objective",
                 "loss_critic", "loss_entropy", "entropy", "loss_anchor", "lr", "action_std",
                 *[f"reward/{k}" for k in task.REWARD_TERMS],
                 "eval_success", "eval_collision", "eval_timeout", "eval_return", "eval_time_to_goal",
                 "broadcast_s", "transfer_s", "worker_collect_s", "policy_lag", "eval_out_of_bounds", "flown_cells",
                 "reference_starts", "practice"]
"""Columns of metrics.csv (units: s, frames, fractions; ``reward/<term>`` mean weighted reward per step).
``time_s`` and ``fps`` count collection and update; ``eval_s`` is the evaluation's own wall time; ``flown_cells``
the spread-start cells the failed evaluation flights added to this batch's (``EnvConfig.spread_flown``);
``reference_starts`` is 1 (0: the world has no plan) on the first batch with the starts from the fast flight, two
iterations after the one whose evaluation first solved the world (``EnvConfig.spread_reference_after_solve``);
``practice`` is 1 on a row whose batch and evaluation flew the practice map, 0 on the map itself
(``PPOConfig.practice_shrink``; empty without practice): the run's last evaluation always flies the map itself, so
a run that ends while practising has 0 on its last row."""


class RunDir:
    """The directory of one run; :meth:`open` creates it (only once everything is built and checked)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.checkpoints = self.path / "checkpoints"
        self._metrics_file: Any = None
        self._metrics: csv.DictWriter | None = None
        self._writer: Any = None

    def open(self, config: dict[str, Any], start_iteration: int) -> None:
        """Create the directory, write ``config.json``, open ``metrics.csv`` keeping the rows of the first
        ``start_iteration`` iterations (those past a resumed checkpoint go), and TensorBoard."""
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        (self.path / "config.json").write_text(json.dumps(config, indent=2))
        self._metrics_file, self._metrics = open_metrics(self.path / "metrics.csv", start_iteration)
        self._writer = make_writer(self.path)

    def log(self, row: dict[str, Any], frames: int) -> None:
        """Append one iteration's row to metrics.csv (flushed) and its finite numbers to TensorBoard."""
        assert self._metrics is not None, "RunDir.open first"
        self._metrics.writerow(row)
        self._metrics_file.flush()
        if self._writer is not None:
            for k, v in row.items():
                if k != "iteration" and isinstance(v, (int, float)) and math.isfinite(v):
                    self._writer.add_scalar(k if "/" in k else f"train/{k}", v, frames)

    def save(self, name: str, state: dict[str, Any]) -> Path:
        """Write checkpoint ``checkpoints/<name>`` atomically; returns its path."""
        path = self.checkpoints / name
        save_checkpoint(path, state)
        return path

    def plot(self, returns: list[float]) -> None:
        """Redraw ``reward_curve.png``."""
        plot_reward_curve(returns, self.path / "reward_curve.png")

    def close(self) -> None:
        """Close metrics.csv and TensorBoard (idempotent)."""
        if self._metrics_file is not None:
            self._metrics_file.close()
            self._metrics_file = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def open_metrics(path: Path, keep_iterations: int) -> tuple[Any, csv.DictWriter]:
    """metrics.csv for appending, truncated to the first ``keep_iterations`` rows (rows past a checkpoint go)."""
    rows: list[dict[str, str]] = []
    if keep_iterations and path.exists():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["iteration"]) < keep_iterations]
    f = open(path, "w", newline="")  # noqa: SIM115 -- kept open for the whole run
    writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    f.flush()
    return f, writer


def make_writer(run_dir: Path) -> Any:
    """A TensorBoard SummaryWriter, or None when the ``tensorboard`` package is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(run_dir / "tb"))


def plot_reward_curve(returns: list[float], path: Path) -> None:
    """Per-episode return and its 10-episode moving average (Fig. 10 style) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    r = np.asarray(returns, dtype=float)
    if r.size:
        ax.plot(np.arange(r.size), r, lw=0.5, alpha=0.4, label="episode return")
        k = min(10, r.size)
        ax.plot(np.arange(k - 1, r.size), np.convolve(r, np.ones(k) / k, mode="valid"), lw=1.5,
                label="10-episode average")
        ax.legend()
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def new_run_dir(root: Path = Path("runs")) -> Path:
    """``runs/<timestamp>``, with a -2, -3, ... suffix when a run started in the same second."""
    base = root / datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    check_output_dir("--run-dir", path)
    return path
