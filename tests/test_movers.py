"""Moving cylinders: data, files, kinematics (bounce), collisions and range rays."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import weighted_dagger_round

from drone_nav import task
from drone_nav.baseline import BaselinePilot
from drone_nav.config.env import EnvConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import NavCore
from drone_nav.flights import fly
from drone_nav.world import World, WorldFileError, generate, load_world, save_world


def _world(movers: list[tuple[float, ...]]) -> World:
    return World(name="movers", bounds=np.array([-5.0, -5.0, 15.0, 15.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5, movers=np.array(movers, dtype=float))


def test_generated_movers_round_trip_json_and_refuse_text(tmp_path: Path) -> None:
    w = generate(WorldConfig(moving=3, moving_speed=1.5), np.random.default_rng(0))
    assert w.movers.shape == (3, 6)
    np.testing.assert_allclose(np.hypot(w.movers[:, 4], w.movers[:, 5]), 1.5)
    save_world(w, tmp_path / "w.json")
    assert load_world(tmp_path / "w.json") == w
    with pytest.raises(WorldFileError, match="moving"):
        save_world(w, tmp_path / "w.txt")


def test_movers_move_and_bounce_inside_the_bounds() -> None:
    core = NavCore(_world([(12.0, 12.0, 0.3, 3.0, 2.0, 1.0)]), 1, seed=0)
    core.reset()
    xs = []
    for _ in range(200):
        core.step(np.zeros((1, 2)))
        xs.append(core._movers[0, 0, :2].copy())
    xs = np.array(xs)
    assert xs[:, 0].max() <= 15.0 - 0.3 + 1e-9 and xs[:, 1].max() <= 15.0 - 0.3 + 1e-9
    assert np.any(np.diff(xs[:, 0]) < 0) and np.any(np.diff(xs[:, 1]) < 0)  # bounced back on both axes
    mocap = core.sim.batch.bind("mocap_pos")[0, core.wm.mover_mocap[0]]
    np.testing.assert_allclose(mocap[:2], xs[-1])


def test_a_mover_hits_a_hovering_drone_and_rays_see_it() -> None:
    cfg = EnvConfig(obs_mode="ranger", n_rays=4, ray_range=6.0, start_noise=0.0)
    core = NavCore(_world([(5.0, 0.0, 0.3, 3.0, -2.0, 0.0)]), 1, env_cfg=cfg, seed=0)
    obs = core.reset()
    assert obs[0, 4] == pytest.approx((5.0 - 0.3) / 6.0, abs=1e-6)  # ray 0 points along +x
    for _ in range(200):
        obs, _, _, code = core.step(np.zeros((1, 2)))
        if code[0] != task.RUNNING:
            break
    assert code[0] == task.COLLISION
    assert core.clearance()[0] < 0.05


def test_flights_record_the_movers() -> None:
    core = NavCore(generate(WorldConfig(moving=2), np.random.default_rng(1)), 2, seed=0)
    f = fly(core, BaselinePilot())
    assert f.mocap.shape[:3] == (2, f.pos.shape[1], 2)
    assert not np.allclose(f.mocap[0, 0], f.mocap[0, -1])


def test_movers_added_to_a_loaded_world_and_flown_by_eval(tmp_path: Path) -> None:
    from drone_nav.eval import main as eval_main
    from drone_nav.world.generate import add_movers

    layout = tmp_path / "map.txt"
    layout.write_text("4, 6\n6.5, 4.5, 0.4\n")
    static = load_world(layout)
    w = add_movers(WorldConfig(moving=3, moving_speed=1.2), static, np.random.default_rng(1))
    assert w.movers.shape == (3, 6) and np.allclose(np.linalg.norm(w.movers[:, 4:6], axis=1), 1.2)
    np.testing.assert_array_equal(w.cylinders, static.cylinders)
    assert np.all(np.hypot(w.movers[:, 0] - 0.0, w.movers[:, 1] - 0.0) > 2.0)  # clear of the start
    more = add_movers(WorldConfig(moving=2), w, np.random.default_rng(2))
    np.testing.assert_array_equal(more.movers[:3], w.movers)  # appended, not replaced
    doc = eval_main(["--baseline", "pid", "--layout", str(layout), "--episodes", "2", "--moving", "3",
                     "--moving-speed", "1.2", "--max-steps", "50"])
    assert doc["worlds"][0]["episodes"] == 2


def test_range_history_shows_a_mover_coming_and_nothing_when_all_stands_still() -> None:
    """ray_history = 2, stride 5: the observation adds range(now) - range(5 steps ago) and - range(10 ago)."""
    from drone_nav.config import ConfigError

    mover = np.array([[4.0, 0.0, 0.4, 3.0, -1.5, 0.0]])  # comes at the drone along -x
    world = World(name="m", bounds=np.array([-2.0, -2.0, 14.0, 14.0]), start=np.array([0.0, 0.0, 1.0]),
                  goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5, movers=mover)
    cfg = EnvConfig(obs_mode="ranger", n_rays=8, ray_range=6.0, ray_history=2, history_stride=5, start_noise=0.0)
    assert cfg.obs_dim == 4 + 8 * 3
    core = NavCore(world, 1, env_cfg=cfg)
    obs = core.reset()
    assert obs.shape == (1, 28) and np.all(obs[:, 12:] == 0.0)  # a fresh episode: nothing has changed yet
    scans = [obs[0, 4:12].copy()]
    for _ in range(15):
        obs, *_ = core.step(np.zeros((1, 2)))
        scans.append(obs[0, 4:12].copy())
        k = len(scans) - 1
        want5 = scans[k] - scans[max(k - 5, 0)]
        want10 = scans[k] - scans[max(k - 10, 0)]
        np.testing.assert_allclose(obs[0, 12:20], want5, atol=1e-6)
        np.testing.assert_allclose(obs[0, 20:28], want10, atol=1e-6)
    # ray 0 (+x) sees it close in: 1.5 m/s x 0.1 s / 6 m per interval
    assert obs[0, 12] == pytest.approx(-0.025, abs=0.003) and obs[0, 20] == pytest.approx(-0.05, abs=0.005)
    assert np.all(np.abs(obs[0, 13:20]) < 1e-6)  # the other rays see nothing move
    still = NavCore(world.replace(movers=np.zeros((0, 6))), 1, env_cfg=cfg)
    still.reset()
    for _ in range(12):
        o, *_ = still.step(np.zeros((1, 2)))
    assert np.all(np.abs(o[:, 12:]) < 1e-3)  # hovering in a static world (the drone itself drifts < mm)
    with pytest.raises(ConfigError, match="ray_history"):
        EnvConfig(ray_history=2)  # the paper observation has no rays
    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="ray_history"):
            EnvConfig(obs_mode="ranger", ray_history=bad)


def test_tracked_movers_observation_nearest_first_with_empty_and_far_slots() -> None:
    cfg = EnvConfig(obs_mode="ranger", n_rays=4, ray_range=6.0, start_noise=0.0, obs_movers=3)
    assert cfg.obs_dim == 4 + 4 + 15
    # A 0.3 m mover 5 m out on +x flying at the drone, a 0.5 m one 3 m out on +y, one 9 m away (out of range).
    core = NavCore(_world([(5.0, 0.0, 0.3, 3.0, -2.0, 0.0), (0.0, 3.0, 0.5, 3.0, 0.0, 1.0),
                           (9.0, 9.0, 0.5, 3.0, 1.0, 1.0)]), 1, env_cfg=cfg, seed=0)
    fp = core.drone_cfg.airframe.footprint_radius
    obs = core.reset()
    slots = obs[0, 8:].reshape(3, 5)
    np.testing.assert_allclose(slots[0], [0.0, 3.0 / 6, 0.0, 1.0 / 12, (3.0 - 0.5 - fp) / 6], atol=1e-6)
    np.testing.assert_allclose(slots[1], [5.0 / 6, 0.0, -2.0 / 12, 0.0, (5.0 - 0.3 - fp) / 6], atol=1e-6)
    np.testing.assert_array_equal(slots[2], [0.0, 0.0, 0.0, 0.0, 1.0])  # beyond ray_range: an empty slot
    for _ in range(60):  # the +x mover closes at 2 m/s and becomes the nearest
        obs, _, _, code = core.step(np.zeros((1, 2)))
    slots = obs[0, 8:].reshape(3, 5)
    rel = core._movers[0, 0, :2] - core.sim.pos[0, :2]
    np.testing.assert_allclose(slots[0, :2], rel / 6.0, atol=1e-6)
    assert slots[0, 2] == pytest.approx(-2.0 / 12) and slots[0, 4] < slots[1, 4]
    assert core.tracked_movers().shape == (1, 15)


def test_tracked_movers_observation_refusals_and_a_world_without_movers() -> None:
    from drone_nav.config import ConfigError

    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="obs_movers"):
            EnvConfig(obs_mode="ranger", obs_movers=bad)
    with pytest.raises(ConfigError, match=r"obs_movers.*ranger"):
        EnvConfig(obs_movers=2)
    cfg = EnvConfig(obs_mode="ranger", n_rays=4, start_noise=0.0, obs_movers=2)
    obs = NavCore(_world([]), 2, env_cfg=cfg, seed=0).reset()
    np.testing.assert_array_equal(obs[:, 8:], np.tile([0.0, 0.0, 0.0, 0.0, 1.0], (2, 2)))


def test_predicted_scan_sees_each_mover_where_it_will_be() -> None:
    """EnvConfig.ray_predict: a second scan after the ranges, cast with every mover shifted by velocity x
    ray_predict (the static posts where they are)."""
    cfg = EnvConfig(obs_mode="ranger", n_rays=8, ray_range=6.0, ray_inflate=0.3, start_noise=0.0, ray_predict=0.5)
    assert cfg.obs_dim == 4 + 2 * 8 and task.mirror_permutation(cfg).shape == (cfg.obs_dim,)
    # A 0.3 m mover 4 m out on +x flying at the drone at 2 m/s (1 m nearer in 0.5 s), one 3 m out on +y flying
    # along +x at 2 m/s (out of the +y ray in 0.5 s), and a static post 5 m out on -x.
    w = _world([(4.0, 0.0, 0.3, 3.0, -2.0, 0.0), (0.0, 3.0, 0.3, 3.0, 2.0, 0.0)])
    w = dataclasses.replace(w, cylinders=np.array([[-5.0, 0.0, 0.4, 3.0]]))
    core = NavCore(w, 1, env_cfg=cfg, seed=0)
    obs = core.reset()
    now, ahead = obs[0, 4:12] * 6.0, obs[0, 12:20] * 6.0
    x0 = core.sim.pos[0, 0]
    assert now[0] == pytest.approx(4.0 - x0 - 0.6, abs=1e-5) and ahead[0] == pytest.approx(3.0 - x0 - 0.6, abs=1e-5)
    assert now[2] == pytest.approx(3.0 - 0.6, abs=0.02) and ahead[2] == pytest.approx(6.0)  # gone from the ray
    assert now[4] == pytest.approx(ahead[4]) == pytest.approx(x0 + 5.0 - 0.7, abs=1e-5)  # the post stays
    # It is the present scan of the same world with the movers moved ahead by hand.
    core._movers[..., :2] += 0.5 * core._movers[..., 2:4]
    np.testing.assert_allclose(core.ranges()[0], obs[0, 12:20], atol=1e-6)
    # Without movers the two scans agree; the config refuses what it cannot cast.
    still = NavCore(dataclasses.replace(w, movers=np.zeros((0, 6))), 1, env_cfg=cfg, seed=0).reset()
    np.testing.assert_array_equal(still[0, 4:12], still[0, 12:20])
    from drone_nav.config import ConfigError

    for bad in ({"ray_predict": -0.1}, {"ray_predict": 0.5, "ray_inflate": 0.0},
                {"ray_predict": 0.5, "obs_mode": "paper"}):
        with pytest.raises(ConfigError, match="ray_predict"):
            EnvConfig(**{"obs_mode": "ranger", "ray_inflate": 0.3, **bad})


def test_mover_gap_is_the_nearest_movers_surface_from_the_footprint() -> None:
    core = NavCore(_world([(5.0, 0.0, 0.3, 3.0, -2.0, 0.0), (0.0, 3.0, 0.5, 3.0, 0.0, 1.0)]), 2,
                   env_cfg=EnvConfig(start_noise=0.0), seed=0)
    fp = core.drone_cfg.airframe.footprint_radius
    core.reset()
    np.testing.assert_allclose(core.mover_gap(), 3.0 - 0.5 - fp, atol=1e-9)  # the +y one, 2.5 m surface
    for _ in range(60):  # the +x mover closes at 2 m/s: 1.2 s later its surface is 2.5 m out, then nearer
        core.step(np.zeros((2, 2)))
    centres = core._movers[0, :, :2] - core.sim.pos[0, :2]
    want = (np.hypot(centres[:, 0], centres[:, 1]) - np.array([0.3, 0.5])).min() - fp
    assert core.mover_gap()[0] == pytest.approx(want, abs=1e-9)
    assert core.clearance()[0] <= core.mover_gap()[0] + 1e-12  # clearance also counts the movers
    assert np.all(np.isinf(NavCore(_world([]), 2, seed=0).mover_gap()))


def test_dagger_weighs_up_the_labels_taken_near_a_mover(monkeypatch: pytest.MonkeyPatch) -> None:
    """ImitationConfig.mover_weight: the labels fitted carry 1 + w * max(0, 1 - gap / mover_gap), gap the
    drone's distance to the nearest mover when the label was taken; the round logs the share near a mover."""
    import torch

    from drone_nav.config import ConfigError
    from drone_nav.config.expert import ImitationConfig
    from drone_nav.rl import imitation

    w = imitation.gap_weights(torch.tensor([0.0, 0.25, 1.0, 3.0, math.inf]), 4.0, 1.0)
    torch.testing.assert_close(w, torch.tensor([5.0, 4.0, 1.0, 1.0, 1.0]))
    for bad in ({"mover_weight": -1.0}, {"mover_gap": 0.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            ImitationConfig(**bad)

    # Two movers crossing the start's way at 1.5 m/s: the drones meet them within the round.
    world = _world([(3.0, 3.0, 0.4, 3.0, -1.5, 1.5), (5.0, 2.0, 0.4, 3.0, -1.5, 0.0)])
    weights, row = weighted_dagger_round(world, monkeypatch, mover_weight=4.0, mover_gap=1.5)
    assert weights is not None and weights.shape == (400,)
    near = float((weights > 1.0).float().mean())
    assert 0.0 < near < 1.0 and near == pytest.approx(row["near_mover"], abs=1.5 / 400)
    assert float(weights.min()) == 1.0 and float(weights.max()) <= 5.0
