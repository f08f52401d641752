"""World-generation config: obstacle layout style, obstacle sizes, arena, start and goal.

All lengths are metres, in the world frame (x, y on the floor, z up). The defaults reproduce the
paper's Figure-2 arenas: cylinders scattered over a 14 m x 14 m floor, the drone taking off at the
bottom-left corner and flying to a yellow goal box. Liu & Suzuki (Drones 2023) give neither the
cylinder radius nor the exact count; 34 cylinders of radius 0.25 m is our reading of the figure.
"""

from __future__ import annotations

from dataclasses import dataclass

from drone_nav.config.base import (
    ConfigError,
    finite,
    non_negative,
    one_of,
    positive,
    positive_int,
)

#: Obstacle layout styles, in the order of the paper's Figure 2 panels (1)-(6).
WORLD_STYLES: tuple[str, ...] = ("random", "corridor", "gaps", "lattice", "cluster", "two_clusters")
#: Styles beyond the paper's figure (not in the default mix of :data:`WORLD_STYLES`): ``structures``, closed
#: walls with gates, L-shaped bends and arcs (bays, rings) at random places and angles, among random posts;
#: ``switchbacks``, walls from alternate arena walls across the way, which zig-zags round their open ends.
EXTRA_STYLES: tuple[str, ...] = ("structures", "switchbacks")
#: Every style the generator knows.
ALL_STYLES: tuple[str, ...] = WORLD_STYLES + EXTRA_STYLES


@dataclass(frozen=True)
class WorldConfig:
    """How to generate one world (see ``drone_nav.world.generate``). Frozen; validated on creation."""

    style: str = "random"
    """Layout style, one of :data:`ALL_STYLES`: the paper's Figure 2 (:data:`WORLD_STYLES`, (1) random ... (6) two
    clusters) or ``structures`` (walls, bends, arcs; see ``drone_nav.world.generate``)."""
    count: int = 34
    """Number of cylinders (-); 34 matches the paper's density on 14 m x 14 m. Some styles place
    approximately this many (see docs/worlds.md)."""
    radius: float = 0.25
    """Cylinder radius (m); not stated in the paper."""
    height: float = 3.0
    """Cylinder height (m), floor to top."""
    min_spacing: float = 0.6
    """Smallest surface-to-surface gap between cylinders in the "random" style, and of the "structures" style's
    loose posts to everything (m)."""
    cluster_radius: float = 2.5
    """Target radius of a dense cluster, "cluster" style (m); each of the two clusters of
    "two_clusters" covers half that area."""
    corridor_width: float = 1.6
    """Free width between the two walls of the "corridor" style (m)."""
    gap_width: float = 1.2
    """Free width of each gap in a "gaps" wall and between the "two_clusters" clusters (m); the "structures"
    style's gates are 1 to 1.5 times it."""
    lattice_jitter: float = 0.0
    """Largest uniform xy perturbation of each "lattice" cylinder (m); 0 gives a neat grid."""
    bounds: tuple[float, float, float, float] = (-2.0, -2.0, 14.0, 14.0)
    """Arena walls (xmin, ymin, xmax, ymax) (m); must contain the obstacle region, start and goal."""
    obstacle_region: tuple[float, float, float, float] = (0.0, 0.0, 14.0, 14.0)
    """Where obstacle centres may be placed (xmin, ymin, xmax, ymax) (m); the "switchbacks" style's walls run on to
    the arena walls (``bounds``)."""
    start: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Take-off position (x, y, z) (m)."""
    goal: tuple[float, float, float] = (10.0, 10.0, 1.0)
    """Goal position (x, y, z) (m), centre of the yellow goal box."""
    goal_radius: float = 0.5
    """Arrival distance (m): the drone has arrived within this distance of the goal."""
    start_clearance: float = 1.0
    """No cylinder surface within this xy distance of the start (m)."""
    goal_clearance: float = 1.0
    """No cylinder surface within this xy distance of the goal (m)."""
    drone_radius: float = 0.36
    """Drone footprint radius for the solvability check (m): half wheel base 0.2555 + rotor 0.1."""
    grid_resolution: float = 0.1
    """Cell size of the solvability search grid (m)."""
    max_attempts: int = 50
    """Resampling attempts before generation gives up with ``WorldError`` (-)."""
    moving: int = 0
    """Moving cylinders added to the world (constant velocity, bouncing off the bounds)."""
    moving_speed: float = 1.0
    """Speed of the moving cylinders, m/s (heading uniform at random)."""

    def __post_init__(self) -> None:
        one_of(self, "style", ALL_STYLES)
        if not isinstance(self.count, int) or isinstance(self.count, bool) or self.count < 0:
            raise ConfigError(self, "count", f"must be an integer >= 0, got {self.count!r}")
        positive(self, "radius", "height", "cluster_radius", "corridor_width", "gap_width")
        positive(self, "goal_radius", "grid_resolution")
        non_negative(self, "min_spacing", "lattice_jitter", "start_clearance", "goal_clearance", "moving_speed")
        if not isinstance(self.moving, int) or isinstance(self.moving, bool) or self.moving < 0:
            raise ConfigError(self, "moving", f"must be an integer >= 0, got {self.moving!r}")
        non_negative(self, "drone_radius")
        positive_int(self, "max_attempts")
        for name, n in (("bounds", 4), ("obstacle_region", 4), ("start", 3), ("goal", 3)):
            value = getattr(self, name)
            if not isinstance(value, tuple) or len(value) != n:
                raise ConfigError(self, name, f"must be a tuple of {n} numbers, got {value!r}")
            finite(self, name)
        for name in ("bounds", "obstacle_region"):
            x0, y0, x1, y1 = getattr(self, name)
            if not (x0 < x1 and y0 < y1):
                raise ConfigError(self, name, f"must be (xmin, ymin, xmax, ymax) with min < max, "
                                  f"got {getattr(self, name)!r}")
        bx0, by0, bx1, by1 = self.bounds
        rx0, ry0, rx1, ry1 = self.obstacle_region
        if not (bx0 <= rx0 and by0 <= ry0 and rx1 <= bx1 and ry1 <= by1):
            raise ConfigError(self, "obstacle_region",
                              f"{self.obstacle_region!r} must lie inside bounds {self.bounds!r}")
        for name in ("start", "goal"):
            x, y, z = getattr(self, name)
            if not (bx0 < x < bx1 and by0 < y < by1):
                raise ConfigError(self, name, f"xy {(x, y)!r} must lie strictly inside bounds "
                                  f"{self.bounds!r}")
            if z <= 0.0:
                raise ConfigError(self, name, f"z must be above the floor (> 0 m), got {z!r}")
        if self.start[:2] == self.goal[:2]:
            raise ConfigError(self, "goal", f"must differ from start in xy, got {self.goal!r}")
        cells = max(bx1 - bx0, by1 - by0) / self.grid_resolution
        if cells > 4096:
            raise ConfigError(self, "grid_resolution", f"{self.grid_resolution} m gives {cells:.0f} "
                              "cells across the arena (> 4096); use a coarser grid")

    @property
    def start_goal_distance(self) -> float:
        """Straight-line xy distance from start to goal (m)."""
        dx = self.goal[0] - self.start[0]
        dy = self.goal[1] - self.start[1]
        return float((dx * dx + dy * dy) ** 0.5)
