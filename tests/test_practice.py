"""``PPOConfig.practice_shrink``: a run practises on its map with thinner posts, then trains on the map itself; real
MuJoCo, tiny runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import tiny_preset

from drone_nav.config import ConfigError
from drone_nav.config.ppo import PPOConfig
from drone_nav.rl import loop
from drone_nav.rl.checkpoint import load_checkpoint
from drone_nav.train import main
from drone_nav.world import WorldError, save_world
from drone_nav.world.layout import World

UNTIMED = {"time_s", "fps", "collect_s", "update_s", "eval_s"}


@pytest.fixture(scope="module")
def world() -> World:
    """A gate between two 0.25 m posts 2 m apart, and a thin post (0.1 m) beside it."""
    return World(name="gate", bounds=np.array([-2.0, -4.0, 10.0, 4.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([6.0, 0.0, 1.0]), goal_radius=0.5,
                 cylinders=np.array([[3.0, 1.0, 0.25, 3.0], [3.0, -1.0, 0.25, 3.0], [4.5, 2.5, 0.1, 3.0]]))


def test_shrunk_thins_the_posts_and_keeps_everything_else(world: World) -> None:
    thin = world.shrunk(0.15)
    np.testing.assert_allclose(thin.cylinders[:, 2], [0.125, 0.125, 0.05])  # each keeps half its radius
    np.testing.assert_array_equal(thin.cylinders[:, [0, 1, 3]], world.cylinders[:, [0, 1, 3]])
    assert (thin.start == world.start).all() and (thin.goal == world.goal).all() and thin.bounds.tolist() == \
        world.bounds.tolist() and thin.goal_radius == world.goal_radius
    assert thin.name == "gate (shrunk by 0.15 m)"
    np.testing.assert_allclose(world.shrunk(0.075).cylinders[:, 2], [0.175, 0.175, 0.05])
    np.testing.assert_array_equal(world.shrunk(0.0).cylinders, world.cylinders)
    for bad in (-0.1, float("nan"), float("inf"), True, "0.1"):
        with pytest.raises(WorldError, match="shrink"):
            world.shrunk(bad)  # type: ignore[arg-type]


def test_bad_settings_are_refused() -> None:
    for kw, field in (({"practice_shrink": -0.1}, "practice_shrink"), ({"practice_shrink": float("nan")},
                      "practice_shrink"), ({"practice_frames": -1}, "practice_frames"),
                      ({"practice_shrink": 0.1, "eval_every": 0}, "practice_shrink")):
        with pytest.raises(ConfigError, match=field):
            PPOConfig(**kw)  # type: ignore[arg-type]


def _preset(tmp_path: Path, **ppo: object) -> Path:
    preset = tmp_path / "practice.toml"
    lines = "".join(f"{k} = {json.dumps(v)}\n" for k, v in ppo.items())
    preset.write_text(tiny_preset(epochs=1, total_frames=960, eval_episodes=2).replace("[ppo]\n", "[ppo]\n" + lines))
    return preset


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in UNTIMED} for r in csv.DictReader(f)]


def test_a_run_practises_until_the_practice_map_is_solved(tmp_path: Path, world: World,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """With solve_success 0 the first evaluation (after batch 0, of the practice map) solves it: batches 0 and 1 fly
    the practice map, the rest the map itself. In turn, beside the collection, and stopped then resumed mid-practice,
    the runs log the same rows; best.pt and the solve count the map's evaluations only."""
    built: list[tuple[str, str]] = []  # (what, the name of the world it flies), as the loop builds them

    class Collection(loop.LocalCollection):
        def __init__(self, w: World, *args: object, **kw: object) -> None:
            built.append(("collection", w.name))
            super().__init__(w, *args, **kw)  # type: ignore[arg-type]

    class Worker(loop.EvalProcess):
        def __init__(self, w: World, *args: object, **kw: object) -> None:
            built.append(("worker", w.name))
            super().__init__(w, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(loop, "LocalCollection", Collection)
    monkeypatch.setattr(loop, "EvalProcess", Worker)
    save_world(world, tmp_path / "w.json")
    preset = _preset(tmp_path, practice_shrink=0.15, solve_success=0.0)
    common = ["--preset-file", str(preset), "--world-file", str(tmp_path / "w.json"), "--no-progress"]
    summary = {m: main([*common, "--run-dir", str(tmp_path / m), "--background-eval", m]) for m in ("off", "on")}
    thin = "gate (shrunk by 0.15 m)"
    assert built == [("collection", thin), ("collection", "gate"),  # in turn
                     ("collection", thin), ("worker", thin), ("collection", "gate"), ("worker", "gate")]
    main([*common, "--run-dir", str(tmp_path / "split"), "--background-eval", "off", "--stop-after", "1"])
    main(["--resume", str(tmp_path / "split"), "--no-progress", "--background-eval", "off"])
    rows = _rows(tmp_path / "off")
    assert [r["practice"] for r in rows] == ["1.0", "1.0", "0.0", "0.0", "0.0", "0.0"]
    assert _rows(tmp_path / "on") == rows == _rows(tmp_path / "split")
    assert summary["off"]["practice_frames"] == 2 * 160
    assert summary["off"]["solved_frames"] == 3 * 160  # the map's first evaluation, not the practice map's
    best = load_checkpoint(tmp_path / "off" / "checkpoints" / "best.pt")
    assert best["iteration"] >= 3 and best["history"]["practice_until"] == 2
    assert best["world"]["name"] == "gate"


def test_practice_flies_the_thinner_posts(tmp_path: Path, world: World) -> None:
    """The practice map is what the batches fly: a drone parked against a post's true surface (inside its C-space
    disc) collides on the map itself, not on the practice map."""
    from drone_nav.config.env import EnvConfig
    from drone_nav.envs.core import NavCore

    thin = world.shrunk(0.15)
    against = np.array([[3.0 - 0.25 - 0.2, 1.0, 1.0]])  # 0.2 m from the post's surface (0.35 m from the thin one's)
    outcomes = {}
    for name, w in (("map", world), ("practice", thin)):
        core = NavCore(w, 1, env_cfg=EnvConfig(start_noise=0.0))
        core.reset()
        core.sim.reset(pos=against)
        code = [core.step(np.zeros((1, 2)))[3][0] for _ in range(10)]
        outcomes[name] = max(code)
    from drone_nav import task

    assert outcomes == {"map": task.COLLISION, "practice": 0}


def test_the_practice_ends_after_practice_frames(tmp_path: Path, world: World) -> None:
    """Never solved (solve_success 1.0 on 2 episodes of 0.8 s: the goal is 6 m away), the practice ends once
    practice_frames have been collected: here after 2 batches; with practice_after, it starts that late."""
    save_world(world, tmp_path / "w.json")
    common = ["--world-file", str(tmp_path / "w.json"), "--no-progress", "--background-eval", "off"]
    preset = tmp_path / "unset.toml"
    for name, after, practised in (("now", 0, ["1.0", "1.0", "0.0", "0.0", "0.0", "0.0"]),
                                   ("later", 320, ["0.0", "0.0", "1.0", "1.0", "0.0", "0.0"])):
        preset = _preset(tmp_path, practice_shrink=0.15, practice_frames=320, practice_after=after, solve_success=1.0)
        summary = main(["--preset-file", str(preset), *common, "--run-dir", str(tmp_path / name)])
        assert [r["practice"] for r in _rows(tmp_path / name)] == practised
        assert summary["practice_frames"] == 320 and summary["solved_frames"] is None
    # Into the practice and out of it with the evaluations beside the collection: the same rows.
    main(["--preset-file", str(preset), *common[:-1], "on", "--run-dir", str(tmp_path / "beside")])
    assert _rows(tmp_path / "beside") == _rows(tmp_path / "later")


def test_a_map_solved_before_practice_after_is_never_practised(tmp_path: Path, world: World) -> None:
    """Solved by its first evaluation (solve_success 0), before practice_after: the run is the run without practice,
    row for row."""
    save_world(world, tmp_path / "w.json")
    common = ["--world-file", str(tmp_path / "w.json"), "--no-progress", "--background-eval", "off"]
    for name, shrink in (("plain", 0.0), ("practice", 0.15)):
        preset = _preset(tmp_path, practice_shrink=shrink, practice_after=320, solve_success=0.0)
        main(["--preset-file", str(preset), *common, "--run-dir", str(tmp_path / name)])
    practised = _rows(tmp_path / "practice")
    assert [r.pop("practice") for r in practised] == ["0.0"] * 6
    assert practised == [{k: v for k, v in r.items() if k != "practice"} for r in _rows(tmp_path / "plain")]


def test_practice_over_sampled_worlds_is_refused_before_its_directory_appears(tmp_path: Path) -> None:
    preset = _preset(tmp_path, practice_shrink=0.1)
    preset.write_text(preset.read_text() + '[world]\nstyles = ["random"]\ncount_min = 8\ncount_max = 12\n')
    with pytest.raises(ConfigError, match="practice_shrink"):
        main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "r"), "--no-progress"])
    assert not (tmp_path / "r").exists()


