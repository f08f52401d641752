"""Spread-out starts near the failed evaluation flights (``EnvConfig.spread_flown``, issue 13): a policy whose
flight from the start leaves the planner's way, past where a training batch cuts it, gets trained there."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import tiny_preset
from scipy.spatial import cKDTree

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig
from drone_nav.envs.core import NavCore
from drone_nav.envs.geodesic import GeodesicField
from drone_nav.flights import fly
from drone_nav.rl.checkpoint import load_checkpoint
from drone_nav.rl.evaluate import FLOWN_EVERY, evaluate, failed_flights
from drone_nav.rl.loop import FLOWN_LAG, History, flown_for
from drone_nav.train import main
from drone_nav.world.layout import World

FLOWN = EnvConfig(progress_distance="geodesic", spread_starts=1.0, spread_width=1.0, spread_flown=True,
                  start_noise=0.0)


def _wall_world() -> World:
    """Start (0, 0), goal (10, 0); a wall of posts across x = 5 with one gap at y = 4: the way bends north."""
    posts = [(5.0, y, 0.25, 3.0) for y in np.arange(-5.75, 6.0, 0.5) if abs(y - 4.0) > 0.9]
    return World(name="wall", bounds=np.array([-2.0, -6.0, 14.0, 6.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([10.0, 0.0, 1.0]), goal_radius=0.5, cylinders=np.array(posts).reshape(-1, 4))


def _way(core: NavCore) -> np.ndarray:
    geo, _ = core._geodesic(core.worlds[0])
    way = geo.descent(core.worlds[0].start[:2])
    return geo.grid.centres(way[:, 0], way[:, 1])


def test_spread_starts_follow_the_failed_flights_and_only_them() -> None:
    w = _wall_world()
    core = NavCore(w, 400, env_cfg=FLOWN, seed=1)
    way = cKDTree(_way(core))
    core.reset()
    assert np.all(way.query(core.sim.pos[:, :2])[0] <= 1.0 + 0.1)  # the way's band alone
    # A failed flight south along x = 1..4 at y = -4, far from the way (which bends north to the gap).
    flight = np.stack([np.linspace(1.0, 4.0, 31), np.full(31, -4.0)], axis=1)
    assert core.set_flown(flight) > 0
    core.reset()
    xy = core.sim.pos[:, :2]
    d_way, d_flight = way.query(xy)[0], cKDTree(flight).query(xy)[0]
    assert np.all(np.minimum(d_way, d_flight) <= 1.0 + 0.1)  # near the way or near the flight
    near_flight = d_way > 1.5
    assert near_flight.mean() > 0.2 and np.all(d_flight[near_flight] <= 1.1)
    g = GeodesicField(w, core.drone_cfg.airframe.footprint_radius, soft_margin=FLOWN.geodesic_margin,
                      soft_weight=FLOWN.geodesic_weight)
    far = g(xy) > g(w.start[None, :2])[0] + 0.2
    assert not np.any(far & (d_way <= 1.0)) and np.any(far)  # the flight's band may lie farther than the start
    clear = np.min(np.hypot(*(xy[:, None, :] - w.cylinders[None, :, :2]).transpose(2, 0, 1)) - w.cylinders[:, 2],
                   axis=1)
    assert np.all(clear >= core.drone_cfg.airframe.footprint_radius + FLOWN.spread_clearance - 0.1)
    # Points outside the grid or not finite add nothing; None goes back to the way alone.
    assert core.set_flown(np.array([[100.0, 100.0], [np.nan, 0.0]])) == 0
    core.reset()
    assert np.all(way.query(core.sim.pos[:, :2])[0] <= 1.1)
    core.set_flown(flight)
    core.set_flown(None)
    core.reset()
    assert np.all(way.query(core.sim.pos[:, :2])[0] <= 1.1)


def test_flown_starts_need_the_setting_spread_starts_and_a_width() -> None:
    with pytest.raises(ValueError, match="spread_flown"):
        NavCore(_wall_world(), 2, env_cfg=dataclasses.replace(FLOWN, spread_flown=False)).set_flown(np.zeros((1, 2)))
    with pytest.raises(ConfigError, match="spread_flown"):
        EnvConfig(spread_flown=True)  # no spread-out starts
    with pytest.raises(ConfigError, match="spread_flown"):
        EnvConfig(spread_flown=True, spread_starts=0.5)  # anywhere already: no band to widen
    with pytest.raises(ConfigError, match="spread_flown"):
        EnvConfig(spread_flown="yes", spread_starts=0.5, spread_width=1.0)  # type: ignore[arg-type]
    assert FLOWN.for_evaluation().spread_flown is False


class _Heading:
    """Flies every drone at a constant command (action units)."""

    def __init__(self, action: tuple[float, float]) -> None:
        self.action = np.array(action)

    def reset(self, core: NavCore, ids: np.ndarray) -> None:
        pass

    def __call__(self, core: NavCore, obs: np.ndarray) -> np.ndarray:
        return np.tile(self.action, (core.nsim, 1))


def test_an_evaluation_records_where_its_failed_episodes_flew() -> None:
    empty = dataclasses.replace(_wall_world(), cylinders=np.zeros((0, 4)))
    core = NavCore(empty, 4, env_cfg=dataclasses.replace(FLOWN.for_evaluation(), start_noise=0.5), seed=0)
    f = fly(core, _Heading((0.0, 0.3)))  # north, out of the arena
    assert np.all(f.outcome == task.OUT_OF_BOUNDS)
    every = round(FLOWN_EVERY * core.drone_cfg.controller.velocity_hz)
    some = np.array([True, False, True, False])
    xy = failed_flights(f, some)
    expect = np.concatenate([f.pos[i, :f.steps[i] + 1:every, :2] for i in (0, 2)])
    np.testing.assert_array_equal(xy, expect)  # each failed flight from its start to its end, every 0.1 s
    assert len(xy) == sum(f.steps[i] // every + 1 for i in (0, 2)) and xy[:, 1].max() > 5.0
    away = evaluate(core, _Heading((0.0, 0.3)), seed=0)
    assert away.out_of_bounds == 1.0 and away.to_dict()["out_of_bounds"] == 1.0 and "failed_xy" not in away.to_dict()
    np.testing.assert_array_equal(away.failed_xy, failed_flights(f, np.ones(4, dtype=bool)))
    arrive = evaluate(core, _Heading((0.3, 0.0)), seed=0)  # straight at the goal
    assert arrive.success == 1.0 and arrive.failed_xy.shape == (0, 2)


def test_a_batch_starts_near_the_evaluation_two_iterations_before() -> None:
    a, b = np.zeros((1, 2)), np.ones((1, 2))
    hist = History(flown=[(3, a), (7, b)])
    assert FLOWN_LAG == 2
    assert flown_for(hist, 4) is None
    assert flown_for(hist, 5) is a and flown_for(hist, 8) is a and len(hist.flown) == 2
    assert flown_for(hist, 9) is b and hist.flown == [(7, b)]  # the older evaluation's flights are dropped


def _preset(tmp_path: Path) -> Path:
    p = tmp_path / "flown.toml"
    p.write_text(tiny_preset(epochs=1, total_frames=800, eval_episodes=3).replace(
        "[env]\n", '[env]\nobs_mode = "ranger"\nn_rays = 8\nray_inflate = 0.3555\nprogress_distance = "geodesic"\n'
        "spread_starts = 0.5\nspread_width = 0.3\nspread_flown = true\n"))
    return p


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in {"time_s", "fps", "collect_s", "update_s", "eval_s"}}
                for r in csv.DictReader(f)]


def test_a_run_with_flown_starts_repeats_resumed_and_with_evaluation_beside_it(tmp_path: Path) -> None:
    """The flights an evaluation records change the starts of the batch two iterations on, whether it flies in
    turn or beside the next collection, and the checkpoint carries them: a resumed run ends where an
    uninterrupted one does."""
    preset = _preset(tmp_path)
    runs = {m: tmp_path / m for m in ("on", "off", "split")}
    for m in ("on", "off"):
        main(["--preset-file", str(preset), "--run-dir", str(runs[m]), "--no-progress", "--background-eval", m])
    main(["--preset-file", str(preset), "--run-dir", str(runs["split"]), "--no-progress", "--background-eval", "off",
          "--stop-after", "3"])
    main(["--resume", str(runs["split"]), "--no-progress", "--background-eval", "off"])
    rows = _rows(runs["off"])
    cells = [int(r["flown_cells"]) for r in rows]
    assert len(rows) == 5 and cells[:FLOWN_LAG] == [0, 0] and max(cells) > 0  # the flights did change the starts
    assert all(r["eval_out_of_bounds"] != "" for r in rows)
    assert _rows(runs["on"]) == rows == _rows(runs["split"])
    a, b, c = (load_checkpoint(runs[m] / "checkpoints" / "latest.pt") for m in ("off", "on", "split"))
    assert [k for k, _ in a["history"]["flown"]] == [2, 3, 4]  # from the one batch 4 used on
    for other in (b, c):
        for part in ("actor", "critic"):
            assert all(torch.equal(v, other[part][k]) for k, v in a[part].items()), part
        assert all(torch.equal(x, y) for (_, x), (_, y) in zip(a["history"]["flown"], other["history"]["flown"],
                                                               strict=True))


def test_flown_starts_are_refused_on_a_world_source(tmp_path: Path) -> None:
    preset = _preset(tmp_path)
    preset.write_text(preset.read_text() + '[world]\nstyles = ["random"]\ncount_min = 8\ncount_max = 12\n')
    with pytest.raises(ConfigError, match="spread_flown"):
        main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "r"), "--no-progress"])
    assert not (tmp_path / "r").exists()
