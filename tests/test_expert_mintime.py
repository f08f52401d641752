"""The expert's mintime law: plan each world's minimum-time flight once (drone_nav.mintime) and track it;
real MuJoCo flights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drone_nav import task
from drone_nav.config import ConfigError, ControllerConfig
from drone_nav.config.expert import ExpertConfig
from drone_nav.envs.core import NavCore
from drone_nav.expert import MINTIME_DT, ExpertPilot
from drone_nav.flights import fly
from drone_nav.mintime import airframe_jerk, min_time_trajectory
from drone_nav.world import load_world

HELDOUT = Path(__file__).parents[1] / "eval" / "suites" / "heldout"
FAST = {"mintime_intervals": 40}  # a coarser plan solves several times faster; the law is the same


@pytest.fixture(scope="module")
def world():  # type: ignore[no-untyped-def]
    return load_world(HELDOUT / "two_clusters-15-900001.json")


def test_sample_is_the_exact_piecewise_quadratic_flight(world) -> None:  # type: ignore[no-untyped-def]
    """Samples at the nodes are the nodes; between them, the velocity is the integral of the interval's
    acceleration and the position the integral of the velocity."""
    found = min_time_trajectory(world, 8.0, 10.0, 0.5, n=40)
    assert found is not None and found.converged
    h = found.time_s / 40
    dt = h / 4  # four samples per interval
    pos, vel, acc = found.sample(dt)
    assert len(pos) == len(vel) in (40 * 4 + 1, 40 * 4 + 2)  # the last sample is at time_s itself
    np.testing.assert_allclose(pos[:-1:4][:40], found.pos[:40], atol=1e-9)
    np.testing.assert_allclose(vel[:-1:4][:40], found.vel[:40], atol=1e-9)
    np.testing.assert_allclose(pos[-1], found.pos[-1], atol=1e-9)
    np.testing.assert_allclose(vel[-1], found.vel[-1], atol=1e-9)
    np.testing.assert_array_equal(acc[:-1:4][:40], found.acc)
    mid = pos[1:-1:4][:40]  # a quarter into each interval
    want = found.pos[:40] + found.vel[:40] * dt + 0.5 * found.acc * dt**2
    np.testing.assert_allclose(mid, want, atol=1e-9)
    with pytest.raises(ValueError, match="dt"):
        found.sample(0.0)


def test_mintime_expert_flies_its_plan_collision_free_and_faster_than_the_track_law(world) -> None:  # type: ignore[no-untyped-def]
    """Ten perturbed starts: all arrive, off every obstacle, following the plan (the drone stays within
    ``mintime_stray`` of it, so the track law never takes over), in less time than the track law; the plan obeys
    the configured fractions of the drone's acceleration and jerk limits and keeps the margin."""
    cfg = ExpertConfig(law="mintime", **FAST)
    expert = ExpertPilot(cfg)
    mintime = fly(NavCore(world, 10, seed=1), expert)
    track = fly(NavCore(world, 10, seed=1), ExpertPilot(ExpertConfig(law="track")))
    assert np.all(mintime.outcome == task.ARRIVED), mintime.outcome.tolist()
    assert np.all(track.outcome == task.ARRIVED)
    assert mintime.steps.mean() <= 0.85 * track.steps.mean()  # measured: 109 against 147 steps
    flights = expert._flight
    assert flights is not None
    pts, vel = flights.pts[0, :flights.count[0]], flights.vel[0, :flights.count[0]]
    clear = world.clearance(pts, walls=True) - cfg.drone_radius
    assert clear.min() >= cfg.mintime_margin - 0.02
    ctrl = ControllerConfig()
    acc = np.linalg.norm(np.diff(vel, axis=0), axis=1) / MINTIME_DT
    assert acc.max() <= cfg.mintime_acc * ctrl.max_acc_xy * 1.02
    jerk_cap = cfg.mintime_jerk * airframe_jerk(ctrl.max_acc_xy, ctrl.max_rate_rp)
    h = flights.duration[0] / cfg.mintime_intervals  # one interval of the plan's piecewise-constant acceleration
    t = np.arange(len(acc)) * MINTIME_DT
    assert np.all(acc <= jerk_cap * (t + h) * 1.02)  # from hover it ramps up at most at the jerk limit
    assert acc[t < 0.1].max() < 0.5 * acc.max()
    for i in range(10):
        flown = mintime.pos[i, :mintime.steps[i] + 1, :2]
        assert world.clearance(flown, walls=True).min() > 0.3555  # the footprint never touches a post
        off = np.linalg.norm(flown[:, None] - pts[None], axis=-1).min(axis=1)
        assert off.max() < 0.6 * cfg.mintime_stray  # on its plan all the way (the track law never took over)