def test_widest_slack_is_the_room_a_side_in_the_one_gap() -> None:
    """A fence of overlapping posts across the arena with one 1.0 m gap: 0.145 m a side for the 0.71 m footprint."""
    from drone_nav.world import widest_slack

    ys = np.r_[np.arange(0.75, 4.3, 0.4), -np.arange(0.75, 4.3, 0.4)]
    fence = World(name="fence", bounds=np.array([-2.0, -4.0, 8.0, 4.0]), start=np.array([0.0, 0.0, 1.0]),
                  goal=np.array([6.0, 0.0, 1.0]), goal_radius=0.5,
                  cylinders=np.array([[3.0, y, 0.25, 3.0] for y in ys]))
    assert widest_slack(fence, 0.3555) == pytest.approx(0.1445, abs=0.025)
    assert widest_slack(fence, 0.3555 + 0.2) is None  # no way for a drone that wide
    assert widest_slack(fence.with_cylinders(fence.cylinders[:1]), 0.3555) == 1.0  # open: capped at `most`


def test_only_a_map_below_practice_below_slack_practises(tmp_path: Path, world: World, capsys) -> None:
    save_world(world, tmp_path / "w.json")
    common = ["--world-file", str(tmp_path / "w.json"), "--background-eval", "off", "--total-frames", "320"]
    runs, said = {}, {}
    for name, below in (("roomy", 0.1), ("tight", 5.0)):  # the gate's widest way leaves ~0.6 m a side
        preset = _preset(tmp_path, practice_shrink=0.15, practice_below_slack=below, solve_success=1.0)
        runs[name] = main(["--preset-file", str(preset), *common, "--run-dir", str(tmp_path / name)])
        said[name] = capsys.readouterr().err
    # the user is told, once, that (and why) the tight map is practised first; nothing on the roomy one
    slack = runs["tight"]["widest_slack_m"]
    assert said["tight"].count(f"practice: the map's widest way leaves {slack:.2f} m a side, under "
                               "practice_below_slack = 5.0 m; it is flown with its posts 0.15 m thinner from the "
                               "start") == 1
    assert "practice" not in said["roomy"]
    assert [r["practice"] for r in _rows(tmp_path / "roomy")] == ["", ""]
    assert [r["practice"] for r in _rows(tmp_path / "tight")] == ["1.0", "0.0"]  # (the last row flies the map)
    assert runs["roomy"]["practice_frames"] == 0 and runs["tight"]["practice_frames"] == 320
    assert 0.1 < runs["roomy"]["widest_slack_m"] == runs["tight"]["widest_slack_m"] < 5.0


