"""Digests of a training run, to prove a refactor changed nothing: ``python eval/run_digest.py RUN_DIR``.

Prints one SHA-256 for ``metrics.csv`` with its wall-clock columns dropped (``time_s``, ``fps``, ``collect_s``,
``update_s``, ``eval_s``, ``broadcast_s``, ``transfer_s``, ``worker_collect_s``: they differ from run to run), one
for the checkpoint's tensors (actor, critic, optimizer, observation statistics, RNG state, return history) and one
for its resolved config. Two runs of the same code with the same seed print the same three lines; a change in the
training layer that keeps its behaviour must too. Used for issue 15, e.g.::

    python -m drone_nav.train --seed 3 --stop-after 3 --no-progress --run-dir /tmp/a
    python eval/run_digest.py /tmp/a
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
from pathlib import Path
from typing import Any

import torch

WALL_CLOCK = ("time_s", "fps", "collect_s", "update_s", "eval_s", "broadcast_s", "transfer_s", "worker_collect_s")
"""metrics.csv columns that measure wall time, not behaviour."""


def metrics_digest(path: Path) -> str:
    """SHA-256 of metrics.csv without its wall-clock columns."""
    h = hashlib.sha256()
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            kept = {k: v for k, v in row.items() if k not in WALL_CLOCK}
            h.update(json.dumps(kept, sort_keys=True).encode())
    return h.hexdigest()


def _feed(h: Any, key: str, value: Any) -> None:
    """Feed a nested checkpoint value into the hash in a fixed order (tensors by their bytes)."""
    if isinstance(value, torch.Tensor):
        h.update(f"{key}:{value.dtype}:{tuple(value.shape)}".encode())
        h.update(value.detach().contiguous().cpu().numpy().tobytes())
    elif isinstance(value, dict):
        for k in sorted(value, key=str):
            _feed(h, f"{key}.{k}", value[k])
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _feed(h, f"{key}[{i}]", v)
    else:
        h.update(f"{key}={value!r}".encode())


def checkpoint_digests(path: Path) -> tuple[str, str]:
    """(SHA-256 of the learned state, SHA-256 of the resolved config) of a checkpoint."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    weights = hashlib.sha256()
    for key in ("actor", "critic", "optimizer", "obs_stats", "rng", "history", "iteration", "frames"):
        _feed(weights, key, ckpt[key])
    config = hashlib.sha256(json.dumps(json.loads(ckpt["config"]), sort_keys=True).encode())
    return weights.hexdigest(), config.hexdigest()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir", type=Path, help="a run directory (metrics.csv, checkpoints/latest.pt)")
    a = p.parse_args()
    weights, config = checkpoint_digests(a.run_dir / "checkpoints" / "latest.pt")
    print(f"metrics.csv (no wall-clock columns)  {metrics_digest(a.run_dir / 'metrics.csv')}")
    print(f"checkpoint tensors                   {weights}")
    print(f"resolved config                      {config}")


if __name__ == "__main__":
    main()
