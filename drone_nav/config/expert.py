"""The privileged expert (a cost-to-go field over the known map) and DAgger imitation of it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from drone_nav.config import base


@dataclass(frozen=True)
class ExpertConfig:
    """A pilot that knows the whole (static) map: it descends a cost-to-go field towards the goal.

    Two laws (``law``). ``"track"`` (the default, issue 13): at the first step of an episode it traces the
    descent path from the drone to the goal, smooths it into an elastic band that keeps ``band_clearance``
    from the obstacles where there is room, gives it a speed profile (turns at ``a_lat``, speeding up at
    ``a_acc``, slowing before turns at ``decel``, capped at ``speed``) and tracks it: velocity command = the
    profile's speed along the path's tangent ``lead_time`` s ahead, plus ``k_cross`` x the cross-track error
    back towards the path; it plans again from where the drone is when it strays more than
    ``replan_error`` from the path. With moving cylinders in view it flies the ``"trace"`` law instead.
    ``"mintime"``: plans the world's minimum-time flight once (:func:`drone_nav.mintime.min_time_trajectory`
    from the world's start at rest, with a fraction of the drone's acceleration and jerk limits and a clearance
    margin: ``mintime_*``; seconds to a minute per world, cached) and tracks it in time (the plan's acceleration
    fed forward through the drone's velocity loop, with position and velocity feedback against where the plan is
    at the episode's clock); where there is no plan (moving cylinders, no converged solve) or the drone strays
    from it, the track law flies. A pilot for evaluation: as a DAgger
    teacher over generated worlds it would solve once per world.
    ``"trace"`` (the law before issue 13's speed pass; presets measured with it pin it):

    The field is the 8-connected grid distance to the goal (m) around the obstacles inflated by the
    footprint, weighted within ``soft_margin`` of them (or, with ``soft_margin`` = 0, around obstacles
    inflated by the footprint plus a hard ``margin``); a second, unweighted field takes over where the
    first has no way. Each control step the expert traces the descent path ahead (``trace_steps`` steps of ``step`` m,
    each to the candidate nearest the goal among ``n_dirs`` reached along a free segment), aims at a
    point on it and flies as fast as the turns of that path allow (see ``a_lat``), capped at ``speed``.
    """

    law: Literal["track", "trace", "mintime"] = "track"
    """``"track"``: plan one smoothed path with a speed profile and track it; ``"trace"``: re-trace the descent path
    every step and fly as fast as its turns allow; ``"mintime"``: plan the minimum-time flight and track it (see above).
    Held-out suite, 20 episodes per world, agile envelope: trace (a_lat 5, speed 8) 100 %, 2.34 x the acceleration-aware
    bound; track 99.9 %, 1.72 x; mintime 100 %, 1.21 x (paper suite 1.32 x; docs/eval.md). As a DAgger teacher the trace
    law is the better one: ``generalist_agile.toml`` with a track-law teacher (``generalist_agile_track.toml``) reached
    46.7 % on the held-out suite at 1.74 x against 84.4 % at 2.62 x (train/README.md); the generalist presets pin ``law
    = "trace"``."""
    speed: float = 10.0
    """Cruise speed cap, m/s (the task's Max_speed, EnvConfig.speed_limit; 8 before issue 13's speed pass)."""
    min_speed: float = 1.0
    """Speed floor, m/s (so it never stalls)."""
    a_lat: float = 5.0
    """Lateral acceleration the turn speed law allows, m/s^2 (lower: slower, safer turns). Held-out suite
    (docs/eval.md), legacy envelope (6.5 m/s^2): 4 (hard margin, 8 traced steps) -> 100 %, 2.58 x the
    min-time bound; 6 (12 steps) -> 98.75 %, 2.31 x; 7 with the soft margin 0.6 m -> 100 %, 2.14 x. Agile
    envelope (9.28 m/s^2, softer velocity loop), 5 episodes per world: 7 -> 96.1 % (collisions in corridor,
    gaps and lattice worlds), 6 -> 98.9 %, **5 -> 100 %**, 4.58 s, 2.34 x the acceleration-aware bound."""
    brake: float = 4.0
    """Deceleration of the stop at the goal (only with EnvConfig.arrive_speed): the speed cap is
    sqrt(arrive_speed^2 + 2 brake d), d = distance left after the lead time, m/s^2."""
    drone_radius: float = 0.36
    """Footprint radius used to inflate the obstacles, m (frame + rotors: 0.3555)."""
    margin: float = 0.25
    """Extra clearance of the main field when it has a hard margin (``soft_margin`` = 0), m."""
    soft_margin: float = 0.6
    """0: the main field is the grid distance around obstacles grown by ``margin`` (a hard margin). > 0:
    instead the distance over the footprint's free space weighted near obstacles (cost x up to
    1 + ``soft_weight`` within ``soft_margin`` m of them, :func:`~drone_nav.world.solvable.cost_to_go`),
    so narrow gaps are flown down the middle, m."""
    soft_weight: float = 3.0
    """Peak cost factor increase of the soft margin (at contact distance)."""
    resolution: float = 0.1
    """Field grid cell, m."""
    step: float = 0.4
    """Length of one traced step (and the candidates' distance), m."""
    trace_steps: int = 12
    """Steps of the traced path ahead."""
    carrot_time: float = 0.3
    """The aim point is this many seconds of flight ahead along the traced path, s."""
    n_dirs: int = 32
    """Candidate headings, evenly spaced."""
    predict: float = 0.2
    """Lead time, s: the path is traced from where the drone will be (pos + predict * vel), since the
    velocity loop takes about 1 / kp_vel_xy = 0.31 s to follow a new command. Without it the expert
    dithers on ridges of the field (equal ways round an obstacle) and can fly into the obstacle."""
    lead_latency: bool = True
    """Under action latency (domain randomisation) lead by each environment's own delay too: trace from
    pos + (predict + delay) * vel, so the command fits the state it will meet when it lands (and DAgger's
    labels are those commands). The expert knows the delay as it knows the map."""
    mover_window: float = 0.5
    """Moving cylinders (the expert sees their positions and velocities): a traced step the drone reaches
    in t s (at its present speed) may not cross the strip a mover sweeps from t - ``mover_window`` to
    t + ``mover_window`` s, s (0: ignore movers, as the static map does)."""
    mover_margin: float = 0.3
    """Clearance kept from that strip beyond the footprint, m."""
    guard_horizon: float = 0.0
    """Trace: a look-ahead guard on the command, s (0: off, the law as measured before it). The drone answers a new
    command only through its velocity loop (time constant 1 / kp_vel_xy), so its momentum can carry it into a post
    on the outside of a turn that the traced path clears. With the guard, each step the expert flies its own law
    forward this long from the drone's state (the traced path, the carrot, that lag) at the command's speed x
    ``guard_scales`` and takes the fastest whose predicted flight keeps ``guard_clearance``."""
    guard_clearance: float = 0.05
    """Trace: clearance beyond the footprint (``drone_radius``) the guard's predicted flight must keep, m (or the
    clearance the drone has now, where that is less)."""
    guard_scales: tuple[float, ...] = (1.0, 0.8, 0.6, 0.45, 0.3, 0.15)
    """Trace: fractions of the law's speed the guard tries, fastest first (where none keeps the clearance: the one
    whose flight comes least close)."""
    # ------------------------------------------------------------------ the "track" law
    a_acc: float = 8.5
    """Track: acceleration of the speed profile along the path, m/s^2 (the envelope's max_acc_xy is 9.28)."""
    decel: float = 5.0
    """Track: deceleration of the speed profile before a turn, m/s^2 (6, with a_lat 6: 84 % on the held-out suite)."""
    path_step: float = 0.2
    """Track: spacing of the planned path's points, m."""
    path_points: int = 200
    """Track: points of a planned path (path_points x path_step m; it plans again at the end if short)."""
    band_iterations: int = 60
    """Track: elastic-band passes over the traced path (each: every point halfway towards its neighbours'
    midpoint, then pushed away from obstacles closer than ``band_clearance``)."""
    band_clearance: float = 0.5
    """Track: clearance beyond the footprint the band pushes towards, m (0.4: 99.7 %, 1.66 x; 0.5: 100 %,
    1.71 x; held-out, 10 episodes per world)."""
    band_floor: float = 0.15
    """Track: no band move takes a point closer than this to an obstacle (beyond the footprint) unless the
    traced path already was, m."""
    curvature_window: int = 5
    """Track: the curvature at a point is the turn between the chords to the points this many before and
    after it, over their mean length (points)."""
    curvature_smooth: int = 3
    """Track: half-width of the running mean over the curvature (points; the traced path's 32 headings make
    it jagged)."""
    lead_time: float = 0.4
    """Track: the command takes the path's tangent and profile speed this many seconds of flight ahead of
    the drone's nearest path point, s (0.3: 98.3 %; 0.5: 61 %: it cuts corners)."""
    k_cross: float = 2.0
    """Track: velocity towards the path per metre of cross-track error, 1/s."""
    replan_error: float = 0.3
    """Track: plan again from the drone when it is this far from its path, m. As a pilot 0.3 and 1.0 fly the
    same (held-out: 99.9 %, 1.73 x and 1.72 x; replanning every step: 100 %, 1.74 x over 5 episodes per
    world); as a DAgger teacher 0.3 taught a 44 % student where 1.0 taught 22 % (the trace law: 42 %) in
    tests/test_expert.py's small setup: the nearer the label is to a function of the state, the better."""
    # ------------------------------------------------------------------ the "mintime" law
    mintime_acc: float = 0.9
    """Mintime: the planned flight's acceleration limit, as a fraction of the flown drone's ``max_acc_xy`` (the
    velocity loop needs some headroom to catch up; tuning worlds as for ``mintime_delay``: 0.95 flies the same,
    100 %, 1.34x)."""
    mintime_jerk: float = 0.5
    """Mintime: the planned flight's jerk limit, as a fraction of :func:`drone_nav.mintime.airframe_jerk` at the
    drone's ``max_acc_xy`` and ``max_rate_rp`` (that is the limit at full tilt; near level the airframe manages
    about half of it)."""
    mintime_margin: float = 0.1
    """Mintime: clearance the planned flight keeps beyond ``drone_radius``, m (room for the tracking error; each
    0.05 m costs about 0.16 s on paper-random: 2.39 s with none, 2.57, 2.74, 2.90 s at 0.05, 0.1, 0.15 m)."""
    mintime_intervals: int = 80
    """Mintime: intervals of the plan's transcription (:func:`drone_nav.mintime.min_time_trajectory`'s ``n``;
    fewer solve faster and coarser)."""
    mintime_kp: float = 9.0
    """Mintime: acceleration asked per metre of position error against the plan at the episode's clock, 1/s^2.
    Tuning worlds (see ``mintime_delay``): kp 6, kv 4 at a 0.15 m margin keep 0.041 m of clearance beyond the
    footprint at least; kp 9, kv 5 keep 0.078 m, and 0.039 m at a 0.1 m margin (100 %, 1.31x the accel bound
    against 1.35x)."""
    mintime_kv: float = 5.0
    """Mintime: acceleration asked per m/s of velocity error against the plan, 1/s."""
    mintime_delay: float = 0.15
    """Mintime: the acceleration fed forward is the plan's this many seconds ahead (the drone needs about that
    long to tilt to a new acceleration beyond what its velocity loop's gain accounts for), s. On 12 generated
    tuning worlds (six styles, 25 and 34 cylinders, seeds 500001-2, not the suites; 10 episodes each; kp 6,
    kv 4, margin 0.15 m): 0.15 s 100 %, 1.35x the accel bound, least clearance beyond the footprint 0.04 m;
    0.1 s 100 %, 1.35x, but grazing (-0.015 m); 0.2 s collides (90 % in one world)."""
    mintime_stray: float = 0.5
    """Mintime: a drone this far from where its plan has it flies the track law for the rest of its episode, m."""

    def __post_init__(self) -> None:
        base.positive(self, "speed", "min_speed", "a_lat", "brake", "drone_radius", "resolution", "step",
                      "carrot_time", "a_acc", "decel", "path_step", "lead_time", "replan_error", "mintime_jerk",
                      "mintime_stray")
        base.in_range(self, "mintime_acc", 1e-3, 1.0)
        base.non_negative(self, "mintime_margin", "mintime_kp", "mintime_kv", "mintime_delay")
        base.non_negative(self, "band_clearance", "band_floor", "k_cross")
        base.positive_int(self, "path_points", "curvature_window", "mintime_intervals")
        if self.mintime_intervals < 4:
            raise base.ConfigError(self, "mintime_intervals", f"must be >= 4, got {self.mintime_intervals}")
        base.non_negative_int(self, "band_iterations", "curvature_smooth")
        base.one_of(self, "law", ("track", "trace", "mintime"))
        base.non_negative(self, "margin", "predict", "mover_window", "mover_margin", "soft_margin", "soft_weight",
                          "guard_horizon", "guard_clearance")
        if not self.guard_scales or any(not 0.0 < x <= 1.0 for x in self.guard_scales):
            raise base.ConfigError(self, "guard_scales", f"must be fractions in (0, 1], got {self.guard_scales}")
        base.positive_int(self, "n_dirs", "trace_steps")
        if self.min_speed > self.speed:
            raise base.ConfigError(self, "min_speed", f"{self.min_speed} m/s is above speed {self.speed} m/s")


@dataclass(frozen=True)
class ImitationConfig:
    """DAgger (Ross et al. 2011): fly a mix of expert and student, label every visited state with the
    expert's action, fit the student's mean action to all labels gathered so far, repeat.

    The student is the PPO actor of the run's [ppo] config, so PPO can fine-tune it afterwards.
    """

    iterations: int = 20
    """DAgger rounds."""
    steps_per_iteration: int = 200
    """Control steps per round for every drone (frames per round = this x num_envs)."""
    beta0: float = 1.0
    """Probability that the expert flies (instead of the student) in round 0."""
    beta_decay: float = 0.7
    """beta_k = beta0 * beta_decay^k."""
    fit_steps: int = 300
    """Gradient steps per round, each on ``minibatch_size`` samples drawn from all data so far (a fixed
    cost per round: epochs over the whole aggregate would grow with every round)."""
    minibatch_size: int = 4096
    """Samples per gradient step."""
    lr: float = 1e-3
    """Adam learning rate."""
    max_samples: int = 3_000_000
    """Aggregated data kept (oldest dropped first), samples."""
    eval_every: int = 2
    """Evaluate the student every this many rounds (0: only at the end)."""
    ppo_std: float = 0.1
    """Exploration std (action units) the actor starts PPO fine-tuning with, after DAgger."""
    critic_warmup: int = 5
    """First PPO iterations after DAgger that train only the critic (the actor waits for useful advantages)."""
    dodge_weight: float = 0.0
    """Extra weight of the labels where the teacher turns away from the goal: a sample counts
    1 + dodge_weight * (1 - cos a) / 2 in the fit, a the angle between the expert's command and the goal
    direction (1 flying straight at the goal, 1 + dodge_weight braking or reversing). Most states are easy
    cruising; the few where the teacher dodges decide collisions (0: every label counts the same)."""
    mover_weight: float = 0.0
    """Extra weight of the labels taken near a moving cylinder: a sample counts
    1 + mover_weight * max(0, 1 - gap / mover_gap) in the fit (times its ``dodge_weight`` factor), gap the
    drone's footprint-to-surface distance to the nearest mover when the label was taken (1 beyond ``mover_gap``,
    1 + mover_weight in contact). Close encounters with movers are a small share of the aggregate, and the
    teacher's evasions there are what the student must copy (0: off)."""
    mover_gap: float = 1.0
    """Gap from a mover below which ``mover_weight`` starts to count, m."""
    clutter_weight: float = 0.0
    """Extra weight of the labels taken close to any cylinder (static or moving): a sample counts
    1 + clutter_weight * max(0, 1 - clearance / clutter_gap) in the fit (times its other factors), clearance the
    drone's footprint-to-surface distance to the nearest cylinder when the label was taken (1 beyond
    ``clutter_gap``, 1 + clutter_weight in contact). Threading a post field whose C-space gaps are ~0.6 m
    passes within ~0.3 m of a post on either side, and such states are a small share of the aggregate (0: off).
    Measured once, ``clutter_weight = 3`` beside ``generalist_wide.toml``: the student followed its teacher
    17-19 % closer near cylinders and still flew the hand-made suite at 65.0 % against 71.7 % (train/README.md)."""
    clutter_gap: float = 0.5
    """Clearance below which ``clutter_weight`` starts to count, m."""
    mirror: bool = False
    """Fit every minibatch with a random half of its labels mirrored in the line x = y (observation permuted by
    :func:`drone_nav.task.mirror_permutation`, action x and y swapped): the paper's geometry, (0, 0) to (10, 10), is
    symmetric in that line and so is the teacher, so each label is two; at no extra cost per gradient step."""
    final_fit_steps: int = 0
    """After the last round's fit, this many more gradient steps on all the labels gathered, with the learning
    rate annealed from ``lr`` to 0 (cosine): the rounds' constant rate leaves the student where its last
    minibatches pushed it; an annealed fit settles it on the whole aggregate (0: none)."""

    def __post_init__(self) -> None:
        base.positive_int(self, "iterations", "steps_per_iteration", "fit_steps", "minibatch_size", "max_samples")
        base.non_negative(self, "eval_every")
        base.in_range(self, "beta0", 0.0, 1.0)
        base.in_range(self, "beta_decay", 0.0, 1.0)
        base.positive(self, "lr", "ppo_std")
        base.non_negative(self, "dodge_weight", "mover_weight", "clutter_weight")
        base.positive(self, "mover_gap", "clutter_gap")
        if not (isinstance(self.final_fit_steps, int) and self.final_fit_steps >= 0):
            raise base.ConfigError(self, "final_fit_steps", f"needs an integer >= 0, got {self.final_fit_steps!r}")
        if self.critic_warmup < 0:
            raise base.ConfigError(self, "critic_warmup", f"must be >= 0, got {self.critic_warmup}")
        if not isinstance(self.mirror, bool):
            raise base.ConfigError(self, "mirror", f"must be true or false, got {self.mirror!r}")

    def check_round(self, num_envs: int) -> None:
        """Raise ConfigError when ``max_samples`` cannot hold one round of ``num_envs`` drones."""
        per_round = self.steps_per_iteration * num_envs
        if self.max_samples < per_round:
            raise base.ConfigError(self, "max_samples", f"{self.max_samples} cannot hold one round "
                                   f"(steps_per_iteration x num_envs = {per_round})")