def test_ray_workers_collect_on_the_map_itself_with_a_warning(world: World) -> None:
    from drone_nav.rl.collection import RayOptions

    cfg = PPOConfig(practice_shrink=0.15, practice_below_slack=5.0)
    assert loop.practice_world(cfg, world, {}, loop.LoopOptions(), 0.3555)[0] is not None
    with pytest.warns(UserWarning, match="practice_shrink is not applied on Ray workers"):
        thin, slack = loop.practice_world(cfg, world, {}, loop.LoopOptions(ray=RayOptions()), 0.3555)
    assert thin is None and 0.1 < slack < 5.0
    roomy = PPOConfig(practice_shrink=0.15, practice_below_slack=0.1)  # the map has more room: no practice, no warning
    assert loop.practice_world(roomy, world, {}, loop.LoopOptions(ray=RayOptions()), 0.3555)[0] is None
    with pytest.raises(ConfigError, match="DAgger"):
        loop.practice_world(cfg, world, {"imitation": {}}, loop.LoopOptions(), 0.3555)


def test_the_occupancy_grid_of_many_posts_is_each_posts_disc() -> None:
    """The grid marks a cell blocked exactly where its centre is within the inflated radius of a post or a wall, also
    when the posts are rasterised in chunks (many posts on a fine grid, as widest_slack builds)."""
    from drone_nav.world.solvable import occupancy_grid

    rng = np.random.default_rng(1)
    cyl = np.c_[rng.uniform(2, 26, (300, 2)), rng.uniform(0.1, 0.5, 300), np.full(300, 3.0)]
    w = World(name="many", bounds=np.array([-2.0, -2.0, 30.0, 30.0]), start=np.array([0.0, 0.0, 1.0]),
              goal=np.array([28.0, 28.0, 1.0]), goal_radius=0.5, cylinders=cyl)
    grid = occupancy_grid(w, 1.3555, 0.02)
    ys, xs = np.mgrid[0:grid.blocked.shape[0], 0:grid.blocked.shape[1]]
    px, py = -2.0 + (xs + 0.5) * 0.02, -2.0 + (ys + 0.5) * 0.02
    want = (px < -2.0 + 1.3555) | (px > 30.0 - 1.3555) | (py < -2.0 + 1.3555) | (py > 30.0 - 1.3555)
    for x, y, r, _ in cyl:
        want |= np.hypot(px - x, py - y) < r + 1.3555
    assert (grid.blocked == want).mean() > 0.9999  # (cells exactly on a circle may round either way)


