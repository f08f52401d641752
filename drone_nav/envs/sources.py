"""Where an environment's worlds come from, and the curriculum over them.

A :class:`WorldSource` gives the world of each new episode: :class:`FixedWorld` (always the same),
:class:`GeneratedWorlds` (a fresh one from a ``WorldConfig``), :class:`MixedWorlds` (a random style and
density, optionally with a count curriculum), :class:`WorldList` (one of a list). :class:`Curriculum`
keeps each environment's band of a source with levels. :func:`world_source` builds a source from the
run config's ``world_source`` table. The engine (:class:`~drone_nav.envs.core.NavCore`) only samples.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.preset import mixed_world_parts
from drone_nav.config.world import WORLD_STYLES, WorldConfig
from drone_nav.world import default_world, load_world
from drone_nav.world.generate import generate
from drone_nav.world.layout import World, WorldError


class WorldSource(Protocol):
    """Where an environment's worlds come from."""

    dynamic: bool
    """Whether a reset may change the world (then per-environment geometry is used)."""
    max_cylinders: int
    """Upper bound on the cylinders of any world it gives."""

    def sample(self, rng: np.random.Generator) -> World:
        """A world for the next episode."""
        ...


@dataclass(frozen=True)
class FixedWorld:
    """The same world for every episode."""

    world: World
    dynamic: bool = False

    @property
    def max_cylinders(self) -> int:
        """Cylinders of the world."""
        return self.world.n_cylinders

    @property
    def max_movers(self) -> int:
        """Moving cylinders of the world."""
        return len(self.world.movers)

    def sample(self, rng: np.random.Generator) -> World:
        """The fixed world."""
        return self.world


@dataclass(frozen=True)
class GeneratedWorlds:
    """A freshly generated world (from ``cfg`` and the environment's generator) every episode."""

    cfg: WorldConfig
    dynamic: bool = True

    @property
    def max_cylinders(self) -> int:
        """The configured count."""
        return self.cfg.count

    @property
    def max_movers(self) -> int:
        """The configured number of moving cylinders."""
        return self.cfg.moving

    def sample(self, rng: np.random.Generator) -> World:
        """A new world."""
        return generate(self.cfg, rng)


