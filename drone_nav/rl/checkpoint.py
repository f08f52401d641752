"""Self-describing training checkpoints, written atomically and loaded with ``weights_only=True``.

A checkpoint is a dict of tensors and plain Python values:

- ``format`` (int), ``version`` (``drone_nav.__version__``), ``config`` (JSON string: the resolved run config,
  PPO + env + world source), ``world`` (JSON string: name, bounds, start, goal, goal_radius, cylinders),
- ``iteration`` (iterations completed), ``frames`` (frames collected so far), ``wall_time`` (s trained so far),
- ``actor``, ``critic``, ``optimizer`` state dicts, ``obs_stats`` (running mean/var/count of observations),
- ``rng`` (torch CPU RNG state at the iteration boundary), ``history`` (per-episode returns, best eval success).
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

import drone_nav
from drone_nav.world.files import atomic_write
from drone_nav.world.layout import World

FORMAT = 1
"""Checkpoint layout version."""
REQUIRED = ("format", "version", "config", "world", "iteration", "frames", "actor", "critic", "optimizer",
            "obs_stats", "rng", "history")
CONFIG_REQUIRED = ("ppo", "env", "world_source")
"""Entries of the resolved run config (``config``) every checkpoint carries."""
PRETRAINED = {"generalist": "generalist.pt", "generalist-2": "generalist-2.pt", "generalist-3": "generalist-3.pt"}
"""Policies shipped with drone_nav, by name: files in ``assets/policies`` (how each was trained and what it flies:
that folder's README). Wherever a checkpoint path is asked for (``eval --checkpoint``, ``--ensemble``,
``train --init-from``, ``export``), a name here that is not also a file loads the shipped policy. The three
generalists are one recipe's seeds 0, 2 and 3, meant to fly as one: ``--checkpoint generalist --ensemble
generalist-2 generalist-3``."""


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, truncated, corrupt or of an unknown layout (the message names the file)."""


def world_description(world: World) -> dict[str, Any]:
    """Plain-JSON description of a world: name, bounds, start, goal, goal_radius (m), cylinders (K, 4)."""
    return {"name": world.name, "bounds": world.bounds.tolist(), "start": world.start.tolist(),
            "goal": world.goal.tolist(), "goal_radius": world.goal_radius, "cylinders": world.cylinders.tolist(),
            "n_meshes": len(world.meshes)}


def save_checkpoint(path: str | os.PathLike[str], state: dict[str, Any]) -> None:
    """Write ``state`` (see module doc; ``format`` and ``version`` are filled in) atomically to ``path``."""
    state = {"format": FORMAT, "version": drone_nav.__version__, **state}
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise ValueError(f"checkpoint state lacks {missing}")
    for k in ("config", "world"):
        if not isinstance(state[k], str):
            state[k] = json.dumps(state[k])
    buf = io.BytesIO()
    torch.save(state, buf)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, buf.getvalue())


def pretrained_dir() -> Path:
    """Folder of the shipped policies (:data:`PRETRAINED`): ``assets/policies`` (installed: ``drone_nav/assets``)."""
    from drone_nav.airframe import assets_dir

    return assets_dir() / "policies"


def resolve_checkpoint(path: str | os.PathLike[str]) -> Path:
    """``path`` itself, or the shipped file where ``path`` is the name of a :data:`PRETRAINED` policy and no file."""
    given = Path(path)
    if given.is_file() or str(path) not in PRETRAINED:
        return given
    return pretrained_dir() / PRETRAINED[str(path)]


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a checkpoint safely (``torch.load(weights_only=True)``); ``config``/``world`` come back as dicts.
    ``path`` may be a shipped policy's name (:data:`PRETRAINED`, e.g. ``"generalist"``).

    Raises :class:`CheckpointError` naming ``path`` when it is missing, unreadable, truncated or incomplete.
    """
    path = resolve_checkpoint(path)
    if not path.is_file():
        names = ", ".join(sorted(PRETRAINED))
        raise CheckpointError(f"checkpoint {path}: no such file (or name a shipped policy: {names})")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated zip, bad pickle, disallowed global: all mean "not a good checkpoint"
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated ({type(err).__name__}: {err})") from err
    if not isinstance(state, dict):
        raise CheckpointError(f"checkpoint {path}: expected a dict, got {type(state).__name__}")
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path}: missing entries {missing}")
    if state["format"] != FORMAT:
        raise CheckpointError(f"checkpoint {path}: layout format {state['format']}, this code reads {FORMAT}")
    try:
        state["config"] = json.loads(state["config"])
        state["world"] = json.loads(state["world"])
    except (TypeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"checkpoint {path}: config/world are not valid JSON ({err})") from err
    config = state["config"]
    if not isinstance(config, dict) or not isinstance(state["world"], dict):
        raise CheckpointError(f"checkpoint {path}: config and world must be JSON objects")
    missing = [k for k in CONFIG_REQUIRED if not isinstance(config.get(k), dict)]
    if missing:
        raise CheckpointError(f"checkpoint {path}: config lacks the {missing} tables")
    for k in ("actor", "critic", "obs_stats"):
        if not isinstance(state[k], dict):
            raise CheckpointError(f"checkpoint {path}: {k} must be a state dict, got {type(state[k]).__name__}")
    return state


@contextmanager
def fits(path: str | os.PathLike[str]) -> Iterator[None]:
    """Turn the errors of using a loaded checkpoint (its networks or config do not fit each other: a
    hand-edited or foreign file) into a :class:`CheckpointError` naming ``path`` (one line)."""
    try:
        yield
    except CheckpointError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, RuntimeError, AttributeError) as err:
        lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
        if len(lines) > 1 and lines[0].startswith("Error(s) in loading state_dict"):
            lines = lines[1:]  # torch: a header line, then one line per offending tensor
        text = "; ".join(lines)
        text = text if len(text) <= 300 else text[:297] + "..."
        if isinstance(err, KeyError):
            text = f"missing entry {text}"
        raise CheckpointError(f"checkpoint {path} does not fit its own config (hand-edited or from other code?): "
                              f"{type(err).__name__}: {text}") from err


def world_from_description(d: dict[str, Any]) -> World:
    """Rebuild a cylinder world from :func:`world_description` (mesh obstacles are not stored)."""
    return World(name=d["name"], bounds=np.array(d["bounds"]), start=np.array(d["start"]), goal=np.array(d["goal"]),
                 goal_radius=float(d["goal_radius"]), cylinders=np.array(d["cylinders"], dtype=float).reshape(-1, 4))