def test_the_clearance_field_is_the_distance_to_the_nearest_post_or_wall_within_its_reach() -> None:
    """One field serves every inflation up to ``reach``: exact below it (overlapping posts, chunked), >= it beyond."""
    from drone_nav.world.solvable import clearance_field

    rng = np.random.default_rng(2)
    cyl = np.c_[rng.uniform(0, 10, (120, 2)), rng.uniform(0.1, 0.5, 120), np.full(120, 3.0)]
    w = World(name="posts", bounds=np.array([-2.0, -2.0, 12.0, 12.0]), start=np.array([0.0, 0.0, 1.0]),
              goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5, cylinders=cyl)
    field, origin = clearance_field(w, 0.05, 0.8)
    ys, xs = np.mgrid[0:field.shape[0], 0:field.shape[1]]
    exact = w.clearance(np.c_[origin[0] + (xs.ravel() + 0.5) * 0.05, origin[1] + (ys.ravel() + 0.5) * 0.05],
                        walls=True).reshape(field.shape)
    near = exact < 0.8
    assert 0.2 < near.mean() < 0.95  # both kinds of cell are there
    np.testing.assert_allclose(field[near], exact[near], atol=1e-12)
    assert (field[~near] >= 0.8).all()


def test_the_widest_slack_is_where_the_way_closes() -> None:
    """The slack found on one field is the largest extra radius with which a fresh grid still finds a way."""
    from drone_nav.config.world import WorldConfig
    from drone_nav.world import is_solvable, widest_slack
    from drone_nav.world.generate import generate

    for seed in range(4):
        w = generate(WorldConfig(style="random", count=70, radius=0.25), np.random.default_rng(seed))
        slack = widest_slack(w, 0.3555, resolution=0.04)
        assert slack is not None and 0.0 < slack < 1.0
        assert is_solvable(w, 0.3555 + slack, 0.04) and not is_solvable(w, 0.3555 + slack + 0.04, 0.04)


def test_the_practice_notice_says_when_practice_starts() -> None:
    late = loop.practice_notice(PPOConfig(practice_shrink=0.075, practice_after=1_000_000), None)
    assert late.startswith("practice: the map's widest way was not measured; it is flown with its posts 0.075 m "
                           "thinner from 1000000 frames on if it is not solved by then")
    assert "or for 2000000 frames" in late


def test_the_progress_bar_marks_the_practice_evaluations() -> None:
    row = {"return_mean": 1.234, "success": 0.5, "collision": 0.25}
    ev = loop.EvalResult(episodes=100, success=0.96, collision=0.0, out_of_bounds=0.0, timeout=0.04, mean_return=1.0,
                         mean_time_to_goal=5.0)
    assert loop.bar_postfix(row, ev, practised=True) == {"ret": "1.23", "succ": "0.50", "coll": "0.25",
                                                         "eval": "0.96", "map": "practice"}
    assert loop.bar_postfix(row, ev, practised=False) == {"ret": "1.23", "succ": "0.50", "coll": "0.25",
                                                          "eval": "0.96"}
    assert loop.bar_postfix(row, None, practised=False)["eval"] == "-"
