"""Geodesic progress and spread-out starts (issue 13): the exploration aids of the default preset."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from drone_nav import task
from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig
from drone_nav.envs.core import NavCore
from drone_nav.envs.geodesic import FieldStack, GeodesicField
from drone_nav.world.layout import World, WorldError

FOOTPRINT = 0.3555


def _world(cylinders: list[tuple[float, float, float, float]], goal: tuple[float, float] = (10.0, 0.0)) -> World:
    return World(name="geo", bounds=np.array([-2.0, -6.0, 14.0, 6.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([goal[0], goal[1], 1.0]), goal_radius=0.5,
                 cylinders=np.array(cylinders, dtype=float).reshape(-1, 4))


def _wall(gap_y: float) -> list[tuple[float, float, float, float]]:
    """Posts across x = 5 from y = -6 to 6 (touching), leaving one gap around y = ``gap_y``."""
    return [(5.0, y, 0.25, 3.0) for y in np.arange(-5.75, 6.0, 0.5) if abs(y - gap_y) > 0.9]


def test_empty_world_field_is_close_to_the_straight_distance() -> None:
    g = GeodesicField(_world([]), FOOTPRINT)
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [4.0, 3.0], [12.0, -4.0], [-1.0, 5.0]])
    straight = np.hypot(pts[:, 0] - 10.0, pts[:, 1])
    d = g(pts)
    assert d[1] < 0.15  # the goal cell
    # The 8-connected grid overestimates by at most 1 / cos(22.5 deg) - 1 = 8 % (plus a cell).
    np.testing.assert_array_less(straight - 0.15, d)
    np.testing.assert_array_less(d, straight * 1.083 + 0.15)


def test_field_goes_round_a_wall_where_the_straight_distance_does_not() -> None:
    w = _world(_wall(gap_y=4.0))
    g = GeodesicField(w, FOOTPRINT)
    before_wall, toward_gap = np.array([[4.2, 0.0]]), np.array([[3.0, 3.0]])
    # Straight-line distance says: go to the wall (closer); the geodesic one says: go to the gap.
    assert np.hypot(10 - 4.2, 0) < np.hypot(10 - 3.0, 3.0)
    assert g(toward_gap)[0] < g(before_wall)[0] - 1.0
    # Through the gap: 0 -> (5, 4) -> (10, 0) is about 6.4 + 6.4 m.
    assert g(np.array([[0.0, 0.0]]))[0] == pytest.approx(np.hypot(5, 4) * 2, rel=0.1)
    # Finite everywhere, even inside a post (nearest reachable cell + the way out).
    assert np.all(np.isfinite(g.values)) and not g.reachable[g.values.shape[0] // 2, 70]


def test_soft_margin_prefers_the_middle_of_a_gap() -> None:
    w = _world(_wall(gap_y=0.0))
    soft = GeodesicField(w, FOOTPRINT, soft_margin=0.6, soft_weight=3.0)
    plain = GeodesicField(w, FOOTPRINT)
    middle, edge = np.array([[5.0, 0.0]]), np.array([[5.0, 0.45]])
    assert soft(edge)[0] - soft(middle)[0] > plain(edge)[0] - plain(middle)[0] + 0.1


def test_unreachable_goal_is_an_error() -> None:
    ring = [(10.0 + 1.5 * np.cos(a), 1.5 * np.sin(a), 0.3, 3.0) for a in np.linspace(0, 2 * np.pi, 20, endpoint=False)]
    with pytest.raises(WorldError, match="no free cell"):
        GeodesicField(_world(ring), FOOTPRINT)  # the goal walled in: the start cannot reach it


def test_stack_reads_each_environment_its_own_field() -> None:
    a, b = GeodesicField(_world([]), FOOTPRINT), GeodesicField(_world([], goal=(0.0, 4.0)), FOOTPRINT)
    stack = FieldStack([a, b, a])
    xy = np.array([[10.0, 0.0], [10.0, 0.0], [0.0, 4.0]])
    d = stack.lookup(np.arange(3), xy)
    assert d[0] < 0.15 and d[1] > 10.0 and d[2] > 10.0
    # A larger arena in one slot grows the stack; the others read as before.
    big = World(name="big", bounds=np.array([-2.0, -6.0, 30.0, 6.0]), start=np.array([0.0, 0.0, 1.0]),
                goal=np.array([25.0, 0.0, 1.0]), goal_radius=0.5, cylinders=np.zeros((0, 4)))
    stack.set(1, GeodesicField(big, FOOTPRINT))
    d2 = stack.lookup(np.arange(3), np.array([[10.0, 0.0], [25.0, 0.0], [0.0, 4.0]]))
    assert d2[0] < 0.15 and d2[1] < 0.15 and d2[2] == pytest.approx(d[2])


def test_geodesic_progress_term_is_the_fields_decrease() -> None:
    w = _world(_wall(gap_y=4.0))
    cfg = EnvConfig(progress_distance="geodesic", start_noise=0.0)
    core = NavCore(w, 2, env_cfg=cfg, seed=0)
    core.reset()
    g = GeodesicField(w, core.drone_cfg.airframe.footprint_radius, soft_margin=cfg.geodesic_margin,
                      soft_weight=cfg.geodesic_weight)
    for _ in range(30):  # toward the wall / toward the gap
        before = g(core.sim.pos[:, :2])
        _, _, terms, _ = core.step(np.array([[0.25, 0.0], [0.1, 0.25]]))
        after = g(core.sim.pos[:, :2])
        np.testing.assert_allclose(terms["progress"], cfg.reward.progress * (before - after), rtol=1e-6, atol=1e-9)
    straight = np.hypot(10.0 - core.sim.pos[:, 0], core.sim.pos[:, 1])
    assert np.all(core.dist_prev > straight + 1.0)  # the way round the wall is longer than the straight line
    euclid = NavCore(w, 2, env_cfg=dataclasses.replace(cfg, progress_distance="euclidean"), seed=0)
    euclid.reset()
    _, _, t_e, _ = euclid.step(np.array([[0.5, 0.0], [0.0, 0.5]]))
    assert set(t_e) == set(terms) == set(task.REWARD_TERMS)


def test_spread_starts_are_free_nearer_than_the_start_and_off_in_evaluation() -> None:
    w = _world(_wall(gap_y=4.0))
    cfg = EnvConfig(spread_starts=1.0, start_noise=0.0)
    core = NavCore(w, 64, env_cfg=cfg, seed=3)
    core.reset()
    xy = core.sim.pos[:, :2]
    g = GeodesicField(w, core.drone_cfg.airframe.footprint_radius, soft_margin=cfg.geodesic_margin,
                      soft_weight=cfg.geodesic_weight)
    assert np.all(g(xy) <= g(w.start[None, :2])[0] + 0.2)
    clear = np.min(np.hypot(xy[:, None, 0] - w.cylinders[None, :, 0], xy[:, None, 1] - w.cylinders[None, :, 1])
                   - w.cylinders[None, :, 2], axis=1)
    assert np.all(clear >= core.drone_cfg.airframe.footprint_radius + cfg.spread_clearance - 0.1)
    assert np.ptp(xy[:, 0]) > 5.0 and np.ptp(xy[:, 1]) > 4.0  # spread over the map, both sides of the wall
    assert np.all(np.hypot(xy[:, 0] - 10.0, xy[:, 1]) > w.goal_radius)
    assert not core.env_cfg.for_evaluation().spread_starts
    ev = NavCore(w, 8, env_cfg=cfg.for_evaluation(), seed=3)
    ev.reset()
    np.testing.assert_allclose(ev.sim.pos[:, :2], 0.0, atol=1e-9)
    half = NavCore(w, 200, env_cfg=dataclasses.replace(cfg, spread_starts=0.5), seed=3)
    half.reset()
    at_start = np.all(np.abs(half.sim.pos[:, :2]) < 1e-9, axis=1).mean()
    assert 0.35 < at_start < 0.65


def test_bad_values_are_refused() -> None:
    with pytest.raises(ConfigError, match="progress_distance"):
        EnvConfig(progress_distance="manhattan")
    with pytest.raises(ConfigError, match="spread_starts"):
        EnvConfig(spread_starts=1.5)
    with pytest.raises(ConfigError, match="geodesic_margin"):
        EnvConfig(geodesic_margin=-1.0)
    with pytest.raises(ConfigError, match="obs_guide"):
        EnvConfig(obs_guide="yes")  # type: ignore[arg-type]


def test_training_with_spread_starts_records_its_drone_and_evaluates_from_the_start(tmp_path: Path) -> None:
    """A run's config carries its controller envelope and its spread-out starts; ``drone_nav.eval`` flies the
    checkpoint on that drone, from the world's start; a checkpoint without a controller table flies the legacy
    envelope."""
    import json

    from conftest import tiny_preset

    from drone_nav.config import ControllerConfig
    from drone_nav.eval import main as eval_main
    from drone_nav.rl.checkpoint import load_checkpoint, save_checkpoint
    from drone_nav.train import main as train_main

    preset = tmp_path / "spread.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=160, eval_episodes=2).replace(
        "[env]\n", '[env]\nobs_mode = "ranger"\nn_rays = 8\nray_inflate = 0.3555\nprogress_distance = "geodesic"\n'
        "spread_starts = 1.0\nspread_width = 1.0\n") + "[controller]\nkp_att_rp = 6.5\n")
    run = tmp_path / "run"
    train_main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress"])
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["controller"]["kp_att_rp"] == 6.5 and cfg["env"]["spread_starts"] == 1.0
    ckpt = run / "checkpoints" / "latest.pt"
    doc = eval_main(["--checkpoint", str(ckpt), "--episodes", "2", "--start-noise", "0"])
    assert doc["meta"]["env"]["spread_starts"] == 0.0
    # A world with no way to the goal still flies (the geodesic field is a training signal only).
    wall = tmp_path / "wall.txt"
    wall.write_text("# @bounds -2, -2, 14, 14\n" + "\n".join(f"{x / 2:.1f}, 5" for x in range(-4, 29)) + "\n")
    blocked = eval_main(["--checkpoint", str(ckpt), "--layout", str(wall), "--episodes", "2", "--max-steps", "5"])
    assert blocked["worlds"][0]["solvable"] is False
    assert doc["meta"]["controller"]["kp_att_rp"] == 6.5
    # A checkpoint from before the agile envelope: no controller table -> the legacy limits.
    state = load_checkpoint(ckpt)
    del state["config"]["controller"]
    old = tmp_path / "old.pt"
    save_checkpoint(old, state)
    doc = eval_main(["--checkpoint", str(old), "--episodes", "2"])
    assert doc["meta"]["controller"] == ControllerConfig.from_dict(None).to_dict()


# ------------------------------------------------------------------------------------- the guide observation
def _fly(core: NavCore, command: object, steps: int = 600) -> int:
    """Fly one drone with ``command(core, obs)`` (action units) until its episode ends; the outcome code."""
    obs = core.reset()
    for _ in range(steps):
        obs, _, _, code = core.step(command(core, obs))
        if code[0] != task.RUNNING:
            return int(code[0])
    return task.TIMEOUT


def test_guide_leads_round_a_wall_where_flying_at_the_goal_collides() -> None:
    """``obs_guide``: the direction the map's way to the goal takes. Before a wall with a gap 4 m to one side it
    points towards the gap, not at the goal; following it alone at 3 m/s arrives, flying straight at the goal
    hits the wall."""
    cfg = EnvConfig(obs_guide=True, max_episode_steps=600, geodesic_margin=0.6, geodesic_weight=3.0)
    world = _world(_wall(gap_y=4.0))
    core = NavCore(world, 1, env_cfg=cfg, seed=0)
    guide = core.reset()[0, -2:]
    assert np.linalg.norm(guide) == pytest.approx(1.0, abs=1e-5)
    assert guide[1] > 0.3 and guide[0] > 0.3  # up towards the gap at (5, 4), still forwards
    speed = 3.0 / cfg.max_command_speed
    assert _fly(core, lambda c, o: speed * o[:, -2:]) == task.ARRIVED
    straight = lambda c, o: speed * o[:, :2] / np.linalg.norm(o[:, :2], axis=1, keepdims=True)  # noqa: E731
    assert _fly(core, straight) == task.COLLISION


def test_guide_is_appended_last_and_follows_each_environments_world() -> None:
    """The guide adds two entries after everything else (rays, range history); the rest is unchanged; every
    environment reads its own world's field (two worlds with their gaps on opposite sides)."""
    from drone_nav.envs.sources import WorldList

    worlds = (_world(_wall(gap_y=4.0)), _world(_wall(gap_y=-4.0)))
    base = EnvConfig(obs_mode="ranger", n_rays=8, ray_history=1)
    with_guide = dataclasses.replace(base, obs_guide=True)
    assert with_guide.obs_dim == base.obs_dim + 2
    a = NavCore(WorldList(worlds), 16, env_cfg=base, seed=3).reset()
    core = NavCore(WorldList(worlds), 16, env_cfg=with_guide, seed=3)
    b = core.reset()
    np.testing.assert_array_equal(a, b[:, :-2])
    up = np.array([w is worlds[0] for w in core.worlds])
    assert 0 < up.sum() < 16  # both worlds drawn
    assert np.all(b[up, -1] > 0.3) and np.all(b[~up, -1] < -0.3)


