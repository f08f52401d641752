"""PPO hyperparameters (Liu & Suzuki 2023, Algorithm 1 and Table 2) as a frozen, validated dataclass.

Units: frames are environment control steps summed over the parallel environments (one control
step = 1 / ``ControllerConfig.velocity_hz`` = 0.02 s of flight); rates are per gradient step.
The preset files under ``train/`` (``paper.toml``, ``fast.toml``) fill these fields.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from drone_nav.config import base

ADVANTAGES = ("gae", "paper")
ACTIVATIONS = ("relu", "tanh")
DISTRIBUTIONS = ("normal", "tanh_normal")
DEVICES = ("cpu",)


@dataclass(frozen=True)
class PPOConfig:
    """Clipped-objective PPO with a Gaussian actor and a state-value critic."""

    num_envs: int = 64
    """Parallel simulated drones stepped together (-)."""
    frames_per_batch: int = 25_600
    """Frames collected per iteration over all drones (Table 2 "timesteps per batch"); must be a multiple of
    num_envs. Every drone is reset at the start of each iteration (Algorithm 1 line 4): with
    frames_per_batch / num_envs below the episode limit, training episodes are cut there (bootstrapped with
    V, not ended). The fast preset's 200 of 400 steps learn faster per frame; 100 did not learn
    (train/README.md)."""
    total_frames: int = 10_000_000
    """Training budget, frames (Table 2 "max steps"); rounded down to whole iterations. 0 (no PPO) is
    allowed only after DAgger (a preset's ``[imitation]`` table)."""
    frames_after_solve: int = 0
    """Stop this many frames past the first evaluation with success >= ``solve_success`` (rounded up to whole
    iterations), or at total_frames if that comes first; 0 = off (always total_frames). total_frames is then the
    budget of a map not yet solved: the default gives a hard map up to 5 M frames to find the way, and one
    solved early the ~3 M frames in which it keeps getting faster (train/README.md)."""
    solve_success: float = 0.95
    """Deterministic evaluation success that counts as solved for ``frames_after_solve`` (fraction)."""
    practice_shrink: float = 0.0
    """A map not solved after ``practice_after`` frames (and, with ``practice_below_slack``, only a tight one) is
    practised with its cylinders this much thinner, m (each keeps at least half its radius;
    :meth:`~drone_nav.world.layout.World.shrunk`): its gaps are twice that wider.
    Collection and evaluations fly the practice map until one of its evaluations reaches ``solve_success`` (or for
    ``practice_frames``); from the batch two iterations later on they fly the map itself again, with the same
    networks and optimiser. best.pt, ``solve_success`` (``frames_after_solve``) and ``--target-success`` count the
    map's evaluations only; frames count from the run's start, practice included. One static map, collected in
    this process (Ray workers collect on the map itself, with a warning); 0: off (train/README.md, "Then unstuck
    where the map is tight"; the default preset sets 0.075 m below 0.3 m of slack)."""
    practice_below_slack: float | None = None
    """``practice_shrink``: practise only a map whose widest way from start to goal leaves the drone less than this
    many metres a side (:func:`drone_nav.world.widest_slack`, the arena walls included), m; None: any map. A map
    with more room trains exactly as without practice."""
    practice_after: int = 0
    """``practice_shrink``: frames on the map itself before the practice starts if the map is not solved by then
    (judged by the evaluations two iterations back), frames; 0: practise from the start."""
    practice_frames: int = 2_000_000
    """``practice_shrink``: the most frames to practise for before going back to the map itself, frames."""
    route_check: float | None = None
    """Once the map is solved, where the deterministic policy's path from the start is longer than this many times
    the shortest way (the median of the evaluation's arrived episodes; :func:`drone_nav.rl.routecheck.path_ratio`),
    a second policy trains from scratch on the map practised ``practice_shrink`` m thinner first (whatever
    ``practice_below_slack``), up to its own solve, and the run goes on with it where its way is within this (else
    with the first; :mod:`drone_nav.rl.routecheck`). A specialist keeps the way round the posts it first learns,
    and practice changes that way on some maps (train/README.md, "Then the shorter way"). None: off (the default
    preset sets 1.2). One static map that ``practice_below_slack`` does not practise anyway, PPO from scratch in
    this process, no ``--target-success``; needs ``practice_shrink`` > 0 and ``practice_below_slack``."""
    route_check_frames: int = 2_000_000
    """``route_check``: the second policy's budget to its solve, frames (unsolved by then: the first trains on)."""
    route_check_reference: bool = True
    """``route_check``: where the second (practised) policy's way is long too, a third trains from scratch, practised
    as the second and with its share of spread-out starts from the minimum-time flight (``EnvConfig.spread_reference``)
    from its first batch, not only once solved; the run goes on with it where its way is within ``route_check``.
    Neither long way met the fast way's states before its solve; random-990011: 4.24 -> 2.69 s (train/README.md,
    "Then the shorter way"). No effect where ``spread_reference`` is 0. False: two policies at most."""
    epochs: int = 4
    """Passes over each batch per iteration (Table 2 "parameter update times per iteration")."""
    minibatch_size: int = 6_400
    """Frames per gradient step; must divide frames_per_batch (= frames_per_batch: one full-batch step per epoch)."""
    lr: float = 1e-3
    """Adam learning rate, per gradient step (Table 2: 3e-4)."""
    anneal_lr: bool = False
    """Linearly decay the learning rate to 0 over total_frames."""
    clip_epsilon: float = 0.2
    """PPO ratio clip epsilon of Eq. (13) (-)."""
    gamma: float = 0.99
    """Discount per control step (Table 2 "discount rate of reward") (-)."""
    gae_lambda: float = 0.95
    """GAE lambda (-); used only when advantage = 'gae'."""
    advantage: str = "gae"
    """'gae': generalised advantage estimation with gae_lambda. 'paper': Algorithm 1 lines 13-14 / Eq. (11),
    rewards-to-go R_t = sum_k gamma^k r_{t+k} minus V(s_t); computed with TorchRL's GAE at lambda = 1, which is
    exactly the discounted return minus V (bootstrapped with V only where a trajectory is cut by the time limit
    or the batch end, never after a crash or an arrival)."""
    normalize_advantage: bool = True
    """Standardise advantages per minibatch (as the reference PPO implementations the paper follows do)."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of both actor and critic MLPs (-); (64, 64) is the paper's three-layer net (Fig. 9)."""
    activation: str = "tanh"
    """Hidden activation: 'relu' (paper) or 'tanh'."""
    distribution: str = "normal"
    """Action distribution: 'normal' (a Gaussian, the env clips actions to [-1, 1]; paper) or 'tanh_normal'
    (squashed into [-1, 1])."""
    learned_std: bool = True
    """Learn a state-independent log standard deviation per action (False: fixed at init_std, as in the paper)."""
    init_std: float = 0.5
    """Initial (or fixed) standard deviation of each action, in action units ([-1, 1] = +-max_command_speed).
    The paper's "covariance matrix element value 0.5" is a diagonal covariance of 0.5, i.e.
    std = sqrt(0.5) = 0.7071 (the paper preset uses that)."""
    min_std: float = 0.0
    """Floor of the learned standard deviation, in action units (0: none). PPO shrinks a learned std as the policy
    settles (0.075 to ~0.013 within 3 M frames in the default preset without a floor), and with it the
    exploration a specialist needs to keep getting faster once it has found the way (train/README.md; the
    default preset sets 0.03)."""
    noise_correlation: float = 0.0
    """Correlation time of the exploration noise in collection, s (0: white, drawn afresh at every control step,
    as in the paper). The collected action is loc + scale * eps with eps an AR(1) process per drone,
    eps_t = rho eps_(t-1) + sqrt(1 - rho^2) xi_t, rho = exp(-control period / noise_correlation), restarted at
    each batch: every eps_t is N(0, 1), so the action's logged log-probability is the policy's own Gaussian, as
    with generalised state-dependent exploration (Raffin et al. 2022). At 50 Hz white noise is averaged away by
    the velocity loop; correlated noise moves the drone (train/README.md). 'normal' distribution only; with
    Ray workers each worker's noise runs on across batches instead of restarting."""
    entropy_coef: float = 0.0
    """Weight of the entropy bonus in the loss (-)."""
    anchor_coef: float = 0.0
    """Weight of an anchor to the policy PPO starts from, in the loss (-): anchor_coef x the mean squared
    difference (action units) between the actor's mean action and that of a frozen copy of the actor taken when
    PPO begins (after DAgger, or from ``--init-from``), on each minibatch's observations. Fine-tuning an imitated
    policy with PPO otherwise trades its caution for speed and collides (train/README.md); 0: no anchor."""
    critic_coef: float = 0.5
    """Weight of the critic's squared error (Eq. 14) in the loss (-)."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip (-); inf disables clipping (paper)."""
    normalize_obs: bool = True
    """Standardise observations with running mean/std (updated after each iteration, frozen within one and
    stored in checkpoints)."""
    obs_std_floor: float = 1e-3
    """Least standard deviation the standardisation divides by, in observation units: an entry that barely
    varied in the data the statistics came from (a tracked-mover slot training seldom filled, EnvConfig.obs_movers)
    would otherwise read tens of standard deviations off when it does change. Applied wherever the statistics are
    used (training, evaluation, export), from the checkpoint's config."""
    seed: int = 0
    """Seed of the networks' initialisation, action sampling and the training environments' start noise."""
    eval_every: int = 5
    """Evaluate the deterministic policy every this many iterations (0: only at the end)."""
    eval_episodes: int = 100
    """Evaluation episodes (one per evaluation drone, deterministic mean action)."""
    eval_seed: int = 1_000_003
    """Seed of the evaluation episodes' start perturbations (the same episodes at every evaluation)."""
    device: str = "cpu"
    """Torch device (only 'cpu' is supported)."""
    torch_threads: int = 1
    """Torch intra-op threads for the networks (the physics uses the other core)."""
    env_threads: int = 0
    """MuJoCo batch threads for the physics (0: in the calling thread)."""

    def __post_init__(self) -> None:
        base.positive_int(self, "num_envs", "frames_per_batch", "epochs", "minibatch_size", "eval_episodes",
                          "torch_threads")
        base.non_negative_int(self, "seed", "eval_every", "eval_seed", "env_threads", "frames_after_solve")
        base.in_range(self, "solve_success", 0.0, 1.0)
        base.non_negative(self, "practice_shrink")
        if self.practice_below_slack is not None:
            base.positive(self, "practice_below_slack")
        base.non_negative_int(self, "practice_frames", "practice_after")
        base.positive_int(self, "route_check_frames")
        if not isinstance(self.route_check_reference, bool):
            raise base.ConfigError(self, "route_check_reference", f"must be true or false, got "
                                   f"{self.route_check_reference!r}")
        if self.route_check is not None:
            if not (isinstance(self.route_check, (int, float)) and not isinstance(self.route_check, bool)
                    and self.route_check >= 1.0):
                raise base.ConfigError(self, "route_check", f"is a path over the shortest way's, >= 1 (None: off), "
                                       f"got {self.route_check!r}")
            if self.practice_shrink <= 0 or self.practice_below_slack is None:
                raise base.ConfigError(self, "route_check", "trains its second policy on the map practised with "
                                       "thinner posts, and only on maps the preset does not practise anyway: it "
                                       "needs practice_shrink > 0 and practice_below_slack")
        if self.practice_shrink > 0 and not self.eval_every:
            raise base.ConfigError(self, "practice_shrink", "needs evaluations to see the practice map solved "
                                   "(eval_every > 0)")
        if self.frames_after_solve and not self.eval_every:
            raise base.ConfigError(self, "frames_after_solve", "needs evaluations to find the solve (eval_every > 0)")
        base.positive(self, "lr", "init_std", "obs_std_floor")
        base.in_range(self, "clip_epsilon", 1e-6, 1.0)
        base.in_range(self, "gamma", 0.0, 1.0)
        base.in_range(self, "gae_lambda", 0.0, 1.0)
        base.non_negative(self, "entropy_coef", "critic_coef", "noise_correlation", "anchor_coef", "min_std")
        if self.noise_correlation > 0 and self.distribution != "normal":
            raise base.ConfigError(self, "noise_correlation", f"needs distribution 'normal', got {self.distribution!r}")
        if not (isinstance(self.max_grad_norm, (int, float)) and self.max_grad_norm > 0
                and not math.isnan(self.max_grad_norm)):
            raise base.ConfigError(self, "max_grad_norm", f"must be > 0 (inf disables), got {self.max_grad_norm!r}")
        base.one_of(self, "advantage", ADVANTAGES)
        base.one_of(self, "activation", ACTIVATIONS)
        base.one_of(self, "distribution", DISTRIBUTIONS)
        base.one_of(self, "device", DEVICES)
        if not isinstance(self.hidden, tuple) or not self.hidden or any(
                not isinstance(h, int) or isinstance(h, bool) or h < 1 for h in self.hidden):
            raise base.ConfigError(self, "hidden", f"must be a non-empty tuple of integers >= 1, got {self.hidden!r}")
        if self.frames_per_batch % self.num_envs:
            raise base.ConfigError(self, "frames_per_batch", f"{self.frames_per_batch} is not a multiple of "
                                   f"num_envs = {self.num_envs}")
        if self.frames_per_batch % self.minibatch_size:
            raise base.ConfigError(self, "minibatch_size", f"{self.minibatch_size} does not divide "
                                   f"frames_per_batch = {self.frames_per_batch}")
        if not isinstance(self.total_frames, int) or isinstance(self.total_frames, bool) or self.total_frames < 0:
            raise base.ConfigError(self, "total_frames", f"must be an integer >= 0, got {self.total_frames!r}")
        if 0 < self.total_frames < self.frames_per_batch:
            raise base.ConfigError(self, "total_frames", f"{self.total_frames} is less than one batch "
                                   f"(frames_per_batch = {self.frames_per_batch})")

    @property
    def steps_per_env(self) -> int:
        """Control steps each drone takes per iteration."""
        return self.frames_per_batch // self.num_envs

    @property
    def iterations(self) -> int:
        """Training iterations (whole batches) in total_frames."""
        return self.total_frames // self.frames_per_batch

    def planned_iterations(self, solved_frames: int | None) -> int:
        """Iterations this run trains: ``iterations``, or fewer when it was solved at ``solved_frames`` (None: not
        yet) and ``frames_after_solve`` stops it that many frames later."""
        if not self.frames_after_solve or solved_frames is None:
            return self.iterations
        return min(self.iterations, -(-(solved_frames + self.frames_after_solve) // self.frames_per_batch))

    @property
    def minibatches(self) -> int:
        """Gradient steps per epoch."""
        return self.frames_per_batch // self.minibatch_size

    @property
    def lmbda(self) -> float:
        """The lambda handed to TorchRL's GAE: gae_lambda, or 1.0 for the paper's rewards-to-go minus V."""
        return 1.0 if self.advantage == "paper" else self.gae_lambda

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (tuples become lists)."""
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], base_cfg: PPOConfig | None = None) -> PPOConfig:
        """Build from a (possibly partial) dict over ``base_cfg`` (default: the class defaults).

        Raises :class:`~drone_nav.config.base.ConfigError` on an unknown key or a bad value.
        """
        base.reject_unknown(cls, d)
        merged = (base_cfg or cls()).to_dict()
        merged.update(d)
        merged["hidden"] = tuple(merged["hidden"])
        for f in ("max_grad_norm", "lr", "init_std", "clip_epsilon", "gamma", "gae_lambda", "entropy_coef",
                  "critic_coef", "noise_correlation", "anchor_coef", "min_std", "route_check"):
            if isinstance(merged[f], int) and not isinstance(merged[f], bool):
                merged[f] = float(merged[f])
        return cls(**merged)