def test_on_its_plan_the_command_feeds_the_plan_forward_and_a_stray_drone_flies_the_track_law(world) -> None:  # type: ignore[no-untyped-def]
    """A drone exactly where its plan has it, at the plan's velocity, is asked for the plan's acceleration
    ``mintime_delay`` ahead through the velocity loop (v + a / kp_vel_xy); an error behind or beside the plan adds
    a pull towards it; a drone beyond ``mintime_stray`` gets the track law's command from a path planned from
    where it is, and keeps it for the episode, while the others keep their plan; a new episode flies the plan."""
    core = NavCore(world, 2, seed=0)
    core.reset()
    cfg = ExpertConfig(law="mintime", **FAST)
    expert = ExpertPilot(cfg)
    expert.reset(core, np.arange(2))
    flights = expert._flight
    assert flights is not None and flights.live.all()
    kp_vel = ControllerConfig().kp_vel_xy
    k = 60  # 0.6 s in, on the plan's first turn
    flights.clock[:] = k * MINTIME_DT
    pos, vel = flights.pts[:, k].copy(), flights.vel[:, k].copy()
    on = expert.mintime_velocity(pos, vel)
    ahead = flights.acc[:, k + round(cfg.mintime_delay / MINTIME_DT)]
    np.testing.assert_allclose(on, vel + ahead / kp_vel, atol=1e-9)
    np.testing.assert_allclose(flights.clock, (k + 2) * MINTIME_DT)  # one 20 ms control period on
    flights.clock[:] = k * MINTIME_DT
    side = np.array([0.0, 0.2])
    pulled = expert.mintime_velocity(pos + side, vel)
    np.testing.assert_allclose(pulled - on, np.tile(-cfg.mintime_kp * side / kp_vel, (2, 1)), atol=1e-9)
    flights.clock[:] = k * MINTIME_DT
    pos[1] += np.array([0.0, 1.0])
    cmd = expert.mintime_velocity(pos, vel)
    assert flights.live.tolist() == [True, False]
    np.testing.assert_allclose(cmd[0], on[0], atol=1e-9)
    track = ExpertPilot(ExpertConfig(law="track"))
    track.reset(core, np.arange(2))
    np.testing.assert_allclose(cmd[1], track.track_velocity(pos[1:], vel[1:], ids=np.array([1]))[0])
    pos[1] -= np.array([0.0, 1.0])  # back on the plan: the track law keeps flying it this episode
    flights.clock[:] = k * MINTIME_DT
    expert.mintime_velocity(pos, vel)
    assert flights.live.tolist() == [True, False]
    expert.reset(core, np.array([1]))  # a new episode flies the plan again, from its start
    assert flights.live.tolist() == [True, True] and flights.clock[1] == 0.0
    # The plan ends inside the inner half of the goal disc; past its end the command is straight at the goal.
    last = flights.count - 1
    goal = world.goal[:2]
    assert np.all(np.linalg.norm(flights.pts[[0, 1], last] - goal, axis=1) <= 0.5 * world.goal_radius * 1.01)
    flights.clock[:] = flights.duration + 0.1
    here = goal + np.array([[0.6, 0.0], [0.0, -0.7]])
    cmd = expert.mintime_velocity(here, vel)
    final = np.linalg.norm(flights.vel[[0, 1], last], axis=1)
    np.testing.assert_allclose(cmd, (goal - here) / np.linalg.norm(goal - here, axis=1)[:, None] * final[:, None])
    assert flights.live.all()  # not a stray: the plan is over


