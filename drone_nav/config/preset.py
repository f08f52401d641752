"""Presets: a training preset's TOML -> the typed configs, and the plain-dict parsers the run config uses.

A preset (``train/*.toml``) has an optional ``description`` and ``control_period`` (s, must match the
drone's velocity loop) and the tables ``[ppo]`` (:class:`~drone_nav.config.ppo.PPOConfig`), ``[env]`` (with
``[env.reward]``, ``[env.randomization]``: :class:`~drone_nav.config.env.EnvConfig`), ``[world]`` (a
mixed-world source: ``styles``, ``count_min``, ``count_max``, ``levels`` ... and any
:class:`~drone_nav.config.world.WorldConfig` field), ``[imitation]`` (with ``[imitation.expert]``:
:class:`~drone_nav.config.expert.ImitationConfig`, :class:`~drone_nav.config.expert.ExpertConfig`) and
``[controller]`` (:class:`~drone_nav.config.control.ControllerConfig` fields over the agile defaults).

A preset may build on another: ``base = "fast"`` (a shipped preset, ``train/fast.toml``) or
``base = "other.toml"`` (a path, relative to the preset's own directory) reads that preset first, then this
one's keys over it, table by table and key by key (a value that is not a table, an array among them,
replaces the base's whole). ``unset = ["imitation", "ppo.anchor_coef"]`` drops tables or keys of the base
first (each must be there). A base may have its own base; a cycle is refused. So a variant that changes one
setting is the one line that changes, under ``base``.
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

TOP_LEVEL = ("control_period", "ppo", "env", "world", "imitation", "controller", "description", "base", "unset")
"""Keys a preset may have at its top level."""
MIXED_KEYS = ("kind", "styles", "count_min", "count_max", "random_endpoints", "min_distance", "max_distance",
              "moving_random", "levels", "ranges")
"""Keys of a ``[world]`` table (a 'mixed' world source) that are the mix's own; the rest are WorldConfig fields."""
PRESET_DIR = Path(__file__).resolve().parent.parent.parent / "train"
"""The shipped presets: where ``--preset NAME`` and ``base = "NAME"`` find ``NAME.toml``."""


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
    bases: tuple[Path, ...] = ()
    """The presets this one builds on (``base``), nearest first; empty for a preset on its own."""


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError("preset", str(path), f"cannot read preset: {err}") from err


def _base_path(path: Path, base: object) -> Path:
    """Where a preset's ``base`` value points: a shipped preset's name, or a path relative to the preset."""
    if not isinstance(base, str) or not base:
        raise ConfigError("preset", "base", f"{path}: base must be a preset name or a .toml path, got {base!r}")
    if base.endswith(".toml"):
        return (path.parent / base).resolve()
    if "/" in base or "\\" in base:
        raise ConfigError("preset", "base",
                          f"{path}: base {base!r} is neither a shipped preset's name nor a .toml path")
    return PRESET_DIR / f"{base}.toml"


def _unset(raw: dict[str, Any], keys: object, path: Path) -> None:
    """Drop ``unset``'s dotted keys from a base's merged tables (in place); each must be there."""
    if not isinstance(keys, list) or not all(isinstance(k, str) and k for k in keys):
        raise ConfigError("preset", "unset", f"{path}: unset must be a list of dotted keys, got {keys!r}")
    for key in keys:
        *parents, leaf = key.split(".")
        table: Any = raw
        for part in parents:
            table = table.get(part) if isinstance(table, dict) else None
        if not isinstance(table, dict) or leaf not in table:
            raise ConfigError("preset", "unset", f"{path}: {key!r} is not in its base preset, nothing to unset")
        del table[leaf]


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on ``base``: tables merged key by key (recursively), every other value replaced."""
    out = dict(base)
    for key, value in over.items():
        old = out.get(key)
        out[key] = _merged(old, value) if isinstance(old, dict) and isinstance(value, dict) else value
    return out


def _resolved_raw(path: Path, chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], tuple[Path, ...]]:
    """A preset's keys with its ``base`` (recursively) under them and its ``unset`` applied; and the bases."""
    here = path.resolve()
    if here in chain:
        cycle = " -> ".join(str(p) for p in (*chain, here))
        raise ConfigError("preset", "base", f"the presets' bases form a cycle: {cycle}")
    raw = _read_toml(path)
    unknown = sorted(set(raw) - set(TOP_LEVEL))
    if unknown:
        raise ConfigError("preset", str(path), f"unknown top-level keys {unknown}")
    base, unset = raw.pop("base", None), raw.pop("unset", None)
    if base is None:
        if unset is not None:
            raise ConfigError("preset", "unset", f"{path}: unset needs a base preset to take keys from")
        return raw, ()
    base_path = _base_path(path, base)
    if not base_path.is_file():
        raise ConfigError("preset", "base", f"{path}: base preset {base!r} not found (looked for {base_path})")
    under, bases = _resolved_raw(base_path, (*chain, here))
    if unset is not None:
        _unset(under, unset, path)
    return _merged(under, raw), (base_path, *bases)


def load_preset(path: Path) -> Preset:
    """Read and check a preset TOML (see the module doc).

    Raises:
        ConfigError: an unreadable file (the preset or a base), an unknown key (top level or in any table),
            a bad value, a base that is missing or part of a cycle, an ``unset`` key its base lacks, or a
            ``control_period`` other than the drone's velocity-loop period.
    """
    raw, bases = _resolved_raw(Path(path))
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
                  description=str(raw.get("description", "")), bases=bases)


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