@dataclass(frozen=True)
class MixedWorlds:
    """A new world every episode: a style drawn uniformly from ``styles``, a cylinder count uniformly
    from [``count_min``, ``count_max``], everything else from ``base``.

    With ``levels`` = 0 the spread of counts is the only curriculum: easy (sparse) and hard (dense) worlds
    are mixed in every batch. With ``levels`` = L > 0 the count range is cut into L equal bands and each
    environment climbs them by its own results (the terrain curriculum of Rudin et al. 2021,
    legged_gym): it starts in band 0 (the sparsest), moves one band up after arriving, one down after a
    collision or leaving the arena, stays after a timeout, and after arriving in the top band is sent to a
    random band (so sparse worlds are not forgotten). The schedule follows the learner's success, so
    nothing has to be tuned to the run length; :class:`Curriculum` keeps the levels.
    """

    base: WorldConfig
    styles: tuple[str, ...]
    count_min: int
    count_max: int
    random_endpoints: bool = False
    """Also draw start and goal: start uniform in the obstacle region (1 m in from its edges), goal at a
    uniform heading and a distance in [``min_distance``, ``max_distance``] m, inside the region."""
    min_distance: float = 8.0
    max_distance: float = 14.0
    moving_random: bool = False
    """Draw the moving cylinders per episode too: their number uniform in [0, ``base.moving``] and one
    speed uniform in [0, ``base.moving_speed``] m/s (``base.moving`` is then the slot count)."""
    levels: int = 0
    """Curriculum bands over [``count_min``, ``count_max``] (0: none, every count equally likely)."""
    ranges: tuple[tuple[str, float, float], ...] = ()
    """Per-episode draws of ``base``'s float fields: (field, low, high) each uniform in [low, high], e.g.
    ("radius", 0.15, 0.5), ("min_spacing", 0.6, 1.4): other sizes, spacings, gap and corridor widths than
    one generator setting (a preset's ``[world.ranges]`` table, ``radius = [0.15, 0.5]``)."""
    dynamic: bool = True

    def __post_init__(self) -> None:
        if not 0 <= self.count_min <= self.count_max:
            raise ValueError(f"MixedWorlds: need 0 <= count_min <= count_max, got {self.count_min}, {self.count_max}")
        if not self.styles:
            raise ValueError("MixedWorlds: styles is empty")
        if not 0 <= self.levels <= self.count_max - self.count_min + 1:
            raise ValueError(f"MixedWorlds: levels must be in [0, count_max - count_min + 1] = "
                             f"[0, {self.count_max - self.count_min + 1}], got {self.levels}")
        floats = {f.name for f in dataclasses.fields(WorldConfig) if f.type in ("float", float)}
        for name, lo, hi in self.ranges:
            if name not in floats:
                raise ValueError(f"MixedWorlds: ranges: {name!r} is not a float field of WorldConfig "
                                 f"(one of {sorted(floats)})")
            if not lo <= hi:
                raise ValueError(f"MixedWorlds: ranges: {name} needs low <= high, got [{lo}, {hi}]")
            dataclasses.replace(self.base, **{name: lo})  # each end must make a valid config
            dataclasses.replace(self.base, **{name: hi})

    def count_range(self, level: int | None) -> tuple[int, int]:
        """Cylinder counts (low, high), inclusive, of curriculum band ``level`` (None: the whole range)."""
        if not self.levels or level is None:
            return self.count_min, self.count_max
        if not 0 <= level < self.levels:
            raise ValueError(f"MixedWorlds: level {level} outside [0, {self.levels - 1}]")
        span = self.count_max - self.count_min + 1  # counts in the range, split into equal bands
        lo = self.count_min + (span * level) // self.levels
        hi = self.count_min + (span * (level + 1)) // self.levels - 1
        return lo, hi

    @property
    def max_cylinders(self) -> int:
        """Slots needed: lattice and gaps styles may place a few more than asked."""
        return int(self.count_max * 1.25) + 4

    @property
    def max_movers(self) -> int:
        """The base config's number of moving cylinders."""
        return self.base.moving

    def sample(self, rng: np.random.Generator, level: int | None = None) -> World:
        """A new world of a random style and density (of curriculum band ``level``, if given; redrawn when a
        draw cannot be generated)."""
        lo, hi = self.count_range(level)
        err: WorldError | None = None
        for _ in range(20):
            try:
                return self._draw(rng, lo, hi)
            except WorldError as e:  # e.g. two clusters that do not fit beside a random start/goal
                err = e
        raise WorldError(f"MixedWorlds: 20 draws failed; last: {err}")

    def _draw(self, rng: np.random.Generator, lo: int, hi: int) -> World:
        style = self.styles[int(rng.integers(len(self.styles)))]
        count = int(rng.integers(lo, hi + 1))
        cfg = dataclasses.replace(self.base, style=style, count=count)
        if self.ranges:
            cfg = dataclasses.replace(cfg, **{name: float(rng.uniform(lo, hi)) for name, lo, hi in self.ranges})
        if self.moving_random and self.base.moving:
            cfg = dataclasses.replace(cfg, moving=int(rng.integers(0, self.base.moving + 1)),
                                      moving_speed=float(rng.uniform(0.0, self.base.moving_speed)))
        if self.random_endpoints:
            x0, y0, x1, y1 = self.base.obstacle_region
            lo, hi = np.array([x0 + 1.0, y0 + 1.0]), np.array([x1 - 1.0, y1 - 1.0])
            z = self.base.start[2]
            for _ in range(1000):
                start = rng.uniform(lo, hi)
                heading = rng.uniform(-np.pi, np.pi)
                goal = start + rng.uniform(self.min_distance, self.max_distance) * np.array([np.cos(heading),
                                                                                             np.sin(heading)])
                if np.all(goal >= lo) and np.all(goal <= hi):
                    break
            else:
                raise ValueError(f"MixedWorlds: no start/goal {self.min_distance}-{self.max_distance} m apart "
                                 f"fits in {self.base.obstacle_region}")
            cfg = dataclasses.replace(cfg, start=(float(start[0]), float(start[1]), z),
                                      goal=(float(goal[0]), float(goal[1]), z))
        return generate(cfg, rng)


@dataclass(frozen=True)
class WorldList:
    """A world drawn uniformly from a list every episode."""

    worlds: tuple[World, ...]
    dynamic: bool = True

    @property
    def max_cylinders(self) -> int:
        """The largest cylinder count of the list."""
        return max(w.n_cylinders for w in self.worlds)

    @property
    def max_movers(self) -> int:
        """The most moving cylinders of any world of the list."""
        return max(len(w.movers) for w in self.worlds)

    def sample(self, rng: np.random.Generator) -> World:
        """One of the worlds."""
        return self.worlds[int(rng.integers(len(self.worlds)))]


