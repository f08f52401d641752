"""The safety shield (drone_nav.shield): it lets a command through unless it flies into a mover or a post, and then
dodges to the side clear of both; flown in real MuJoCo."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import Straight, eval_script

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig
from drone_nav.config.shield import ShieldConfig
from drone_nav.envs.core import NavCore
from drone_nav.eval import cli
from drone_nav.eval import main as eval_main
from drone_nav.flights import fly
from drone_nav.shield import SafetyShield
from drone_nav.world import World

CFG = EnvConfig(obs_mode="ranger", n_rays=36, ray_range=6.0, ray_inflate=0.36, start_noise=0.0)


class Steady:
    """A constant command, m/s (``command`` may be changed between steps)."""

    def __init__(self, command: tuple[float, float]) -> None:
        self.command = np.array(command, dtype=float)

    def reset(self, core: NavCore, ids: np.ndarray) -> None:
        pass

    def __call__(self, core: NavCore, obs: np.ndarray) -> np.ndarray:
        return np.tile(self.command / core.env_cfg.max_command_speed, (core.nsim, 1))


def _world(movers: list[tuple[float, ...]], posts: list[tuple[float, ...]] = ()) -> World:
    """Start (0, 0), goal (10, 0) straight along x."""
    return World(name="line", bounds=np.array([-5.0, -5.0, 15.0, 15.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([10.0, 0.0, 1.0]), goal_radius=0.5, movers=np.array(movers, dtype=float).reshape(-1, 6),
                 cylinders=np.array(posts, dtype=float).reshape(-1, 4))


HEAD_ON = (9.0, 0.0, 0.3, 3.0, -2.0, 0.0)
"""A mover coming down the line at 2 m/s."""


def _flight(world: World, shield: bool, cfg: ShieldConfig | None = None
            ) -> tuple[int, np.ndarray, SafetyShield | Straight]:
    pilot: SafetyShield | Straight = SafetyShield(Straight(4.0), cfg) if shield else Straight(4.0)
    f = fly(NavCore(world, 1, env_cfg=CFG, seed=0), pilot)
    return int(f.outcome[0]), f.pos[0, :f.steps[0] + 1], pilot


def test_a_mover_down_the_line_is_dodged_and_the_goal_reached() -> None:
    outcome, _, _ = _flight(_world([HEAD_ON]), shield=False)
    assert outcome == task.COLLISION  # the blind pilot meets it
    outcome, path, shield = _flight(_world([HEAD_ON]), shield=True)
    assert outcome == task.ARRIVED
    assert np.abs(path[:, 1]).max() > 0.5  # it went round, not through
    assert 0 < shield.shielded < shield.commands  # replaced while the mover was in the way, not all along


def test_the_dodge_keeps_clear_of_a_post_beside_the_line(monkeypatch: pytest.MonkeyPatch) -> None:
    worlds = [_world([HEAD_ON], [(5.0, 1.2 * side, 0.3, 3.0)]) for side in (1.0, -1.0)]
    outcomes = [_flight(w, shield=True)[0] for w in worlds]
    # Never into the post; the blind seeker may be held beside it (it pulls straight at the goal, through the post),
    # but on at least one side it gets round.
    assert task.COLLISION not in outcomes and task.ARRIVED in outcomes
    # Without the check along the rays, the nearest dodge on the post's side flies into it.
    monkeypatch.setattr(SafetyShield, "_post_slack", lambda self, scan, disp, n: np.full(disp.shape[:2], np.inf))
    assert task.COLLISION in [_flight(w, shield=True)[0] for w in worlds]


@pytest.mark.parametrize(("before", "after"), [((0.0, 0.0), (8.0, 0.0)),    # from hover
                                               ((6.0, 0.0), (-6.0, 0.0)),  # reversal
                                               ((6.0, 0.0), (0.0, 6.0))])  # a right-angle turn
def test_the_prediction_follows_the_flown_velocity_step(before: tuple[float, float],
                                                        after: tuple[float, float]) -> None:
    core = NavCore(_world([]), 1, env_cfg=CFG, seed=0)
    shield = SafetyShield(Steady(before))
    obs = core.reset()
    shield.reset(core, np.arange(1))
    for _ in range(100):  # settle at the first command (2 s), the shield watching
        obs, *_ = core.step(shield(core, obs))
    predicted = shield.predict(core, np.array([after]))[0]  # (T, 2) m
    steps = np.round(shield.times * core.drone_cfg.controller.velocity_hz).astype(int)
    flown = []
    for k in range(1, steps[-1] + 1):
        core.step(np.array([after]) / core.env_cfg.max_command_speed)
        if k in steps:
            flown.append(core.sim.pos[0, :2].copy())
    err = np.linalg.norm(predicted - np.array(flown), axis=-1)
    assert err.max() < 0.3, err  # a first-order velocity lag alone (tilt_response = 0) errs by 1.5-2.1 m here


def test_without_movers_in_range_or_posts_ahead_every_command_passes_unchanged() -> None:
    far = (14.0, 14.0, 0.3, 3.0, 0.0, 0.0)  # standing in a corner, beyond 6 m all flight long
    aside = (5.0, 3.0, 0.3, 3.0)  # a post well off the line
    for world in (_world([]), _world([far]), _world([far], [aside])):
        plain = fly(NavCore(world, 2, env_cfg=CFG, seed=3), Straight(4.0))
        shield = SafetyShield(Straight(4.0))
        guarded = fly(NavCore(world, 2, env_cfg=CFG, seed=3), shield)
        np.testing.assert_array_equal(guarded.pos, plain.pos)
        assert shield.shielded == 0 and shield.commands > 0
    movers_only = SafetyShield(Straight(4.0), ShieldConfig(guard_posts=False))
    fly(NavCore(_world([far]), 2, env_cfg=CFG, seed=3), movers_only)
    assert movers_only.commands == 0  # the far mover was never in range


def test_a_post_on_the_line_is_flown_round_with_guard_posts() -> None:
    world = _world([], [(5.0, 0.0, 0.3, 3.0)])
    assert _flight(world, shield=False)[0] == task.COLLISION
    assert _flight(world, shield=True, cfg=ShieldConfig(guard_posts=False))[0] == task.COLLISION  # movers only
    outcome, path, shield = _flight(world, shield=True)
    assert outcome == task.ARRIVED and np.abs(path[:, 1]).max() > 0.6  # round it: 0.3 m post + 0.36 m footprint
    assert shield.for_posts == shield.shielded > 0


def test_a_shorter_sensing_range_sees_the_mover_too_late() -> None:
    outcome, _, _ = _flight(_world([HEAD_ON]), shield=True, cfg=ShieldConfig(sensing_range=0.2))
    assert outcome == task.COLLISION


def test_the_static_scan_sees_the_posts_and_not_the_movers() -> None:
    core = NavCore(_world([(3.0, 0.0, 0.3, 3.0, 0.0, 0.0)], [(5.0, 0.0, 0.3, 3.0)]), 1, env_cfg=CFG, seed=0)
    core.reset()
    scan = core.static_scan()[0]  # ray 0 along +x, ray 18 along -x
    assert scan[0] == pytest.approx(5.0 - 0.3 - CFG.ray_inflate) and np.isinf(scan[18])  # the post behind the mover
    assert core.ranges()[0, 0] * CFG.ray_range == pytest.approx(3.0 - 0.3 - CFG.ray_inflate)  # the rays see the mover


def test_bad_configs_and_mujoco_rays_are_refused() -> None:
    for field, value, why in (("horizon", 0.0, "> 0"), ("step", 2.0, "longer than a horizon"),
                              ("directions", 0, "integer >= 1"), ("speeds", (1.0, -2.0), "> 0"),
                              ("mover_margin", float("nan"), "finite")):
        with pytest.raises(ConfigError, match=f"ShieldConfig.{field}: .*{why}"):
            ShieldConfig(**{field: value})
    with pytest.raises(ConfigError, match="no candidate speeds"):
        ShieldConfig(speeds=(), speed_fractions=())
    core = NavCore(_world([HEAD_ON]), 1, env_cfg=dataclasses.replace(CFG, ray_inflate=0.0), seed=0)
    with pytest.raises(ValueError, match="ray_inflate > 0"):
        fly(core, SafetyShield(Straight(4.0)))


def test_eval_flies_the_policy_shielded_and_reports_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    static = ["--checkpoint", "generalist", "--episodes", "2", "--max-steps", "60"]
    doc = eval_main([*static, "--moving", "3", "--moving-speed", "2", "--shield", "--json", str(tmp_path / "m.json")])
    assert doc["meta"]["shield"] == dataclasses.asdict(ShieldConfig())
    stats = doc["pilots"]["policy"]["shield"]
    assert stats["commands_checked"] > 0 and 0 <= stats["commands_replaced"] <= stats["commands_checked"]
    assert "safety shield" in capsys.readouterr().out
    plain, guarded = eval_main(static), eval_main([*static, "--shield", "--no-shield-posts"])
    assert guarded["overall"] == plain["overall"]  # no movers, posts not guarded: the same flights
    assert guarded["pilots"]["policy"]["shield"]["commands_checked"] == 0
    for argv, flag in ((["--baseline", "pid", "--shield"], "--shield"),
                       ([*static, "--no-shield-posts"], "--no-shield-posts")):
        with pytest.raises(SystemExit):
            cli(argv)
        assert flag in capsys.readouterr().err


def test_the_cost_benchmark_times_both_and_counts_what_the_shield_did(tmp_path: Path) -> None:
    bench = eval_script("bench_shield")
    res = bench.main(["--worlds", "1", "--envs", "2", "--repeats", "1", "--movers", "3", "--max-steps", "60",
                      "--json", str(tmp_path / "b.json")])
    assert res["static"]["commands_checked"] > 0 and res["3 movers"]["commands_checked"] > 0
    for row in (res["static"], res["3 movers"]):
        assert row["ratio"] == pytest.approx(row["shielded_s"] / row["unshielded_s"])  # one repeat: its own ratio
    with pytest.raises(SystemExit):
        bench.main(["--envs", "0"])
