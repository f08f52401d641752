"""How closely can a network fit a DAgger student's labels, and how well does that carry to labels it did not see?

The student (a checkpoint trained with ``[imitation]``) flies its own training worlds (the run's ``world_source``,
optionally with movers added) and its preset's teacher labels every control step, as a late DAgger round would.
The labels of 80 % of the drones train fresh networks of the given sizes (the run's activation and initialisation,
its observation standardisation, DAgger's own fit: Adam, minibatches drawn with replacement, optionally with
``ImitationConfig.mirror``); the other drones' labels are held out. Prints, per network, the mean squared action
error (action units; the RMS command error in m/s beside it) on the training and the held-out labels, and on the
held-out labels within 1 m of a mover and within 0.5 m of a post; the checkpoint's own network first.

``--mixture K`` also fits, per size, a mixture density network (K Gaussian components over the command, fitted by
their negative log-likelihood) and scores the mean of its most probable component, the command such a student would
fly, and (``best_component``) the nearest component mean with at least 5 % of the weight: if the teacher's labels are
multimodal where it dodges (pass ahead or behind a mover) and a squared-error fit averages the modes, these are the
errors that fall.

    python eval/label_fit.py --checkpoint runs/X/checkpoints/best.pt --hidden 256x256 512x512 --mirror \\
        --steps 2000 --movers 4 --fit-steps 12000 --mixture 3 --json fit.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP

from drone_nav import task
from drone_nav.config.preset import imitation_configs
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import NavCore
from drone_nav.envs.sources import world_source
from drone_nav.expert import ExpertPilot
from drone_nav.rl.checkpoint import CheckpointError, load_checkpoint
from drone_nav.rl.imitation import Mirror, fit_labels
from drone_nav.rl.models import ACTIVATIONS, make_actor, mean_net
from drone_nav.rl.policy import PolicyPilot
from drone_nav.world.files import atomic_write
from drone_nav.world.generate import add_movers

HELD_OUT = 0.2
"""Share of the drones whose labels are held out."""
MIN_WEIGHT = 0.05
"""A mixture component counts for ``best_component`` from this weight on."""


class MixtureNet(nn.Module):
    """An MLP giving K Gaussian components over the 2-D command: ``forward`` returns (logits (M, K), means (M, K, 2),
    log-stds (M, K, 2)); called as a command net (:meth:`mode`) it flies the most probable component's mean."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...], k: int, activation: type[nn.Module]) -> None:
        super().__init__()
        self.k = k
        self.body = MLP(in_features=obs_dim, out_features=5 * k, num_cells=list(hidden), activation_class=activation)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        out = self.body(x)
        logits, mu, log_std = out[:, :self.k], out[:, self.k:3 * self.k], out[:, 3 * self.k:]
        return logits, mu.reshape(-1, self.k, 2), log_std.reshape(-1, self.k, 2).clamp(-7.0, 2.0)

    def nll(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Mean negative log-likelihood of the commands ``y`` (M, 2)."""
        logits, mu, log_std = self(x)
        comp = torch.distributions.Independent(torch.distributions.Normal(mu, log_std.exp()), 1)
        mix = torch.distributions.MixtureSameFamily(torch.distributions.Categorical(logits=logits), comp)
        return -mix.log_prob(y).mean()

    def mode(self, x: torch.Tensor) -> torch.Tensor:
        """(M, 2): the mean of each row's most probable component."""
        logits, mu, _ = self(x)
        return mu[torch.arange(len(x)), logits.argmax(-1)]

    def best(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """(M,): the squared error (mean over the 2 axes) of the component mean nearest ``y`` among those with
        at least :data:`MIN_WEIGHT` of the weight."""
        logits, mu, _ = self(x)
        err = (mu - y[:, None, :]).square().mean(-1)
        return torch.where(logits.softmax(-1) >= MIN_WEIGHT, err, torch.inf).min(-1).values


def collect(state: dict[str, Any], steps: int, envs: int, movers: int = 0, moving_speed: float = 2.0,
            seed: int = 0) -> dict[str, np.ndarray]:
    """``steps`` control steps of ``envs`` drones flown by the checkpoint ``state``'s student in its training worlds
    (``movers`` moving cylinders at up to ``moving_speed`` m/s added), labelled by its teacher: raw observations
    (M, D), teacher actions (M, 2), the footprint's gap to the nearest mover and to the nearest cylinder (M,) m,
    and each label's drone (M,)."""
    cfg = state["config"]
    if not cfg.get("imitation"):
        raise ValueError("the checkpoint has no [imitation] table: no teacher to label the student's flights")
    pilot = PolicyPilot.from_state(state)
    source = dict(cfg["world_source"])
    if movers and source["kind"] == "mixed":  # 0..movers of them per episode, at one speed in 0..moving_speed
        source.update(moving=movers, moving_speed=moving_speed, moving_random=True)
    worlds = world_source(source)
    if movers and source["kind"] != "mixed":  # one world: the movers placed once
        worlds = add_movers(WorldConfig(moving=movers, moving_speed=moving_speed), worlds, np.random.default_rng(seed))
    core = NavCore(worlds, envs, env_cfg=pilot.env_cfg, drone_cfg=pilot.drone_cfg, seed=seed)
    teacher = ExpertPilot(imitation_configs(cfg["imitation"])[1])
    obs = core.reset()
    teacher.reset(core, np.arange(envs))
    rows: dict[str, list[np.ndarray]] = {"obs": [], "act": [], "mover_gap": [], "clearance": [], "drone": []}
    for _ in range(steps):
        rows["obs"].append(obs.copy())
        rows["act"].append(teacher(core, obs))
        rows["mover_gap"].append(core.mover_gap())
        rows["clearance"].append(core.clearance())
        rows["drone"].append(np.arange(envs))
        obs, _, _, code = core.step(pilot.act(obs))
        ended = np.flatnonzero(code != task.RUNNING)
        if ended.size:
            obs = core.reset(ended)
            teacher.reset(core, ended)
    return {k: np.concatenate(v) for k, v in rows.items()}


def _errors(net: torch.nn.Module, x: torch.Tensor, y: torch.Tensor, masks: dict[str, np.ndarray],
            vmax: float) -> dict[str, Any]:
    with torch.no_grad():
        if isinstance(net, MixtureNet):
            err, best = (net.mode(x) - y).square().mean(-1).numpy(), net.best(x, y).numpy()
        else:
            err, best = (net(x) - y).square().mean(-1).numpy(), None
    out: dict[str, Any] = {}
    for name, m in masks.items():
        mse = float(err[m].mean()) if m.any() else None
        out[name] = {"labels": int(m.sum()), "mse": mse,
                     "rms_command_error_mps": None if mse is None else float(np.sqrt(2.0 * mse) * vmax)}
        if best is not None:
            out[name]["best_component_mse"] = float(best[m].mean()) if m.any() else None
    return out


def fit_networks(state: dict[str, Any], data: dict[str, np.ndarray], hidden: list[tuple[int, ...]],
                 mirror: bool = False, fit_steps: int = 12000, minibatch: int = 1024, lr: float = 1e-3,
                 seed: int = 0, mixtures: tuple[int, ...] = ()) -> list[dict[str, Any]]:
    """Fit a fresh network of each size in ``hidden`` (and, with ``mirror``, each again through the mirror; and a
    :class:`MixtureNet` of each size with each component count in ``mixtures``) on the training drones' labels of
    ``data`` (:func:`collect`); their errors and the checkpoint's own network's."""
    pilot = PolicyPilot.from_state(state)
    vmax = pilot.env_cfg.max_command_speed
    loc, scale = pilot.loc, pilot.scale
    x = (torch.as_tensor(data["obs"], dtype=torch.float32) - loc) / scale
    y = torch.as_tensor(data["act"], dtype=torch.float32)
    drones = int(data["drone"].max()) + 1
    held = data["drone"] >= drones - max(1, round(HELD_OUT * drones))
    if held.all():
        raise ValueError(f"{drones} drone(s) cannot be split into training and held-out labels: fly at least 2")
    masks = {"held_out": held, "held_out_near_mover": held & (data["mover_gap"] < 1.0),
             "held_out_near_post": held & (data["clearance"] < 0.5) & (data["mover_gap"] >= 1.0)}
    tr = torch.as_tensor(~held)
    x_tr, y_tr = x[tr], y[tr]
    rows = [{"network": "checkpoint", "hidden": list(pilot.ppo_cfg.hidden), "mirror": None,
             **_errors(mean_net(pilot.actor), x, y, {"train": ~held, **masks}, vmax)}]
    for h in hidden:
        for mirrored in ((False, True) if mirror else (False,)):
            torch.manual_seed(seed)
            cfg = dataclasses.replace(pilot.ppo_cfg, hidden=tuple(h))
            net = mean_net(make_actor(cfg, pilot.env_cfg.obs_dim, Bounded(low=-1.0, high=1.0, shape=(2,))))
            opt = torch.optim.Adam(net.parameters(), lr=lr)
            t0 = time.perf_counter()
            m = Mirror(task.mirror_permutation(pilot.env_cfg), loc, scale) if mirrored else None
            fit_labels(net, opt, x_tr, y_tr, None, fit_steps, minibatch, torch.Generator().manual_seed(seed), mirror=m)
            rows.append({"network": "x".join(map(str, h)), "hidden": list(h), "mirror": mirrored,
                         "fit_s": round(time.perf_counter() - t0, 1),
                         **_errors(net, x, y, {"train": ~held, **masks}, vmax)})
        for k in mixtures:
            torch.manual_seed(seed)
            mdn = MixtureNet(pilot.env_cfg.obs_dim, tuple(h), k, ACTIVATIONS[pilot.ppo_cfg.activation])
            t0 = time.perf_counter()
            fit_labels(mdn, torch.optim.Adam(mdn.parameters(), lr=lr), x_tr, y_tr, None, fit_steps, minibatch,
                       torch.Generator().manual_seed(seed), loss_fn=mdn.nll)
            rows.append({"network": "x".join(map(str, h)) + f" mdn{k}", "hidden": list(h), "mirror": False,
                         "components": k, "fit_s": round(time.perf_counter() - t0, 1),
                         **_errors(mdn, x, y, {"train": ~held, **masks}, vmax)})
    return rows


def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in text.split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give layer widths joined by x, e.g. 256x256") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: every layer needs at least 1 unit")
    return sizes


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--hidden", type=_hidden, nargs="+", default=[(256, 256)], help="network sizes, e.g. 256x256")
    ap.add_argument("--mirror", action="store_true", help="fit each size again with ImitationConfig.mirror")
    ap.add_argument("--steps", type=int, default=2000, help="control steps flown per set of drones")
    ap.add_argument("--envs", type=int, default=64, help="drones flown at once")
    ap.add_argument("--movers", type=int, default=4, help="a second set of flights with this many movers (0: none)")
    ap.add_argument("--moving-speed", type=float, default=2.0)
    ap.add_argument("--fit-steps", type=int, default=12000)
    ap.add_argument("--minibatch", type=int, default=1024)
    ap.add_argument("--mixture", type=int, nargs="*", default=[],
                    help="also fit a mixture density network of each size with this many components")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    for flag in ("steps", "envs", "fit_steps", "minibatch"):
        if getattr(args, flag) < 1:
            ap.error(f"--{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    if args.movers < 0:
        ap.error(f"--movers must be >= 0, got {args.movers}")
    if any(k < 2 for k in args.mixture):
        ap.error(f"--mixture needs at least 2 components, got {args.mixture}")
    try:
        state = load_checkpoint(args.checkpoint)
        sets = [collect(state, args.steps, args.envs, 0, seed=args.seed)]
        if args.movers:
            sets.append(collect(state, args.steps, args.envs, args.movers, args.moving_speed, args.seed + 1))
        data = {k: np.concatenate([s[k] for s in sets]) for k in sets[0]}
        rows = fit_networks(state, data, args.hidden, args.mirror, args.fit_steps, args.minibatch, seed=args.seed,
                            mixtures=tuple(args.mixture))
    except (ValueError, OSError, CheckpointError) as err:
        ap.error(str(err))
    print(f"{'network':<14}{'mirror':>7}{'train':>10}{'held out':>10}{'near mover':>12}{'near post':>11}"
          "   (mean squared action error; RMS command error, m/s, in brackets)")
    for r in rows:
        cells = [f"{r[k]['mse']:.5f}" if r[k]["mse"] is not None else "-"
                 for k in ("train", "held_out", "held_out_near_mover", "held_out_near_post")]
        print(f"{r['network']:<14}{r['mirror']!s:>7}{cells[0]:>10}{cells[1]:>10}{cells[2]:>12}{cells[3]:>11}"
              f"   ({r['held_out']['rms_command_error_mps']:.2f} m/s held out)")
        if "components" in r:  # the nearest component's error: what a perfect choice among the modes would fly
            best = [f"{r[k]['best_component_mse']:.5f}" if r[k]["best_component_mse"] is not None else "-"
                    for k in ("train", "held_out", "held_out_near_mover", "held_out_near_post")]
            print(f"{'  best comp.':<14}{'':>7}{best[0]:>10}{best[1]:>10}{best[2]:>12}{best[3]:>11}")
    res = {"checkpoint": str(args.checkpoint), "labels": len(data["act"]), "steps": args.steps,
           "envs": args.envs, "movers": args.movers, "fit_steps": args.fit_steps, "minibatch": args.minibatch,
           "mixture": args.mixture, "rows": rows}
    if args.json:
        atomic_write(args.json, json.dumps(res, indent=2).encode())
    return res


if __name__ == "__main__":
    main()