def test_under_command_delay_the_plan_starts_when_the_first_command_lands(world) -> None:  # type: ignore[no-untyped-def]
    """With 60 ms of action latency the expert that knows the delay (``lead_latency``) still flies every episode
    on its plan; one blind to it falls behind the plan while it accelerates at its limit (it cannot catch up
    a late start), strays, and collides or leaves in some episodes (measured: 10 of 10 against 6 of 10)."""
    from drone_nav.config.env import EnvConfig, RandomizationConfig

    env_cfg = EnvConfig(randomization=RandomizationConfig(action_latency=(0.06, 0.06)))
    knows = fly(NavCore(world, 10, env_cfg=env_cfg, seed=0), ExpertPilot(ExpertConfig(law="mintime", **FAST)))
    blind = fly(NavCore(world, 10, env_cfg=env_cfg, seed=0),
                ExpertPilot(ExpertConfig(law="mintime", lead_latency=False, **FAST)))
    assert np.all(knows.outcome == task.ARRIVED), knows.outcome.tolist()
    for i in range(10):
        assert world.clearance(knows.pos[i, :knows.steps[i] + 1, :2], walls=True).min() > 0.3555
    assert np.sum(blind.outcome == task.ARRIVED) < 10


def test_a_task_that_must_arrive_slowly_is_handed_to_the_track_law(world) -> None:  # type: ignore[no-untyped-def]
    """With ``arrive_speed`` the plan (which ends at full speed) is capped near the goal; the drone falls behind
    it and the track law brings it in slowly (measured: 10 of 10, 178 steps against the track law's 196)."""
    from drone_nav.config.env import EnvConfig

    expert = ExpertPilot(ExpertConfig(law="mintime", **FAST))
    flights = fly(NavCore(world, 10, env_cfg=EnvConfig(arrive_speed=1.0), seed=1), expert)
    assert np.all(flights.outcome == task.ARRIVED), flights.outcome.tolist()
    assert expert._flight is not None and not expert._flight.live.any()


def test_worlds_with_movers_fly_the_other_laws(world) -> None:  # type: ignore[no-untyped-def]
    """A world with a moving cylinder has no minimum-time plan: where the expert ignores movers it flies the track
    law, where it sees them the trace law (the only law that dodges them), exactly as those laws would."""
    moving = world.replace(movers=np.array([[7.0, 7.0, 0.4, 3.0, -1.0, -1.0]]))
    core = NavCore(moving, 3, seed=2)
    obs = core.reset()
    for blind, other in ((True, "track"), (False, "trace")):
        window = {"mover_window": 0.0} if blind else {}
        mintime = ExpertPilot(ExpertConfig(law="mintime", **window, **FAST))
        mintime.reset(core, np.arange(3))
        assert mintime._flight is not None and not mintime._flight.live.any()
        ref = ExpertPilot(ExpertConfig(law=other, **window))  # type: ignore[arg-type]
        ref.reset(core, np.arange(3))
        np.testing.assert_allclose(mintime(core, obs), ref(core, obs), atol=1e-12)


@pytest.mark.parametrize(("field", "value"), [("mintime_acc", 1.5), ("mintime_acc", 0.0), ("mintime_jerk", 0.0),
                                              ("mintime_margin", -0.1), ("mintime_intervals", 3),
                                              ("mintime_stray", 0.0), ("law", "mintimes")])
def test_mintime_config_refuses_bad_values(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        ExpertConfig(**{field: value})
