"""The classical baseline: planner over the known map + waypoint tracker feeding velocity setpoints."""

from __future__ import annotations

from dataclasses import dataclass

from drone_nav.config import base


@dataclass(frozen=True)
class BaselineConfig:
    """Grid A*/Dijkstra on obstacles inflated by the drone's footprint, string-pulled, then tracked.

    The speed limit is the honest part: the paper's PID pipeline flew at about 3 m/s (Figure 13), so
    that is the default; raise it to compare a faster classical pipeline.
    """

    speed: float = 3.0
    """Cruise speed limit of the tracker, m/s."""
    drone_radius: float = 0.36
    """Footprint radius used to inflate obstacles for planning, m (frame + rotors: 0.3555)."""
    margin: float = 0.2
    """Extra clearance added to the footprint when planning, m."""
    resolution: float = 0.1
    """Planning grid cell, m."""
    lookahead: float = 0.8
    """Pure-pursuit carrot distance ahead along the path, m."""
    kp: float = 1.2
    """Position gain: commanded speed per metre of distance to the goal near the end, 1/s."""

    def __post_init__(self) -> None:
        base.positive(self, "speed", "drone_radius", "resolution", "lookahead", "kp")
        base.non_negative(self, "margin")
