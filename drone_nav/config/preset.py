"""Presets: a training preset's TOML -> the typed configs, and the plain-dict parsers the run config uses.

A preset (``train/*.toml``) has an optional ``description`` and ``control_period`` (s, must match the
drone's velocity loop) and the tables ``[ppo]`` (:class:`~drone_nav.config.ppo.PPOConfig`), ``[env]`` (with
``[env.reward]``, ``[env.randomization]``: :class:`~drone_nav.config.env.EnvConfig`), ``[world]`` (a
mixed-world source: ``styles``, ``count_min``, ``count_max``, ``levels`` ... and any
:class:`~drone_nav.config.world.WorldConfig` field), ``[imitation]`` (with ``[imitation.expert]``:
:class:`~drone_nav.config.expert.ImitationConfig`, :class:`~drone_nav.config.expert.ExpertConfig`) and
``[controller]`` (:class:`~drone_nav.config.control.ControllerConfig` fields over the agile defaults).
Every error is a :class:`~drone_nav.config.base.ConfigError` naming the key. This is the only module that
parses these tables; the run config and checkpoints keep them as plain JSON, read back by the same
functions.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drone_nav.config import ConfigError, ControllerConfig, DroneConfig
from drone_nav.config.base import reject_unknown
from drone_nav.config.env import EnvConfig, RandomizationConfig, RewardConfig
from drone_nav.config.expert import ExpertConfig, ImitationConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.world import WorldConfig

TOP_LEVEL = ("control_period", "ppo", "env", "world", "imitation", "controller", "description")
"""Keys a preset may have at its top level."""
MIXED_KEYS = ("kind", "styles", "count_min", "count_max", "random_endpoints", "min_distance", "max_distance",
              "moving_random", "levels", "ranges")
"""Keys of a ``[world]`` table (a 'mixed' world source) that are the mix's own; the rest are WorldConfig fields."""


@dataclass(frozen=True)
class Preset:
    """A parsed preset: the typed configs of its tables (a missing table gives the class defaults)."""

    path: Path
    ppo: PPOConfig
    env: EnvConfig
    controller: ControllerConfig
    """The preset's ``[controller]`` over the agile defaults (no table: the agile envelope itself)."""
    world: dict[str, Any] | None = None
    """The ``[world]`` table as written (a mixed-world source), or None: the world comes from the command line."""
    imitation: tuple[ImitationConfig, ExpertConfig] | None = None
    """``[imitation]`` (DAgger before PPO) and its ``[imitation.expert]``, or None."""
    description: str = ""


def load_preset(path: Path) -> Preset:
    """Read and check a preset TOML (see the module doc).

    Raises:
        ConfigError: an unreadable file, an unknown key (top level or in any table), a bad value, or a
            ``control_period`` other than the drone's velocity-loop period.
    """
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError("preset", str(path), f"cannot read preset: {err}") from err
    unknown = sorted(set(raw) - set(TOP_LEVEL))
    if unknown:
        raise ConfigError("preset", str(path), f"unknown top-level keys {unknown}")
    period = 1.0 / DroneConfig().controller.velocity_hz
    if "control_period" in raw and not math.isclose(raw["control_period"], period):
        raise ConfigError("preset", "control_period", f"{raw['control_period']} s, but the drone's velocity loop "
                          f"runs every {period} s (ControllerConfig.velocity_hz)")
    imitation = raw.get("imitation")
    world = raw.get("world")
    if world is not None:
        mixed_world_parts(world)  # checked now, not after the set-up
    return Preset(path=Path(path), ppo=PPOConfig.from_dict(raw.get("ppo", {})),
                  env=env_config_from_dict(raw.get("env", {})),
                  controller=ControllerConfig.from_dict(raw.get("controller", {})), world=world,
                  imitation=None if imitation is None else imitation_configs(imitation),
                  description=str(raw.get("description", "")))


def imitation_configs(d: dict[str, Any]) -> tuple[ImitationConfig, ExpertConfig]:
    """A preset's ``[imitation]`` table (ImitationConfig fields, ``[imitation.expert]`` ExpertConfig fields)."""
    d = dict(d)
    expert = dict(d.pop("expert", {}))
    for cls, kw in ((ImitationConfig, d), (ExpertConfig, expert)):
        reject_unknown(cls, kw)
    if isinstance(expert.get("guard_scales"), list):  # TOML and JSON arrays
        expert["guard_scales"] = tuple(expert["guard_scales"])
    return ImitationConfig(**d), ExpertConfig(**expert)


def drone_config_from_dict(controller: dict[str, Any] | None) -> DroneConfig:
    """The drone a run config flies: its ``controller`` table (:class:`ControllerConfig` fields) over the agile
    defaults; None, a run config without the table, predates the agile envelope and keeps the legacy limits
    (:meth:`ControllerConfig.from_dict`)."""
    return DroneConfig(controller=ControllerConfig.from_dict(controller))


def env_config_from_dict(d: dict[str, Any]) -> EnvConfig:
    """EnvConfig from a (partial) plain dict (nested ``reward``, ``randomization``; lists become tuples)."""
    d = dict(d)
    reject_unknown(EnvConfig, d)
    if "reward" in d:
        reject_unknown(RewardConfig, d["reward"])
        d["reward"] = RewardConfig(**d["reward"])
    if "randomization" in d:
        r = dict(d["randomization"])
        reject_unknown(RandomizationConfig, r)
        for k in ("obs_latency", "action_latency"):
            if k in r:
                r[k] = tuple(r[k])
        d["randomization"] = RandomizationConfig(**r)
    for k in ("keep_out", "points_of_interest"):
        if k in d:
            d[k] = tuple(tuple(z) for z in d[k])
    return EnvConfig(**d)


def world_config_from_dict(d: dict[str, Any]) -> WorldConfig:
    """WorldConfig from a (partial) plain dict (``bounds``, ``obstacle_region``, ``start``, ``goal`` lists
    become tuples)."""
    d = dict(d)
    reject_unknown(WorldConfig, d)
    for k in ("bounds", "obstacle_region", "start", "goal"):
        if k in d:
            d[k] = tuple(d[k])
    return WorldConfig(**d)


def mixed_world_parts(table: dict[str, Any]) -> tuple[WorldConfig, dict[str, Any]]:
    """Split a ``[world]`` table into its base WorldConfig and the mix's own keys (:data:`MIXED_KEYS`,
    without ``kind``)."""
    base = world_config_from_dict({k: v for k, v in table.items() if k not in MIXED_KEYS})
    return base, {k: v for k, v in table.items() if k in MIXED_KEYS and k != "kind"}
