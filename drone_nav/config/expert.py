"""The privileged expert (a cost-to-go field over the known map) and DAgger imitation of it."""

from __future__ import annotations

from dataclasses import dataclass

from drone_nav.config import base


@dataclass(frozen=True)
class ExpertConfig:
    """A pilot that knows the whole (static) map: it descends a cost-to-go field towards the goal.

    The field is the 8-connected grid distance to the goal (m) around the obstacles inflated by the
    footprint, weighted within ``soft_margin`` of them (or, with ``soft_margin`` = 0, around obstacles
    inflated by the footprint plus a hard ``margin``); a second, unweighted field takes over where the
    first has no way. Each control step the expert traces the descent path ahead (``trace_steps`` steps of ``step`` m,
    each to the candidate nearest the goal among ``n_dirs`` reached along a free segment), aims at a
    point on it and flies as fast as the turns of that path allow (see ``a_lat``), capped at ``speed``.
    """

    speed: float = 8.0
    """Cruise speed cap, m/s (the task's Max_speed, EnvConfig.speed_limit)."""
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

    def __post_init__(self) -> None:
        base.positive(self, "speed", "min_speed", "a_lat", "brake", "drone_radius", "resolution", "step",
                      "carrot_time")
        base.non_negative(self, "margin", "predict", "mover_window", "mover_margin", "soft_margin", "soft_weight")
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

    def __post_init__(self) -> None:
        base.positive_int(self, "iterations", "steps_per_iteration", "fit_steps", "minibatch_size", "max_samples")
        base.non_negative(self, "eval_every")
        base.in_range(self, "beta0", 0.0, 1.0)
        base.in_range(self, "beta_decay", 0.0, 1.0)
        base.positive(self, "lr", "ppo_std")
        base.non_negative(self, "dodge_weight")
        if self.critic_warmup < 0:
            raise base.ConfigError(self, "critic_warmup", f"must be >= 0, got {self.critic_warmup}")

    def check_round(self, num_envs: int) -> None:
        """Raise ConfigError when ``max_samples`` cannot hold one round of ``num_envs`` drones."""
        per_round = self.steps_per_iteration * num_envs
        if self.max_samples < per_round:
            raise base.ConfigError(self, "max_samples", f"{self.max_samples} cannot hold one round "
                                   f"(steps_per_iteration x num_envs = {per_round})")

