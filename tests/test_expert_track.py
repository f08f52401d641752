"""The expert's track law (issue 13, point 3): one smoothed path per episode with a speed profile, tracked with
cross-track feedback; real MuJoCo flights on held-out worlds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drone_nav import task
from drone_nav.config.expert import ExpertConfig
from drone_nav.envs.core import NavCore
from drone_nav.expert import ExpertPilot
from drone_nav.flights import fly
from drone_nav.world import load_world

HELDOUT = Path(__file__).parents[1] / "eval" / "suites" / "heldout"


def _planned(world_name: str, cfg: ExpertConfig) -> tuple[ExpertPilot, NavCore, np.ndarray]:
    """The track law's path (P, 2) for one environment of a held-out world, planned from its start."""
    core = NavCore(load_world(HELDOUT / f"{world_name}.json"), 1, seed=0)
    core.reset()
    expert = ExpertPilot(cfg)
    expert.reset(core, np.arange(1))
    expert.track_velocity(core.sim.pos[:, :2].copy(), np.zeros((1, 2)))
    paths = expert._path
    assert paths is not None
    return expert, core, paths.pts[0, :paths.count[0]].copy()


def _turning(path: np.ndarray) -> float:
    """Total absolute heading change along a polyline, rad."""
    d = np.diff(path, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    a = np.arctan2(d[:, 1], d[:, 0])
    return float(np.abs(np.angle(np.exp(1j * np.diff(a)))).sum())


def test_track_path_reaches_the_goal_shorter_and_smoother_than_the_traced_descent() -> None:
    """The elastic band keeps the traced descent path's way (start to goal, off every obstacle) and makes it
    shorter and far less jagged than the 32-heading trace."""
    banded_expert, core, banded = _planned("gaps-25-900001", ExpertConfig())
    raw_expert, _, raw = _planned("gaps-25-900001", ExpertConfig(band_iterations=0))
    goal = core.worlds[0].goal[:2]
    for path in (banded, raw):
        np.testing.assert_allclose(path[0], core.sim.pos[0, :2])
        assert np.linalg.norm(path[-1] - goal) < 0.3
    clear = banded_expert._clearance(np.zeros(1, dtype=np.int64), banded[None])[0]
    assert clear.min() > 0.0  # no point inside an obstacle grown by the footprint
    raw_clear = raw_expert._clearance(np.zeros(1, dtype=np.int64), raw[None])[0]
    assert clear.min() >= min(raw_clear.min(), ExpertConfig().band_floor) - 1e-6
    length = float(np.linalg.norm(np.diff(banded, axis=0), axis=1).sum())
    raw_length = float(np.linalg.norm(np.diff(raw, axis=0), axis=1).sum())
    assert length < raw_length
    assert _turning(banded) < 0.8 * _turning(raw)  # measured: 2.6 against 3.9 rad


def test_track_speed_profile_obeys_its_limits() -> None:
    """Along the planned path: at most ``speed``, starting from the present speed, speeding up at most at
    ``a_acc`` and slowing at most at ``decel`` (v^2 changes by <= 2 a per metre), slower where the path turns."""
    cfg = ExpertConfig()
    expert, _, path = _planned("random-15-900001", cfg)
    paths = expert._path
    assert paths is not None
    v = paths.speed[0, :paths.count[0]]
    gap = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert v.max() <= cfg.speed + 1e-9 and v.min() >= cfg.min_speed - 1e-9
    assert v[0] == pytest.approx(cfg.min_speed)  # planned from hover
    dv2 = np.diff(v**2)
    assert np.all(dv2 <= 2.0 * cfg.a_acc * gap + 1e-6)
    assert np.all(-dv2 <= 2.0 * cfg.decel * gap + 1e-6)
    assert v.max() > 0.8 * cfg.speed  # it does reach cruise somewhere
    heading = np.arctan2(*np.diff(path, axis=0).T[::-1])
    turn = np.abs(np.angle(np.exp(1j * (heading[10:] - heading[:-10]))))  # over 2 m
    assert v[5:-6][turn > 0.8].mean() < v[5:-6][turn < 0.1].mean()  # slower in turns than on the straights


def test_track_steers_back_to_its_path_and_replans_when_far_off() -> None:
    """A fifth of a metre off its path the command points back towards it; two metres off, the expert plans a
    new path from where the drone is."""
    expert, _, path = _planned("random-25-900001", ExpertConfig())
    paths = expert._path
    assert paths is not None
    j = 20
    normal = np.array([-paths.tangent[0, j, 1], paths.tangent[0, j, 0]])
    paths.near[0] = j
    vel = 3.0 * paths.tangent[0, j][None]
    on = expert.track_velocity(path[j][None], vel)[0]
    for side in (1.0, -1.0):
        paths.near[0] = j
        off = path[j] + side * 0.2 * normal
        cmd = expert.track_velocity(off[None], vel)[0]
        assert side * float((cmd - on) @ normal) < -0.3  # k_cross 2/s x 0.2 m = 0.4 m/s back towards the path
        np.testing.assert_allclose(paths.pts[0, :len(path)], path)  # no new plan
    far = path[j] + 2.0 * normal
    expert.track_velocity(far[None], np.zeros((1, 2)))
    np.testing.assert_allclose(paths.pts[0, 0], far)


@pytest.mark.parametrize("name", ["cluster-25-900001", "gaps-34-900002", "lattice-25-900002", "corridor-15-900001"])
def test_track_flies_held_out_worlds_faster_than_the_trace_law(name: str) -> None:
    """Ten episodes from perturbed starts: all arrive, in at most 85 % of the trace law's time (measured on the
    whole held-out suite: 1.71 x against 2.35 x the acceleration-aware bound)."""
    world = load_world(HELDOUT / f"{name}.json")
    track = fly(NavCore(world, 10, seed=1), ExpertPilot(ExpertConfig()))
    trace = fly(NavCore(world, 10, seed=1), ExpertPilot(ExpertConfig(law="trace", speed=8.0)))
    assert np.all(track.outcome == task.ARRIVED), track.outcome.tolist()
    assert np.all(trace.outcome == task.ARRIVED)
    assert track.steps.mean() <= 0.85 * trace.steps.mean()


def test_track_replans_only_the_strayed_environments_each_in_its_own_world() -> None:
    """Two worlds over four drones; two stray and are re-planned together: each new path is the one a pilot of
    that drone's world alone plans from there, and the others keep theirs."""
    worlds = [load_world(HELDOUT / f"{n}.json") for n in ("gaps-25-900001", "cluster-25-900001")]
    core = NavCore(worlds, 4, seed=5)
    core.reset()
    assert core.worlds[2] is not core.worlds[3]  # the two re-planned drones fly different worlds
    expert = ExpertPilot(ExpertConfig())
    expert.reset(core, np.arange(4))
    start = core.sim.pos[:, :2].copy()
    expert.track_velocity(start, np.zeros((4, 2)))
    paths = expert._path
    assert paths is not None
    kept = paths.pts[[0, 1]].copy()
    moved = start.copy()
    moved[[2, 3]] += np.array([3.0, 0.5])  # far off their paths, still in free space
    expert.track_velocity(moved, np.zeros((4, 2)))
    np.testing.assert_array_equal(paths.pts[[0, 1]], kept)
    for i in (2, 3):
        alone = NavCore(core.worlds[i], 1, seed=0)
        alone.reset()
        lone = ExpertPilot(ExpertConfig())
        lone.reset(alone, np.arange(1))
        lone.track_velocity(moved[i][None], np.zeros((1, 2)))
        assert lone._path is not None
        assert paths.count[i] == lone._path.count[0] > 2
        np.testing.assert_allclose(paths.pts[i], lone._path.pts[0])
