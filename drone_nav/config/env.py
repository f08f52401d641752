"""The paper's navigation task: action scaling, observations, reward weights (Eq. 15-16), episode limits."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from drone_nav.config import base

OBS_MODES = ("paper", "ranger")
PROGRESS_DISTANCES = ("euclidean", "geodesic")
OVER_SPEED_ON = ("command", "flight")
"""What Eq. (16) limits: the commanded or the measured horizontal speed (RewardConfig.over_speed_on)."""


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms of Eq. (15); reward = sum(weight * term).

    The paper gives the terms but not the weights. These were chosen by training runs on the default
    world (train/README.md): a collision penalty larger than the progress still to be gained (10 vs
    ~14 m) taught the policy to hover in place; 3 with a 30 arrival bonus solves it in about a minute.
    """

    progress: float = 1.0
    """Weight of Delta Dis_t = Dis_{t-1} - Dis_t (m): reward per metre of approach."""
    energy: float = 0.0002
    """Weight (penalty, subtracted) of E_cost_t = |U_t^2 - U_{t-1}^2|, per (m/s)^2."""
    over_speed: float = 0.2
    """Weight (penalty) of |Over_speed| = max(0, U_t - Max_speed), per m/s (Eq. 16)."""
    collide: float = 3.0
    """Symbol term on collision or leaving the arena (penalty)."""
    arrive: float = 30.0
    """Symbol term on arrival (bonus)."""
    soft: float = 0.1
    """Weight of soft constraints: -1 per step inside a keep-out zone, +1 inside a point of interest."""
    proximity: float = 0.0
    """Weight (penalty) of obstacle proximity, a soft constraint: max(0, 1 - clearance / safe_distance)
    per step, clearance = footprint edge to the nearest cylinder surface (m). 0 = off (the paper)."""
    safe_distance: float = 0.5
    """Clearance below which the proximity penalty starts, m."""
    over_speed_on: str = "command"
    """The speed U_t that Eq. (16) holds under Max_speed (``EnvConfig.speed_limit``): ``"command"``, the commanded
    horizontal speed |U_t| (the paper's control input), or ``"flight"``, the drone's measured horizontal speed: the
    same soft limit on the flight itself, so a command above Max_speed costs nothing while the drone is slower
    (it keeps the acceleration saturated up to cruise), and exploration noise on a command at Max_speed is not
    penalised unless the drone itself goes faster. The energy term stays on the command. Measured with the default
    preset on 17 maps (train/README.md, "Tried: Eq. 16 on the flight's speed"): 14 a median 1.35 % faster, one 14.5 %
    slower, 0.1 % less time in all, with flights past Max_speed; so no shipped preset uses it."""

    def __post_init__(self) -> None:
        base.non_negative(self, "progress", "energy", "over_speed", "collide", "arrive", "soft", "proximity")
        base.positive(self, "safe_distance")
        base.one_of(self, "over_speed_on", OVER_SPEED_ON)


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-episode domain randomisation, sensor noise, latency and asynchronous sensors (all off by default).

    Physical factors are drawn uniformly in [1 - x, 1 + x] per environment and episode; the controller
    keeps its nominal values (it does not know the randomised drone). Latencies are drawn uniformly in
    the given range and rounded to whole control periods (20 ms): the policy acts on observations that
    old, and its commands reach the velocity loop that late.
    """

    mass: float = 0.0
    """Frame mass spread, fraction (0.2 = +-20 %)."""
    inertia: float = 0.0
    """Spread of each principal moment of inertia, fraction (the triangle inequality is kept)."""
    kf: float = 0.0
    """Thrust coefficient spread, fraction."""
    km: float = 0.0
    """Moment constant spread, fraction."""
    motor_tau: float = 0.0
    """Motor time-constant spread (both directions, one factor), fraction."""
    rotor_drag: float = 0.0
    """Rotor drag and rolling-moment coefficient spread, fraction."""
    noise_pos: float = 0.0
    """Position observation noise (std), m."""
    noise_vel: float = 0.0
    """Velocity observation noise (std), m/s."""
    noise_range: float = 0.0
    """Range-ray noise (std), in normalised range units."""
    obs_latency: tuple[float, float] = (0.0, 0.0)
    """Observation latency range, s."""
    action_latency: tuple[float, float] = (0.0, 0.0)
    """Action (command) latency range, s."""
    pos_rate: float = 50.0
    """Position sensor update rate, Hz (stale values are held between updates)."""
    vel_rate: float = 50.0
    """Velocity sensor update rate, Hz."""
    range_rate: float = 50.0
    """Range sensor update rate, Hz."""

    def __post_init__(self) -> None:
        base.non_negative(self, "noise_pos", "noise_vel", "noise_range")
        for f in ("mass", "inertia", "kf", "km", "motor_tau", "rotor_drag"):
            base.in_range(self, f, 0.0, 0.9)
        for f in ("obs_latency", "action_latency"):
            lo_hi = getattr(self, f)
            if len(lo_hi) != 2 or not 0.0 <= lo_hi[0] <= lo_hi[1] <= 1.0:
                raise base.ConfigError(self, f, f"needs (low, high) with 0 <= low <= high <= 1 s, got {lo_hi!r}")
        base.positive(self, "pos_rate", "vel_rate", "range_rate")

    @property
    def physical(self) -> bool:
        """Whether any model parameter is randomised."""
        return any(getattr(self, f) > 0 for f in ("mass", "inertia", "kf", "km", "motor_tau", "rotor_drag"))

    @property
    def enabled(self) -> bool:
        """Whether anything at all is perturbed."""
        return (self.physical or self.noise_pos > 0 or self.noise_vel > 0 or self.noise_range > 0
                or self.obs_latency[1] > 0 or self.action_latency[1] > 0
                or min(self.pos_rate, self.vel_rate, self.range_rate) < 50.0)


@dataclass(frozen=True)
class EnvConfig:
    """Task settings shared by the gymnasium and TorchRL environments."""

    max_command_speed: float = 12.0
    """Action scale: an action of norm 1 per axis commands this horizontal speed per axis, m/s (10 before the
    agile envelope)."""
    speed_limit: float = 10.0
    """Max_speed of Eq. (16): commanded speeds above it are penalised, m/s (the paper's drone reached 10 m/s in
    simulation; 8 before the agile envelope)."""
    max_episode_steps: int = 400
    """Control steps per episode before truncation (Table 2: 400 = 8 s at 50 Hz)."""
    obs_mode: str = "paper"
    """'paper': (goal - pos)_xy m, vel_xy m/s (4-D); 'ranger': plus n_rays normalised ranges (and their
    changes, see ``ray_history``)."""
    n_rays: int = 16
    """Horizontal range rays (ranger mode), evenly spaced from +x counter-clockwise."""
    ray_range: float = 5.0
    """Range-ray maximum distance, m (a miss reads as 1.0 after normalisation)."""
    ray_inflate: float = 0.0
    """0: physical lidar (MuJoCo rays against the obstacle geoms). > 0: rays against the cylinders grown by
    this margin, m (a C-space range; the footprint radius 0.3555 gives the distance to contact). Analytic,
    cylinders only (see :mod:`drone_nav.envs.rays`)."""
    ray_history: int = 0
    """Ranger mode: also observe how each range changed over the last ``ray_history`` intervals of
    ``history_stride`` control steps (range now minus range then, per ray and interval), so that a moving
    obstacle's motion is observable (one scan alone cannot tell a moving post from a still one)."""
    obs_guide: bool = False
    """Also observe the map's way to the goal: the unit direction (x, y) in which the world's geodesic distance
    field (the one of ``progress_distance = 'geodesic'``: ``geodesic_margin``, ``geodesic_weight``) falls
    fastest at the drone, appended after the ranges (2 values; (0, 0) where it is flat). What a global planner on a
    known map hands a local policy: which way round the obstacles ahead leads to the goal, beyond what the rays see.
    Needs a collision-free way from the start in every world (the field is computed once per world)."""
    obs_movers: int = 0
    """Ranger mode: also observe the ``obs_movers`` nearest moving cylinders (what an obstacle tracker reports),
    nearest surface first, 5 values each, appended last: the centre relative to the drone / ``ray_range`` (x, y),
    the velocity / ``max_command_speed`` (x, y), and the gap from the drone's footprint to the surface / ``ray_range``
    (0 in contact); a slot with no mover, or one whose centre is beyond ``ray_range``, reads (0, 0, 0, 0, 1). One
    scan of ranges shows where a mover is, not where it goes."""
    history_stride: int = 5
    """Control steps per history interval (5 = 0.1 s at 50 Hz)."""
    ray_predict: float = 0.0
    """Ranger mode, s: also observe a predicted scan, the ``n_rays`` ranges cast with every moving cylinder where it
    will be in ``ray_predict`` s at its present velocity (what an obstacle tracker extrapolates; the static cylinders
    where they are), normalised as the ranges and appended after the range history. The present scan shows where a
    mover is, this one where it goes, in the same geometry the policy avoids posts by; in a static world the two
    are the same (range noise, ``RandomizationConfig``, perturbs the present scan only). 0: off. Needs the analytic
    rays (``ray_inflate`` > 0)."""
    arrive_speed: float | None = None
    """None: reaching the goal radius is arrival (the paper). A value: arrival also needs the horizontal
    speed at or below it, m/s, so the policy must stop at the goal instead of flying through it."""
    start_noise: float = 0.1
    """Uniform start perturbation per axis in xy, +-m (seeded)."""
    progress_distance: str = "euclidean"
    """Distance whose decrease the progress term rewards: 'euclidean' (the paper's Dis_t, straight to the
    goal) or 'geodesic' (the shortest way through free space for the drone's footprint, as navigation
    benchmarks use; no local optimum in front of a wall of cylinders; :mod:`drone_nav.envs.geodesic`).
    Static obstacles only (moving cylinders are not in the field). A training signal only: the observation
    is unchanged."""
    geodesic_margin: float = 0.6
    """With 'geodesic' progress: within this distance of the footprint-inflated obstacles each metre of the
    way counts up to 1 + ``geodesic_weight`` times, so the distance falls fastest along ways that keep clear
    of the posts (the privileged expert's soft margin), m; 0: plain shortest-way distance."""
    geodesic_weight: float = 3.0
    """Extra weight of a metre next to an obstacle in the geodesic distance (see ``geodesic_margin``), 1."""
    spread_starts: float = 0.0
    """Share of training episodes that start at a random free point (at least ``spread_clearance`` m from
    every obstacle) whose geodesic distance to the goal is at most the world start's, instead of at the
    world's start: the policy meets the states past every gap early (a start-state curriculum by
    coverage). Evaluation always starts at the world's start (:meth:`for_evaluation`)."""
    spread_clearance: float = 0.3
    """Clearance of spread-out starts beyond the drone's footprint, m."""
    spread_width: float = float("inf")
    """How far from the shortest (soft-margin) way from the world's start to its goal a spread-out start may
    lie, m (inf: anywhere in free space). Starting along the way is the 'restart from a demonstration'
    curriculum of Salimans & Chen (2018), with the planner's way as the demonstration."""
    spread_plain_way: bool = False
    """With a finite ``spread_width`` and a soft margin (``geodesic_margin``, ``geodesic_weight`` > 0): spread-out
    starts also lie within ``spread_width`` of the plain shortest way (no margin), not only of the soft-margin way,
    so that where the two ways part round the posts both get trained, and the policy can learn the shorter one.
    The progress reward keeps the soft-margin field."""
    spread_flown: bool = False
    """Spread-out starts also lie within ``spread_width`` of where the deterministic policy flew in the last
    evaluation's failed episodes (from the world's start; every 0.1 s of each failed flight), as of two
    iterations before the batch (an evaluation flies beside the next collection): the states a flight from
    the start reaches only after the batch's cut (``steps_per_env``), e.g. a route off the planner's way, get
    trained too. Nothing changes while every evaluation episode arrives. Needs ``spread_starts`` > 0 and a
    finite ``spread_width`` and one static world; Ray workers do not apply it (the run warns)."""
    spread_reference: float = 0.0
    """Share of the spread-out starts taken from a fast flight of the world instead of the way: the position and
    velocity at a random time of the privileged expert's minimum-time plan (:func:`drone_nav.expert.mintime_plan`,
    the default :class:`~drone_nav.config.expert.ExpertConfig` at ``speed_limit``: a flight the drone can track),
    the velocity scaled by a factor drawn in [``spread_reference_slowest``, 1], level and with the controller fresh.
    The policy meets the states of a fast flight through the gaps, not only those of a drone at rest there: the
    "restart from a demonstration" of Salimans & Chen (2018) with the plan's whole state as the demonstration (a
    reset distribution: the policy never sees the plan). Needs ``spread_starts`` > 0 and one static world of
    cylinders (planned once, seconds to a minute); where no plan converges the way's starts are used (a warning).
    Measured (train/README.md, "Then at speed"): once solved, 0.5 made random-700007 fly 3.03 -> 2.70 s; five other
    random worlds within 0.05 s of before."""
    spread_reference_slowest: float = 0.5
    """Least factor on the plan's velocity of a ``spread_reference`` start (1: the plan's speed), 1."""
    spread_reference_after_solve: bool = True
    """``spread_reference`` starts only once the run's deterministic evaluation has first reached
    ``PPOConfig.solve_success`` (the training loop switches them on, :meth:`drone_nav.envs.core.NavCore.set_reference`,
    and plans then): until then the spread-out starts are the way's, exactly as without the option, so the way is
    found as before, and the fast flight's states are trained while the specialist gets faster. False: from the
    first batch. Ray workers do not apply it (the run warns)."""
    altitude: float | None = None
    """Flight altitude setpoint, m (None: the world's start height)."""
    min_altitude: float = 0.15
    """Below this height the episode ends as a crash, m."""
    max_altitude: float = 6.0
    """Above this height the episode ends as out of bounds, m."""
    keep_out: tuple[tuple[float, float, float], ...] = ()
    """Soft keep-out zones (x, y, radius), m."""
    points_of_interest: tuple[tuple[float, float, float], ...] = ()
    """Soft points of interest (x, y, radius), m."""
    sensors: bool = False
    """Compute the MJCF sensors at every physics step (the policy and controller never read them; ~7%)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Domain randomisation, noise and latency (off by default)."""

    def __post_init__(self) -> None:
        base.positive(self, "max_command_speed", "speed_limit", "ray_range", "max_altitude")
        base.non_negative(self, "start_noise", "min_altitude", "ray_inflate", "spread_clearance",
                            "geodesic_margin", "geodesic_weight")
        if not (isinstance(self.spread_width, (int, float)) and self.spread_width > 0):
            raise base.ConfigError(self, "spread_width", f"must be > 0 m (inf: anywhere), got {self.spread_width!r}")
        base.one_of(self, "progress_distance", PROGRESS_DISTANCES)
        base.in_range(self, "spread_starts", 0.0, 1.0)
        base.in_range(self, "spread_reference", 0.0, 1.0)
        base.in_range(self, "spread_reference_slowest", 0.0, 1.0)
        if self.spread_reference > 0 and not self.spread_starts > 0:
            raise base.ConfigError(self, "spread_reference", f"needs spread_starts > 0 (a share of the spread-out "
                                   f"starts), got spread_starts {self.spread_starts}")
        if not isinstance(self.spread_reference_after_solve, bool):
            raise base.ConfigError(self, "spread_reference_after_solve",
                                   f"must be true or false, got {self.spread_reference_after_solve!r}")
        for flag, near in (("spread_flown", "the flights"), ("spread_plain_way", "the ways")):
            on = getattr(self, flag)
            if not isinstance(on, bool):
                raise base.ConfigError(self, flag, f"must be true or false, got {on!r}")
            if on and not (self.spread_starts > 0 and math.isfinite(self.spread_width)):
                raise base.ConfigError(self, flag, f"needs spread_starts > 0 and a finite spread_width (starts near "
                                       f"{near}), got {self.spread_starts} and {self.spread_width}")
        base.positive_int(self, "max_episode_steps", "n_rays", "history_stride")
        base.one_of(self, "obs_mode", OBS_MODES)
        base.non_negative_int(self, "ray_history")
        if self.ray_history and self.obs_mode != "ranger":
            raise base.ConfigError(self, "ray_history", "needs obs_mode 'ranger' (the paper observation has no rays)")
        base.non_negative(self, "ray_predict")
        if self.ray_predict and not (self.obs_mode == "ranger" and self.ray_inflate > 0):
            raise base.ConfigError(self, "ray_predict", f"needs obs_mode 'ranger' and the analytic rays (ray_inflate "
                                   f"> 0), got obs_mode {self.obs_mode!r} and ray_inflate {self.ray_inflate}")
        base.non_negative_int(self, "obs_movers")
        if self.obs_movers and self.obs_mode != "ranger":
            raise base.ConfigError(self, "obs_movers", "needs obs_mode 'ranger' (it is scaled by ray_range)")
        if not isinstance(self.obs_guide, bool):
            raise base.ConfigError(self, "obs_guide", f"must be true or false, got {self.obs_guide!r}")
        if self.altitude is not None:
            base.positive(self, "altitude")
        if self.arrive_speed is not None:
            base.positive(self, "arrive_speed")
        for f in ("keep_out", "points_of_interest"):
            for zone in getattr(self, f):
                if len(zone) != 3 or zone[2] <= 0:
                    raise base.ConfigError(self, f, f"zones are (x, y, radius>0), got {zone!r}")

    def for_evaluation(self) -> EnvConfig:
        """The same task as evaluation flies it: every episode from the world's start, and returns in the
        paper's terms (straight-line progress), which need no path to the goal (an evaluation world may have
        none). The policy sees the same observations either way."""
        return dataclasses.replace(self, spread_starts=0.0, spread_flown=False, spread_plain_way=False,
                                   spread_reference=0.0,
                                   progress_distance="euclidean")

    @property
    def uses_geodesic(self) -> bool:
        """Whether the env needs the geodesic distance field of its worlds."""
        return self.progress_distance == "geodesic" or self.spread_starts > 0 or self.obs_guide

    @property
    def ray_blocks(self) -> int:
        """Blocks of ``n_rays`` values in a ranger observation: the ranges, the ``ray_history`` blocks of range
        changes and the predicted scan (``ray_predict`` > 0)."""
        return 1 + self.ray_history + (self.ray_predict > 0)

    @property
    def obs_dim(self) -> int:
        """Observation size."""
        rays = self.n_rays * self.ray_blocks if self.obs_mode == "ranger" else 0
        return 4 + rays + 2 * self.obs_guide + 5 * self.obs_movers