def as_source(worlds: World | WorldSource | Sequence[World]) -> WorldSource:
    """Wrap a world, a list of worlds or a source into a :class:`WorldSource`."""
    if isinstance(worlds, World):
        return FixedWorld(worlds)
    if isinstance(worlds, (list, tuple)):
        return WorldList(tuple(worlds))
    return worlds  # type: ignore[return-value]


def curriculum_levels(source: object) -> int:
    """Difficulty levels of a source with a curriculum (``levels`` > 0 and ``sample(rng, level)``), else 0."""
    return int(getattr(source, "levels", 0) or 0)


class Curriculum:
    """Each environment's curriculum band over a source with levels (:class:`MixedWorlds` ``levels`` > 0).

    :meth:`record` notes how episodes ended; :meth:`climb`, at the next reset, moves an environment one band
    up after arriving, one down after a collision or leaving the arena, keeps it after a timeout, and sends
    it to a random band after arriving in the top one. Without levels every call is a no-op and
    :meth:`sample` is the source's own.
    """

    def __init__(self, source: WorldSource, nsim: int) -> None:
        self.source = source
        self.levels = curriculum_levels(source)
        self.level = np.zeros(nsim, dtype=np.int64)
        self._ended = np.full(nsim, task.RUNNING, dtype=np.int64)

    def record(self, code: np.ndarray) -> None:
        """Note the outcomes (N,) of a step: the environments whose episode ended keep their code."""
        ended = code != task.RUNNING
        self._ended[ended] = code[ended]

    def climb(self, idx: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Move environments ``idx`` between bands by how their last episode ended; an environment reset
        without having ended an episode stays. Draws come from the environment's own stream (``rngs[i]``)."""
        if not self.levels:
            return
        code = self._ended[idx]
        top = self.levels - 1
        lvl = self.level[idx]
        up = code == task.ARRIVED
        down = (code == task.COLLISION) | (code == task.OUT_OF_BOUNDS)
        graduated = up & (lvl >= top)
        lvl = np.clip(lvl + up - down, 0, top)
        for j in np.flatnonzero(graduated):  # drawn from the environment's own stream: reproducible
            lvl[j] = int(rngs[idx[j]].integers(self.levels))
        self.level[idx] = lvl
        self._ended[idx] = task.RUNNING

    def sample(self, i: int, rng: np.random.Generator) -> World:
        """The next world of environment ``i`` (of its band, with levels)."""
        if self.levels:
            return self.source.sample(rng, int(self.level[i]))  # type: ignore[call-arg]
        return self.source.sample(rng)


def world_source(source: dict[str, Any]) -> World | MixedWorlds:
    """The training world(s) of a run config's ``world_source``: {'kind': 'default'|'style'|'file'|'mixed', ...}.

    'mixed' (a preset's ``[world]`` table: ``styles``, ``count_min``, ``count_max``, ``levels`` (a
    curriculum over the count, see :class:`MixedWorlds`) and any ``WorldConfig`` field) gives a new world
    of a random style and density every episode.

    Raises:
        ConfigError: a 'mixed' table with an unknown key or impossible values (naming ``world``).
        WorldError: a world file that cannot be read.
    """
    if source["kind"] == "mixed":
        base, mix = mixed_world_parts(source)
        try:
            return MixedWorlds(base, tuple(mix.get("styles", WORLD_STYLES)), int(mix.get("count_min", 0)),
                               int(mix.get("count_max", WorldConfig().count)), bool(mix.get("random_endpoints", False)),
                               float(mix.get("min_distance", 8.0)), float(mix.get("max_distance", 14.0)),
                               bool(mix.get("moving_random", False)), int(mix.get("levels", 0)),
                               tuple((str(k), float(v[0]), float(v[1])) for k, v in mix.get("ranges", {}).items()))
        except (TypeError, ValueError) as err:  # e.g. levels above the count range
            raise ConfigError("preset", "world", str(err)) from err
    if source["kind"] == "style":
        return generate(WorldConfig(style=source["style"]), np.random.default_rng(source["seed"]))
    if source["kind"] == "file":
        return load_world(source["path"])
    return default_world()
