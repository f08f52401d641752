"""Fly N episodes with any pilot (policy or baseline), record them, and measure them.

A *pilot* is any object with ``reset(core, ids)`` and ``__call__(core, obs) -> actions (N, 2)``.
Each environment of the :class:`~drone_nav.envs.core.NavCore` flies exactly one episode; the record
keeps every control step so that plots and videos replay the same flights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from drone_nav import task
from drone_nav.envs.core import NavCore
from drone_nav.world.solvable import polyline_length


class Pilot(Protocol):
    """What :func:`fly` needs from a policy or a baseline."""

    def reset(self, core: NavCore, ids: np.ndarray) -> None:
        """Called after the environments ``ids`` start an episode."""

    def __call__(self, core: NavCore, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 2) in [-1, 1] for observations (N, obs_dim)."""
        ...


@dataclass
class Flights:
    """Recorded episodes; T = the longest episode's control steps + 1 (index 0 = the start state).

    Entries past an episode's end repeat its last state.
    """

    pos: np.ndarray
    """(N, T, 3) m, world frame."""
    vel: np.ndarray
    """(N, T, 3) m/s."""
    cmd: np.ndarray
    """(N, T, 2) commanded horizontal velocity, m/s (index t = the command applied after state t)."""
    qpos: np.ndarray
    """(N, T, nq) full MuJoCo positions (for video replay)."""
    mocap: np.ndarray
    """(N, T, nmocap, 3) moving-obstacle positions, m (nmocap = 0 without movers)."""
    steps: np.ndarray
    """(N,) control steps flown."""
    outcome: np.ndarray
    """(N,) outcome codes (:data:`drone_nav.task.OUTCOMES`)."""
    returns: np.ndarray
    """(N,) episode returns."""
    dt: float
    """Control period, s."""
    worlds: list
    """The N episodes' worlds."""
    hold_pos: np.ndarray | None = None
    """(N, H + 1, 3) m: positions while the pilot keeps flying for H control steps after arriving
    (index 0 = the arrival state; only rows of arrived episodes are meaningful), or None without a hold."""
    hold_collision: np.ndarray | None = None
    """(N,) bool: the drone hit something (or the floor) during the hold."""


