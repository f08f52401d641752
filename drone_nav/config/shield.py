"""The safety shield: a velocity-obstacle layer over a pilot's command (:mod:`drone_nav.shield`)."""

from __future__ import annotations

from dataclasses import dataclass

from drone_nav.config import base


@dataclass(frozen=True)
class ShieldConfig:
    """What the shield predicts and which commands it may fly instead (:class:`drone_nav.shield.SafetyShield`).

    At each control step the pilot's command is predicted ahead, the drone's velocity approaching it as a
    lag (``response``, ``tilt_response``): ``horizon`` s against every mover within ``sensing_range`` (at its present
    velocity), ``post_horizon`` s against the static posts along the range rays. If the drone would come within
    ``mover_margin`` of a mover, or (``guard_posts``) reach a post, the shield flies instead the nearest command (in
    m/s) among ``directions`` headings times the candidate speeds whose prediction keeps clear of both; otherwise the
    command passes unchanged.
    """

    horizon: float = 1.0
    """How far ahead each command is predicted, s."""
    step: float = 0.1
    """Time between the predicted points, s."""
    response: float | None = None
    """Time constant of the velocity loop in the prediction, s: the acceleration it demands is the velocity error
    over this, capped at ``max_acc_xy``; None: the drone's own, 1 / ``ControllerConfig.kp_vel_xy`` (0.36 s)."""
    tilt_response: float = 0.3
    """Lag of the drone's acceleration behind that demand (attitude loop and rotors), s; 0: none. Fitted to seven
    velocity steps of the iris flown in the simulation from a steady flight (from hover, reversals, turns, braking):
    the predicted position within 0.25 m of the flown one over 1 s, against 2.1 m with no lag
    (``tests/test_shield.py``).
    Less good in a transient: braking 0.5 s into a speed-up from hover to 8 m/s, 1.5 m off after 1 s."""
    mover_margin: float = 0.1
    """Clearance kept beyond the drone's footprint and a mover's radius, m."""
    post_horizon: float = 0.5
    """How far ahead each command is predicted against the static posts, s."""
    guard_posts: bool = True
    """Replace a command that would reach a post within ``post_horizon`` too (False: only those heading into a
    mover; the commands flown instead are still kept clear of the posts)."""
    static_margin: float = 0.0
    """Clearance kept short of the static posts along the range rays (which already reach to the footprint), m."""
    sensing_range: float = 6.0
    """Movers whose surface lies within this of the drone are predicted (what an on-board tracker sees), m."""
    consistency: float = 1.0
    """While a dodge goes on, a candidate's distance (m/s) from the command flown at the last step counts this much
    beside its distance from the pilot's command, so the shield keeps to one side instead of switching every step."""
    directions: int = 32
    """Candidate headings, evenly spaced round the circle."""
    speeds: tuple[float, ...] = (1.0, 2.5, 6.0)
    """Candidate speeds, m/s (clipped per axis to the command range)."""
    speed_fractions: tuple[float, ...] = (0.5, 1.0)
    """Candidate speeds as fractions of the commanded speed."""

    def __post_init__(self) -> None:
        base.positive(self, "horizon", "post_horizon", "step", "sensing_range", "speeds", "speed_fractions")
        if self.response is not None:
            base.positive(self, "response")
        base.positive_int(self, "directions")
        base.non_negative(self, "mover_margin", "static_margin", "consistency", "tilt_response")
        if self.step > min(self.horizon, self.post_horizon):
            raise base.ConfigError(self, "step", f"{self.step} s is longer than a horizon ({self.horizon} s, "
                                   f"post_horizon {self.post_horizon} s)")
        if not isinstance(self.guard_posts, bool):
            raise base.ConfigError(self, "guard_posts", f"must be true or false, got {self.guard_posts!r}")
        if not self.speeds and not self.speed_fractions:
            raise base.ConfigError(self, "speeds", "no candidate speeds (speeds and speed_fractions both empty)")
