"""``EnvConfig.spread_reference``: spread-out starts taken, with their velocity, from the expert's minimum-time plan
of the world (drone_nav.expert.mintime_plan); real MuJoCo."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from conftest import tiny_preset

from drone_nav import task
from drone_nav.config import ConfigError, DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import GeneratedWorlds, NavCore
from drone_nav.sim import BatchSimulation, SetpointError
from drone_nav.train import main
from drone_nav.world import save_world
from drone_nav.world.build import build_model
from drone_nav.world.layout import World

FOOTPRINT = 0.3555


@pytest.fixture(scope="module")
def world() -> World:
    """Two posts across the straight line: the fast flight bends round them at speed."""
    return World(name="ref", bounds=np.array([-2.0, -5.0, 14.0, 5.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([10.0, 0.0, 1.0]), goal_radius=0.5,
                 cylinders=np.array([[4.0, 0.3, 0.3, 3.0], [6.5, -0.4, 0.3, 3.0]]))


def _cfg(**kw: object) -> EnvConfig:
    base = {"spread_starts": 1.0, "spread_width": 1.0, "spread_reference": 1.0, "start_noise": 0.0,
            "spread_reference_after_solve": False}
    return EnvConfig(**{**base, **kw})  # type: ignore[arg-type]


def test_reset_can_start_a_drone_moving(world: World) -> None:
    """BatchSimulation.reset sets the given world-frame velocity (level, the controller fresh), and the drone
    commanded that velocity keeps it; without one it starts at rest; a NaN velocity is refused."""
    sim = BatchSimulation(build_model(world, DroneConfig()).model, 2)
    v = np.array([[6.0, 2.0, 0.0], [-3.0, 0.0, 0.0]])
    sim.reset(pos=np.array([[0.0, 0.0, 1.0], [5.0, 3.0, 1.0]]), vel=v)
    np.testing.assert_allclose(sim.vel, v)
    np.testing.assert_allclose(sim.quat, [[1, 0, 0, 0]] * 2)
    sim.set_setpoints(v[:, :2])
    sim.step_control(10)  # 0.2 s
    np.testing.assert_allclose(sim.vel[:, :2], v[:, :2], atol=0.5)  # measured: within 0.2 m/s
    sim.reset(pos=np.array([[0.0, 0.0, 1.0]] * 2))
    np.testing.assert_array_equal(sim.vel, 0.0)
    with pytest.raises(SetpointError, match="velocities"):
        sim.reset(pos=np.array([[0.0, 0.0, 1.0]] * 2), vel=np.array([[np.nan, 0, 0], [0, 0, 0]]))


def test_reference_starts_are_states_of_the_fast_flight(world: World) -> None:
    """Each start is a sample of the plan (position) with the same sample's velocity scaled by a factor in
    [spread_reference_slowest, 1]; they cover the flight, away from the goal disc, and with start noise every start
    stays clear of the posts; evaluation and spread_reference = 0 start at rest."""
    core = NavCore(world, 64, env_cfg=_cfg(spread_reference_slowest=0.7), seed=3)
    assert core._reference is not None and core._reference[0] is world
    pos, vel = core._reference[1], core._reference[2]  # the expert's plan (one solve, cached for the module)
    assert np.linalg.norm(pos[0] - world.start[:2]) < 1e-6 and np.linalg.norm(vel[0]) < 1e-6  # from rest ...
    assert np.linalg.norm(pos[-1] - world.goal[:2]) < world.goal_radius + 0.6  # ... to the goal
    assert world.clearance(pos).min() - FOOTPRINT > 0.1 - 0.02  # it keeps the expert's margin (0.1 m at 0.36)
    assert np.linalg.norm(vel, axis=1).max() <= EnvConfig().speed_limit * 1.01
    core.reset()
    starts, v = core.sim.pos[:, :2].copy(), core.sim.vel[:, :2].copy()
    np.testing.assert_array_equal(core.sim.vel[:, 2], 0.0)
    k = np.argmin(np.linalg.norm(starts[:, None] - pos[None], axis=2), axis=1)  # the sample each start is
    np.testing.assert_allclose(starts, pos[k], atol=1e-9)
    speed, planned = np.linalg.norm(v, axis=1), np.linalg.norm(vel[k], axis=1)
    moving = planned > 0.5
    ratio = speed[moving] / planned[moving]
    assert ratio.min() >= 0.7 - 1e-9 and ratio.max() <= 1.0 + 1e-9 and np.ptp(ratio) > 0.1
    cos = np.sum(v[moving] * vel[k][moving], axis=1) / (speed[moving] * planned[moving])
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)  # along the plan's velocity
    assert speed.max() > 5.0  # the plan is fast (it reaches ~10 m/s here)
    assert np.linalg.norm(starts - world.goal[:2], axis=1).min() > world.goal_radius + 0.5
    assert np.ptp(starts[:, 0]) > 6.0  # spread along the flight, not bunched
    np.testing.assert_allclose(core.u_prev, speed)  # the energy term's U_{t-1}: as if commanded

    noisy = NavCore(world, 64, env_cfg=_cfg(start_noise=0.1), seed=3)
    noisy.reset()
    assert noisy.clearance().min() >= 0.05 - 1e-9
    assert np.abs(noisy.sim.pos[:, :2] - pos[np.argmin(np.linalg.norm(
        noisy.sim.pos[:, None, :2] - pos[None], axis=2), axis=1)]).max() > 0.02  # the noise is kept elsewhere

    for cfg in (_cfg().for_evaluation(), _cfg(spread_reference=0.0)):
        rest = NavCore(world, 16, env_cfg=cfg, seed=3)
        rest.reset()
        np.testing.assert_array_equal(rest.sim.vel, 0.0)


def test_a_share_of_the_spread_starts_and_the_flight_goes_on(world: World) -> None:
    """spread_reference 0.5: about half the spread-out starts move (the others lie along the way, at rest); a moving
    start flown on along its velocity arrives or stays in flight (no step back to rest)."""
    core = NavCore(world, 200, env_cfg=_cfg(spread_reference=0.5), seed=5)
    core.reset()
    moving = np.linalg.norm(core.sim.vel[:, :2], axis=1) > 0.05
    assert 0.3 < moving.mean() < 0.7
    v0 = core.sim.vel[:, :2].copy()
    _, reward, _, code = core.step(v0 / core.env_cfg.max_command_speed)
    assert np.all(code[moving] != task.COLLISION)
    assert np.all(np.linalg.norm(core.sim.vel[moving, :2] - v0[moving], axis=1) < 1.0)  # still at speed
    assert reward[moving].mean() > 0.05  # progress: a moving start gains ground at once


def test_bad_settings_are_refused(world: World) -> None:
    """Without spread-out starts, out of range, or over sampled worlds: refused, naming the field; a world with no
    plan (a moving cylinder) warns and starts along the way, at rest."""
    with pytest.raises(ConfigError, match="spread_reference"):
        EnvConfig(spread_reference=0.5)
    for bad in ({"spread_reference": 1.5}, {"spread_reference": -0.1}, {"spread_reference_slowest": 2.0},
                {"spread_reference": float("nan")}):
        with pytest.raises(ConfigError, match="spread_reference"):
            _cfg(**bad)
    with pytest.raises(ValueError, match="spread_reference needs one static world"):
        NavCore(GeneratedWorlds(WorldConfig(count=5)), 2, env_cfg=_cfg())
    moving = world.replace(movers=np.array([[8.0, 3.0, 0.3, 3.0, 0.0, -1.0]]))
    with pytest.warns(UserWarning, match="no minimum-time plan"):
        core = NavCore(moving, 8, env_cfg=_cfg(), seed=0)
    core.reset()
    np.testing.assert_array_equal(core.sim.vel, 0.0)


def test_after_solve_they_wait_to_be_switched_on(world: World) -> None:
    """spread_reference_after_solve (the default): the starts are the way's, at rest, until set_reference(True),
    then moving ones appear; set_reference(False) stops them; without spread_reference it is refused."""
    core = NavCore(world, 64, env_cfg=_cfg(spread_reference_after_solve=True), seed=3)
    core.reset()
    np.testing.assert_array_equal(core.sim.vel, 0.0)
    assert core.set_reference(True)
    core.reset()
    assert (np.linalg.norm(core.sim.vel[:, :2], axis=1) > 1.0).mean() > 0.5
    assert not core.set_reference(False)
    core.reset()
    np.testing.assert_array_equal(core.sim.vel, 0.0)
    with pytest.raises(ValueError, match="spread_reference"):
        NavCore(world, 2, env_cfg=_cfg(spread_reference=0.0)).set_reference(True)
    with pytest.raises(ConfigError, match="spread_reference_after_solve"):
        _cfg(spread_reference_after_solve=1)


def test_a_training_run_switches_them_on_at_its_first_solve(tmp_path: Path, world: World) -> None:
    """The loop switches the fast flight's starts on for the batch two iterations after the evaluation that first
    reaches solve_success (here 0, so the first one), whether that evaluation flew in turn or beside the next
    collection, and on resuming; metrics.csv's reference_starts column marks it. The three runs log the same rows."""
    save_world(world, tmp_path / "w.json")
    preset = tmp_path / "ref.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=480, eval_episodes=2).replace(
        "[env]\n", '[env]\nprogress_distance = "geodesic"\nspread_starts = 0.5\nspread_width = 1.0\n'
        "spread_reference = 0.5\n").replace("[ppo]\n", "[ppo]\nsolve_success = 0.0\n"))
    common = ["--preset-file", str(preset), "--world-file", str(tmp_path / "w.json"), "--no-progress"]
    for m in ("off", "on"):
        main([*common, "--run-dir", str(tmp_path / m), "--background-eval", m])
    main([*common, "--run-dir", str(tmp_path / "split"), "--background-eval", "off", "--stop-after", "2"])
    main(["--resume", str(tmp_path / "split"), "--no-progress", "--background-eval", "off"])

    def rows(m: str) -> list[dict[str, str]]:
        with open(tmp_path / m / "metrics.csv", newline="") as f:
            return [{k: v for k, v in r.items() if k not in {"time_s", "fps", "collect_s", "update_s", "eval_s"}}
                    for r in csv.DictReader(f)]

    assert [r["reference_starts"] for r in rows("off")] == ["", "", "1.0"]
    assert rows("on") == rows("off") == rows("split")


def test_a_run_over_sampled_worlds_is_refused_before_its_directory_appears(tmp_path: Path) -> None:
    preset = tmp_path / "ref.toml"
    preset.write_text(tiny_preset().replace("[env]\n", '[env]\nspread_starts = 0.5\nspread_reference = 0.5\n')
                      + '[world]\nstyles = ["random"]\ncount_min = 8\ncount_max = 12\n')
    with pytest.raises(ConfigError, match="spread_reference"):
        main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "r"), "--no-progress"])
    assert not (tmp_path / "r").exists()