def fly(core: NavCore, pilot: Pilot, hold_steps: int = 0) -> Flights:
    """Fly one episode in each environment of ``core`` (reset first) and record it.

    ``hold_steps`` > 0: a drone that arrives keeps flying under its pilot, towards the same goal, for that
    many more control steps (its episode record still ends at arrival); :attr:`Flights.hold_pos` records
    those positions, from which :func:`episode_metrics` measures the goal overshoot.
    """
    if hold_steps < 0:
        raise ValueError(f"hold_steps must be >= 0, got {hold_steps}")
    n = core.nsim
    obs = core.reset()
    pilot.reset(core, np.arange(n))
    tmax = core.env_cfg.max_episode_steps
    nq = core.sim.qpos.shape[1]
    pos = np.zeros((n, tmax + 1, 3))
    vel = np.zeros((n, tmax + 1, 3))
    cmd = np.zeros((n, tmax + 1, 2))
    qpos = np.zeros((n, tmax + 1, nq))
    nmocap = core.wm.model.nmocap
    mocap_live = core.sim.batch.bind("mocap_pos") if nmocap else np.zeros((n, 0, 3))
    mocap = np.zeros((n, tmax + 1, nmocap, 3))
    pos[:, 0], vel[:, 0], qpos[:, 0], mocap[:, 0] = core.sim.pos, core.sim.vel, core.sim.qpos, mocap_live
    done = np.zeros(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    outcome = np.zeros(n, dtype=np.int64)
    returns = np.zeros(n)
    hold_pos = np.zeros((n, hold_steps + 1, 3)) if hold_steps else None
    hold_collision = np.zeros(n, dtype=bool)
    hold_k = np.zeros(n, dtype=np.int64)  # hold steps flown
    holding = np.zeros(n, dtype=bool)
    t = 0
    while (not done.all() or holding.any()) and t < tmax + hold_steps:
        action = np.asarray(pilot(core, obs), dtype=np.float64)
        action[done & ~holding] = 0.0  # finished drones hover; their records are frozen below
        obs, reward, _, code = core.step(action)
        if holding.any():
            h = np.flatnonzero(holding)
            hold_k[h] += 1
            hold_pos[h, hold_k[h]] = core.sim.pos[h]  # type: ignore[index]
            hold_collision[h] |= code[h] == task.COLLISION
            holding[h[(hold_k[h] >= hold_steps) | hold_collision[h]]] = False
        t += 1
        live = ~done
        if not live.any():  # only holds are still flying (t may be past the record's end)
            continue
        cmd[live, t - 1] = np.clip(action[live], -1, 1) * core.env_cfg.max_command_speed
        pos[live, t], vel[live, t], qpos[live, t] = core.sim.pos[live], core.sim.vel[live], core.sim.qpos[live]
        mocap[live, t] = mocap_live[live]
        returns[live] += reward[live]
        ended = live & (code != task.RUNNING)
        steps[ended] = t
        outcome[ended] = code[ended]
        done |= ended
        if hold_steps:
            arrived = ended & (code == task.ARRIVED)
            holding |= arrived
            hold_pos[arrived, 0] = core.sim.pos[arrived]  # type: ignore[index]
    t_end = int(steps.max()) if done.all() else t
    if hold_pos is not None:  # a hold cut short by a collision keeps its last position
        for i in range(n):
            hold_pos[i, hold_k[i] + 1:] = hold_pos[i, hold_k[i]]
    for arr in (pos, vel, qpos, mocap):
        for i in range(n):
            arr[i, steps[i] + 1:t_end + 1] = arr[i, steps[i]]
    return Flights(pos=pos[:, :t_end + 1], vel=vel[:, :t_end + 1], cmd=cmd[:, :t_end + 1], qpos=qpos[:, :t_end + 1],
                   mocap=mocap[:, :t_end + 1],
                   steps=steps, outcome=outcome, returns=returns, dt=1.0 / core.drone_cfg.controller.velocity_hz,
                   worlds=list(core.worlds), hold_pos=hold_pos, hold_collision=hold_collision if hold_steps else None)


def episode_metrics(f: Flights, i: int, footprint: float) -> dict[str, float | str | bool]:
    """Metrics of episode ``i``: outcome, time (s), path length (m), speeds (m/s), energy proxy, clearance (m).

    ``min_clearance_m``: smallest horizontal distance from the drone's centre to an obstacle surface
    minus the ``footprint`` radius (m); <= 0 means the footprint touched.
    With a hold (:func:`fly` ``hold_steps``), an arrived episode also gets ``overshoot_m``: the farthest
    the drone got past the goal, from its first entry into the goal radius to the end of the hold, along
    its direction of flight at that entry (horizontal velocity), m, >= 0;
    ``hold_max_distance_m``: its largest horizontal distance from the goal during the hold;
    ``hold_final_distance_m``: the distance at the hold's end; ``hold_collision``.
    """
    k = int(f.steps[i])
    p = f.pos[i, :k + 1]
    speed = np.linalg.norm(f.vel[i, 1:k + 1, :2], axis=1) if k else np.zeros(1)
    u2 = np.sum(f.cmd[i, :k] ** 2, axis=1)
    energy = float(np.abs(np.diff(np.concatenate([[0.0], u2]))).sum())
    clearance = f.worlds[i].clearance(p[:, :2])
    code = int(f.outcome[i])
    return {
        "outcome": task.OUTCOMES[code],
        "success": code == task.ARRIVED,
        "time_s": k * f.dt,
        "path_length_m": polyline_length(p[:, :2]),
        "max_speed_mps": float(speed.max()),
        "mean_speed_mps": float(speed.mean()),
        "energy_proxy": energy,
        "min_clearance_m": float(clearance.min() - footprint) if np.isfinite(clearance.min()) else float("inf"),
        "return": float(f.returns[i]),
        **(_hold_metrics(f, i) if f.hold_pos is not None and code == task.ARRIVED else {}),
    }


def _hold_metrics(f: Flights, i: int) -> dict[str, float | bool]:
    goal = np.asarray(f.worlds[i].goal, dtype=float)[:2]
    k = int(f.steps[i])
    near = np.linalg.norm(f.pos[i, :k + 1, :2] - goal, axis=1) <= f.worlds[i].goal_radius
    e = int(np.argmax(near)) if near.any() else k  # first entry into the goal radius
    v = f.vel[i, e, :2]
    to_goal = goal - f.pos[i, 0, :2]
    along = v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-6 else to_goal / max(float(np.linalg.norm(to_goal)), 1e-9)
    track = np.concatenate([f.pos[i, e:k + 1, :2], f.hold_pos[i, :, :2]]) - goal  # type: ignore[index]
    dist = np.linalg.norm(f.hold_pos[i, :, :2] - goal, axis=1)  # type: ignore[index]
    return {"overshoot_m": float(max(0.0, float((track @ along).max()))), "hold_max_distance_m": float(dist.max()),
            "hold_final_distance_m": float(dist[-1]), "hold_collision": bool(f.hold_collision[i])}  # type: ignore[index]


def summarize(f: Flights, name: str, footprint: float) -> dict[str, object]:
    """Per-world summary (the ``worlds[]`` entries of the eval JSON schema, see docs/eval.md)."""
    eps = [episode_metrics(f, i, footprint) for i in range(len(f.steps))]
    n = len(eps)
    ok = [e for e in eps if e["success"]]

    def mean(key: str, rows: list[dict]) -> float | None:
        vals = [float(r[key]) for r in rows if np.isfinite(float(r[key]))]
        return float(np.mean(vals)) if vals else None

    return {
        "name": name,
        "episodes": n,
        "success_rate": len(ok) / n,
        "collision_rate": sum(e["outcome"] in ("collision", "out_of_bounds") for e in eps) / n,
        "timeout_rate": sum(e["outcome"] == "timeout" for e in eps) / n,
        "mean_time_to_goal_s": mean("time_s", ok),
        "mean_path_length_m": mean("path_length_m", ok),
        "max_speed_mps": max(float(e["max_speed_mps"]) for e in eps),
        "mean_speed_mps": float(np.mean([e["mean_speed_mps"] for e in eps])),
        "mean_energy_proxy": mean("energy_proxy", eps),
        "min_clearance_m": min(float(e["min_clearance_m"]) for e in eps),
        "mean_return": float(np.mean([e["return"] for e in eps])),
        **({"hold_s": (f.hold_pos.shape[1] - 1) * f.dt, "mean_overshoot_m": mean("overshoot_m", ok),
            "max_overshoot_m": max((float(e["overshoot_m"]) for e in ok), default=None),
            "mean_hold_final_distance_m": mean("hold_final_distance_m", ok),
            "hold_collision_rate": (sum(bool(e["hold_collision"]) for e in ok) / len(ok)) if ok else None}
           if f.hold_pos is not None else {}),
        "episodes_detail": eps,
    }