def _slot_world(free: float = 1.2) -> World:
    """A wall of posts across x = 5 with one slot of ``free`` m between two posts' surfaces, round y = 0."""
    half = 0.25 + free / 2.0
    ys = [y for y in np.arange(-5.75, 6.0, 0.5) if abs(y) > half + 0.2] + [-half, half]
    return _world([(5.0, y, 0.25, 3.0) for y in ys])


def _slot_starts(cfg: EnvConfig, w: World, resets: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Spread-out starts of ``resets`` resets of 256 drones: positions (M, 2) m and their clearance (M,) m."""
    core = NavCore(w, 256, env_cfg=dataclasses.replace(cfg, spread_starts=1.0), seed=5)
    xy, clear = [], []
    for _ in range(resets):
        core.reset()
        xy.append(core.sim.pos[:, :2].copy())
        clear.append(core.clearance())
    return np.concatenate(xy), np.concatenate(clear)


def _in_slot(xy: np.ndarray) -> np.ndarray:
    """Inside the slot of :func:`_slot_world`: within the wall's thickness and the 0.49 m the footprint can use."""
    return (np.abs(xy[:, 0] - 5.0) < 0.25) & (np.abs(xy[:, 1]) < 0.245)


def test_default_spread_starts_reach_inside_a_narrow_gap() -> None:
    """A gaps world's slot (1.2 m between the posts, 0.49 m once the footprint is taken off) has at most 0.245 m of
    clearance beyond the footprint: the default preset's spread-out starts (spread_clearance 0.1) must still land
    in it, so the policy is trained at rest by the slot (train/README.md), at their clearance all the same."""
    from drone_nav.config.preset import load_preset
    from drone_nav.train import PRESET_DIR

    cfg = load_preset(PRESET_DIR / "fast.toml").env
    w = _slot_world()
    xy, clear = _slot_starts(cfg, w)
    assert np.all(clear >= cfg.spread_clearance - 0.1)
    assert _in_slot(xy).sum() >= 5
    wide, _ = _slot_starts(dataclasses.replace(cfg, spread_clearance=0.3), w)  # the EnvConfig default: none there
    assert not np.any(_in_slot(wide))


def _two_gap_world() -> World:
    """A wall across x = 5 with a 0.9 m slot on the straight line (y = 0) and a 2 m gap at y = 3: the plain shortest
    way takes the slot, the soft-margin way (0.6 m, weight 3) keeps clear of its posts and goes round by the gap."""
    ys = np.concatenate([np.arange(0.7, 6.0, 0.5), -np.arange(0.7, 6.0, 0.5)])
    return _world([(5.0, y, 0.25, 3.0) for y in ys if abs(y - 3.0) > 1.5])


def test_spread_plain_way_also_starts_by_the_plain_shortest_way() -> None:
    """``spread_plain_way``: where the soft-margin way and the plain shortest way part, spread-out starts lie by
    both (the soft way's cells are all kept); without it, none by the slot the plain way takes."""
    w = _two_gap_world()
    soft = GeodesicField(w, FOOTPRINT, soft_margin=0.6, soft_weight=3.0).descent(w.start[:2])
    plain = GeodesicField(w, FOOTPRINT).descent(w.start[:2])
    assert soft[:, 0].max() - plain[:, 0].max() > 15  # the two ways part by > 1.5 m at the wall (rows of 0.1 m)

    def cells(**kw: object) -> np.ndarray:
        cfg = EnvConfig(spread_starts=1.0, spread_width=1.0, spread_clearance=0.1, start_noise=0.0, **kw)
        return NavCore(w, 4, env_cfg=cfg, seed=1)._geodesic(w)[1]

    def by_slot(c: np.ndarray) -> int:
        return int(((np.abs(c[:, 0] - 5.0) < 1.0) & (np.abs(c[:, 1]) < 0.3)).sum())

    one, both = cells(), cells(spread_plain_way=True)
    assert by_slot(one) == 0 and by_slot(both) >= 20
    assert {tuple(c) for c in np.round(one, 6)} <= {tuple(c) for c in np.round(both, 6)}
    assert len(cells(spread_plain_way=True, geodesic_margin=0.0)) == len(cells(geodesic_margin=0.0))  # one way
    assert not EnvConfig(spread_starts=1.0, spread_width=1.0, spread_plain_way=True).for_evaluation().spread_plain_way
    with pytest.raises(ConfigError, match="spread_plain_way"):
        EnvConfig(spread_starts=1.0, spread_plain_way=True)  # spread_width inf: no way to be near
    with pytest.raises(ConfigError, match="spread_plain_way"):
        EnvConfig(spread_width=1.0, spread_plain_way=True)  # no spread-out starts
