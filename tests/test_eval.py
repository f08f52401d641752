"""Evaluation CLI, the classical baseline, policy export and video, end to end on tiny budgets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import Straight, one_line_refusal, tiny_preset

from drone_nav.analysis import accel_time_bound
from drone_nav.baseline import BaselinePilot, carrot
from drone_nav.config.baseline import BaselineConfig
from drone_nav.config.env import EnvConfig
from drone_nav.envs.core import NavCore
from drone_nav.eval import cli as eval_cli
from drone_nav.eval import main as eval_main
from drone_nav.flights import fly, summarize
from drone_nav.mintime import airframe_jerk, min_time_trajectory
from drone_nav.rl.checkpoint import CheckpointError
from drone_nav.rl.policy import EnsembleError, EnsemblePilot, PolicyPilot, export_onnx, export_program
from drone_nav.train import main as train_main
from drone_nav.world import default_world

TINY = tiny_preset(epochs=1, total_frames=160, eval_episodes=2)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("run")
    (d / "tiny.toml").write_text(TINY)
    train_main(["--preset-file", str(d / "tiny.toml"), "--run-dir", str(d / "run"), "--no-progress"])
    return d / "run" / "checkpoints" / "latest.pt"


def test_carrot_walks_along_the_path() -> None:
    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    c, remaining = carrot(path, np.array([1.0, 0.2]), 1.0)
    np.testing.assert_allclose(c, [2.0, 0.0])
    assert remaining == pytest.approx(7.0)
    c, _ = carrot(path, np.array([3.8, 0.0]), 1.0)
    np.testing.assert_allclose(c, [4.0, 0.8], atol=1e-12)


def test_baseline_reaches_the_goal_at_its_speed_limit() -> None:
    core = NavCore(default_world(), 10, seed=3)
    f = fly(core, BaselinePilot(BaselineConfig(speed=3.0)))
    s = summarize(f, "default", 0.3555)
    assert s["success_rate"] == 1.0 and s["collision_rate"] == 0.0
    assert 2.8 < s["max_speed_mps"] < 3.3  # the honest limit holds (small overshoot of the velocity loop)
    assert s["min_clearance_m"] > 0.1
    # 14.1 m at <= 3 m/s: no faster than the straight line allows.
    assert s["mean_time_to_goal_s"] > 14.1 / 3.2


def test_hold_after_arrival_measures_overshoot_without_changing_the_episode() -> None:
    plain = fly(NavCore(default_world(), 4, seed=5), BaselinePilot(BaselineConfig(speed=3.0)))
    held = fly(NavCore(default_world(), 4, seed=5), BaselinePilot(BaselineConfig(speed=3.0)), hold_steps=50)
    np.testing.assert_array_equal(plain.steps, held.steps)
    np.testing.assert_array_equal(plain.outcome, held.outcome)
    np.testing.assert_array_equal(plain.pos, held.pos)  # the episode record still ends at arrival
    assert held.hold_pos is not None and held.hold_pos.shape == (4, 51, 3)
    k = held.steps
    np.testing.assert_array_equal(held.hold_pos[:, 0], held.pos[np.arange(4), k])
    assert not np.allclose(held.hold_pos[:, -1], held.hold_pos[:, 0])  # it kept flying
    s = summarize(held, "default", 0.3555)
    assert s["hold_s"] == pytest.approx(1.0) and s["hold_collision_rate"] == 0.0
    # The planner keeps tracking its path's end point: it passes the goal radius and stops just beyond it.
    for e in s["episodes_detail"]:
        assert 0.0 <= e["overshoot_m"] <= e["hold_max_distance_m"] < 1.5
    goal = default_world().goal[:2]
    far = np.linalg.norm(held.hold_pos[:, :, :2] - goal, axis=2).max(axis=1)
    np.testing.assert_allclose([e["hold_max_distance_m"] for e in s["episodes_detail"]], far)
    assert "overshoot_m" not in summarize(plain, "default", 0.3555)["episodes_detail"][0]
    # A hold that runs past the episode limit (arrival a few steps before it) is flown to its end.
    late = NavCore(default_world(), 4, env_cfg=EnvConfig(max_episode_steps=int(plain.steps.max()) + 3), seed=5)
    tail = fly(late, BaselinePilot(BaselineConfig(speed=3.0)), hold_steps=50)
    np.testing.assert_array_equal(tail.steps, plain.steps)
    assert not np.allclose(tail.hold_pos[:, -1], tail.hold_pos[:, 0])


def test_eval_cli_policy_and_baseline_side_by_side(checkpoint: Path, tmp_path: Path) -> None:
    out, png = tmp_path / "m.json", tmp_path / "fig.png"
    doc = eval_main(["--checkpoint", str(checkpoint), "--baseline", "pid", "--episodes", "3",
                     "--suite", "random:0,lattice:1", "--max-steps", "400", "--json", str(out), "--plot", str(png)])
    on_disk = json.loads(out.read_text())
    assert on_disk["schema"] == "drone_nav.eval/1" == doc["schema"]
    assert set(on_disk["pilots"]) == {"policy", "baseline"}
    assert on_disk["worlds"] == on_disk["pilots"]["policy"]["worlds"]
    for pilot in on_disk["pilots"].values():
        assert [w["name"] for w in pilot["worlds"]] == ["random:0", "lattice:1"]
        for w in pilot["worlds"]:
            assert w["episodes"] == 3
            rates = [w["success_rate"], w["collision_rate"], w["timeout_rate"]]
            assert all(0.0 <= r <= 1.0 for r in rates) and sum(rates) == pytest.approx(1.0)
            assert w["max_speed_mps"] >= w["mean_speed_mps"] >= 0.0
        assert pilot["overall"]["episodes"] == 6
    assert on_disk["pilots"]["baseline"]["overall"]["success_rate"] == 1.0
    assert png.stat().st_size > 10_000


def test_accel_bound_is_a_true_lower_bound_and_close_to_the_fastest_flight() -> None:
    assert accel_time_bound(0.0, 8.0, 6.5) == 0.0
    assert accel_time_bound(2.0, 8.0, 4.0) == pytest.approx(1.0)  # still accelerating: sqrt(2 L / a)
    assert accel_time_bound(18.0, 8.0, 4.0) == pytest.approx(2.0 + 10.0 / 8.0)  # 8 m of ramp, then cruise
    with pytest.raises(ValueError, match="a_max"):
        accel_time_bound(10.0, 8.0, 0.0)
    empty = default_world().with_cylinders(np.zeros((0, 4)))
    core = NavCore(empty, 2, env_cfg=EnvConfig())
    speed = core.env_cfg.speed_limit
    f = fly(core, Straight(speed))
    assert np.all(f.outcome == 1)
    t = f.steps * f.dt
    length = float(np.linalg.norm(empty.goal[:2] - empty.start[:2]))
    bound = accel_time_bound(length - empty.goal_radius, speed, core.drone_cfg.controller.max_acc_xy)
    assert np.all(t >= bound) and np.all(t <= 1.15 * bound)  # the velocity loop's lag costs a little
    assert np.all(t > 1.3 * length / speed)  # the 1.3 x (length / Max_speed) is out of reach here


def test_the_real_drone_does_not_beat_the_jerk_limited_min_time_reference() -> None:
    """The fastest flight the drone makes across an empty arena (straight at the goal at the speed limit) is
    no faster than the point-mass reference with the airframe's acceleration and tilt-rate jerk limits, and
    close to it (the velocity loop's lag)."""
    empty = default_world().with_cylinders(np.zeros((0, 4)))
    core = NavCore(empty, 2, env_cfg=EnvConfig())
    ctrl, speed = core.drone_cfg.controller, core.env_cfg.speed_limit
    ref = min_time_trajectory(empty, ctrl.max_acc_xy, speed, core.drone_cfg.airframe.footprint_radius,
                              j_max=airframe_jerk(ctrl.max_acc_xy, ctrl.max_rate_rp))
    assert ref is not None and ref.converged
    f = fly(core, Straight(speed))
    t = f.steps * f.dt
    assert np.all(f.outcome == 1)
    assert np.all(t >= ref.time_s) and np.all(t <= 1.12 * ref.time_s)


def test_eval_plain_text_layout(tmp_path: Path) -> None:
    layout = tmp_path / "map.txt"
    layout.write_text("# two posts off the diagonal\n4, 6\n6.5, 4.5, 0.4\n")
    doc = eval_main(["--baseline", "pid", "--layout", str(layout), "--episodes", "2"])
    (w,) = doc["worlds"]
    assert w["success_rate"] == 1.0 and w["mean_path_length_m"] == pytest.approx(14.14, abs=0.6)
    assert w["time_over_bound"] > w["time_over_accel_bound"] > 1.0
    assert doc["overall"]["time_over_accel_bound"] == pytest.approx(w["time_over_accel_bound"])


def test_eval_expert_law_flag_picks_the_law(tmp_path: Path) -> None:
    """``--expert-law mintime`` flies the expert that tracks its planned minimum-time flight: recorded in the
    metadata, and faster than the default track law round the same two posts."""
    layout = tmp_path / "map.txt"
    layout.write_text("4, 6\n6.5, 4.5, 0.4\n")
    runs = {law: eval_main(["--baseline", "expert", "--expert-law", law, "--layout", str(layout), "--episodes", "3"])
            for law in ("mintime", "track")}
    assert runs["mintime"]["meta"]["baseline"]["law"] == "mintime"
    assert runs["track"]["meta"]["baseline"]["law"] == "track"
    fast, track = runs["mintime"]["worlds"][0], runs["track"]["worlds"][0]
    assert fast["success_rate"] == track["success_rate"] == 1.0
    assert fast["mean_time_to_goal_s"] < track["mean_time_to_goal_s"]


def test_eval_expert_guard_flag_reaches_the_trace_law() -> None:
    """``--expert-guard`` is the trace law's look-ahead guard: recorded in the metadata, and on the hand-made staggered
    rows it turns the bare law's collisions into arrivals."""
    layout = Path(__file__).parents[1] / "eval" / "suites" / "handmade" / "hm-staggered-rows.json"
    base = ["--baseline", "expert", "--expert-law", "trace", "--baseline-speed", "8", "--layout", str(layout),
            "--episodes", "3"]
    bare, guarded = eval_main(base), eval_main([*base, "--expert-guard", "1.2"])
    assert bare["meta"]["baseline"]["guard_horizon"] == 0.0 and guarded["meta"]["baseline"]["guard_horizon"] == 1.2
    assert bare["worlds"][0]["collision_rate"] >= 2 / 3
    assert guarded["worlds"][0]["success_rate"] == 1.0


def test_eval_expert_guard_clearance_and_a_lat_flags_reach_the_trace_law() -> None:
    """``--expert-guard-clearance`` widens what the guard keeps from the posts (the hand-made rotated grid: least
    clearance 0.07 m at the default 0.05, 0.18 m at 0.15); ``--expert-a-lat`` turns faster (the chicane: 7.4 s at
    5 m/s^2, 6.2 s at 7). Both recorded in the metadata."""
    suite = Path(__file__).parents[1] / "eval" / "suites" / "handmade"
    base = ["--baseline", "expert", "--expert-law", "trace", "--baseline-speed", "8", "--expert-guard", "1.2",
            "--episodes", "2"]
    grid = ["--layout", str(suite / "hm-rotated-grid.json")]
    narrow, wide = eval_main([*base, *grid]), eval_main([*base, *grid, "--expert-guard-clearance", "0.15"])
    assert wide["meta"]["baseline"]["guard_clearance"] == 0.15 and narrow["meta"]["baseline"]["guard_clearance"] == 0.05
    assert narrow["worlds"][0]["success_rate"] == wide["worlds"][0]["success_rate"] == 1.0
    assert wide["worlds"][0]["min_clearance_m"] > narrow["worlds"][0]["min_clearance_m"] + 0.05
    chicane = ["--layout", str(suite / "hm-chicane.json")]
    slow, fast = eval_main([*base, *chicane]), eval_main([*base, *chicane, "--expert-a-lat", "7"])
    assert fast["meta"]["baseline"]["a_lat"] == 7.0 and slow["meta"]["baseline"]["a_lat"] == 5.0
    assert slow["worlds"][0]["success_rate"] == fast["worlds"][0]["success_rate"] == 1.0
    assert fast["worlds"][0]["mean_time_to_goal_s"] < slow["worlds"][0]["mean_time_to_goal_s"] - 0.5


def test_eval_min_time_reference_lies_between_the_accel_bound_and_the_flight(tmp_path: Path) -> None:
    layout = tmp_path / "map.txt"
    layout.write_text("4, 6\n6.5, 4.5, 0.4\n")
    doc = eval_main(["--baseline", "pid", "--layout", str(layout), "--episodes", "2", "--min-time"])
    (w,) = doc["worlds"]
    assert w["accel_bound_s"] <= w["min_time_s"] < w["mean_time_to_goal_s"]
    assert w["time_over_min_time"] == pytest.approx(w["mean_time_to_goal_s"] / w["min_time_s"])
    assert doc["overall"]["time_over_min_time"] == pytest.approx(w["time_over_min_time"])
    # the reference's way: both posts lie off the diagonal, so its path is about the straight line, and a
    # pilot that reached the goal flew at least that far
    d = default_world()
    straight = float(np.linalg.norm(d.goal[:2] - d.start[:2])) - d.goal_radius
    assert straight * 0.99 <= w["min_time_path_m"] <= straight * 1.1
    assert w["path_over_min_time"] == pytest.approx(w["mean_path_length_m"] / w["min_time_path_m"])
    assert w["path_over_min_time"] > 0.97 and doc["overall"]["path_over_min_time"] == w["path_over_min_time"]
    plain = eval_main(["--baseline", "pid", "--layout", str(layout), "--episodes", "2"])
    assert "min_time_s" not in plain["worlds"][0] and "time_over_min_time" not in plain["overall"]


def test_corrupt_checkpoint_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"bad\.pt"):
        eval_main(["--checkpoint", str(bad), "--episodes", "1"])


def test_exports_reproduce_the_actor(checkpoint: Path, tmp_path: Path) -> None:
    """Both exports (torch.export program, ONNX through the torch.export-based exporter) give the actor's mean
    action for raw observations, at any batch size, and neither uses a deprecated torch path."""
    import warnings

    pilot = PolicyPilot.from_checkpoint(checkpoint)
    obs = np.random.default_rng(0).normal(0.0, 5.0, (512, pilot.env_cfg.obs_dim)).astype(np.float32)
    ref = pilot.act(obs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        program = export_program(pilot, tmp_path / "policy.pt2")
        onnx_path = export_onnx(pilot, tmp_path / "policy.onnx")
    stale = [str(w.message)[:120] for w in caught if issubclass(w.category, DeprecationWarning | FutureWarning)]
    assert stale == []
    loaded = torch.export.load(str(program)).module()
    with torch.no_grad():
        np.testing.assert_allclose(loaded(torch.as_tensor(obs)).numpy(), ref, atol=1e-5)
        np.testing.assert_allclose(loaded(torch.as_tensor(obs[:1])).numpy(), ref[:1], atol=1e-5)
    ort = pytest.importorskip("onnxruntime")
    sess = ort.InferenceSession(str(onnx_path))
    np.testing.assert_allclose(sess.run(None, {"observation": obs})[0], ref, atol=1e-5)
    np.testing.assert_allclose(sess.run(None, {"observation": obs[:1]})[0], ref[:1], atol=1e-5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.onnx", "policy.pt2"]  # no temporary files left


@pytest.mark.render
def test_video_of_a_flight(tmp_path: Path, offscreen_gl: None) -> None:
    from drone_nav.render import render_frames, write_video

    f = fly(NavCore(default_world(), 1, seed=0), BaselinePilot())
    frames = render_frames(f, 0, 96, 64, progress=False, max_frames=6)
    assert len(frames) == 6 and frames[0].shape == (64, 192, 3)
    out = write_video(frames, tmp_path / "flight.mp4")
    assert out.stat().st_size > 1000 and not list(tmp_path.glob(".*tmp*"))


def _trail_pixels(frame: np.ndarray) -> int:
    """Pixels of the trail's orange (lit: red high, green about half of it, little blue)."""
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    return int(((r > 120) & (g > 0.2 * r) & (g < 0.75 * r) & (b < 0.45 * r)).sum())


@pytest.fixture(scope="module")
def baseline_flight() -> object:
    return fly(NavCore(default_world(), 1, seed=0), BaselinePilot())


@pytest.mark.render
def test_top_view_draws_the_trail_flown_so_far(baseline_flight: object, offscreen_gl: None) -> None:
    from drone_nav.render import render_frames

    top = render_frames(baseline_flight, 0, 160, 120, view="top", progress=False, max_frames=60)
    assert len(top) == 60 and top[0].shape == (120, 160, 3)
    counts = [_trail_pixels(top[t]) for t in (0, 40, 59)]  # the drone has flown 0, ~0.8 and ~2.4 m
    assert counts[0] == 0 < counts[1] < counts[2] and counts[2] > 20  # it grows as the drone flies
    bare = render_frames(baseline_flight, 0, 160, 120, view="top", progress=False, max_frames=60, trail=False)
    assert _trail_pixels(bare[59]) == 0 and not np.array_equal(bare[59], top[59])


@pytest.mark.render
def test_video_views_are_the_chase_and_top_cameras(baseline_flight: object, offscreen_gl: None) -> None:
    import typing

    from drone_nav.eval import EvalArgs
    from drone_nav.render import VIEWS, render_frames

    assert set(typing.get_args(typing.get_type_hints(EvalArgs)["video_view"])) == set(VIEWS)
    kw = {"progress": False, "max_frames": 60}
    both = render_frames(baseline_flight, 0, 160, 120, view="both", **kw)[-1]
    chase = render_frames(baseline_flight, 0, 160, 120, view="chase", **kw)[-1]
    top = render_frames(baseline_flight, 0, 160, 120, view="top", **kw)[-1]
    assert both.shape == (120, 320, 3) and chase.shape == top.shape == (120, 160, 3)
    np.testing.assert_array_equal(both[:, :160], chase)  # chase on the left, top on the right
    np.testing.assert_array_equal(both[:, 160:], top)
    assert _trail_pixels(chase) == 0 < _trail_pixels(top)  # the trail is the top view's
    with pytest.raises(ValueError, match="view must be one of"):
        render_frames(baseline_flight, 0, 96, 64, view="side", **kw)


@pytest.mark.render
def test_eval_video_view_option(tmp_path: Path, offscreen_gl: None) -> None:
    import imageio.v2 as imageio

    for view, width in (("top", 96), ("both", 192)):
        out = tmp_path / f"{view}.mp4"
        eval_main(["--baseline", "pid", "--episodes", "1", "--max-steps", "5", "--video", str(out),
                   "--video-size", "96", "64", "--video-view", view])
        with imageio.get_reader(out) as r:
            assert tuple(r.get_meta_data()["size"]) == (width, 64) and r.count_frames() == 6


def test_plot_labels_each_pilot_by_what_it_is(checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """Figure 12's legend names the pilots ('--baseline expert' is the map-aware expert, not 'baseline')."""
    import drone_nav.render as render
    from drone_nav.eval import pilot_title

    figures = []
    real = render.flights_figure

    def spy(groups: dict, *a: object, **k: object) -> object:
        figures.append(real(groups, *a, **k))
        return figures[-1]

    monkeypatch.setattr(render, "flights_figure", spy)

    def legends(*argv: str) -> list[list[str]]:
        eval_main([*argv, "--episodes", "1", "--max-steps", "20", "--plot", str(tmp_path / "fig.png")])
        return [[t.get_text() for t in ax.get_legend().get_texts()] for ax in figures.pop().axes]

    trajectories, speeds = legends("--checkpoint", str(checkpoint), "--baseline", "expert")
    assert {"PPO policy", "map-aware expert 10 m/s"} <= set(trajectories) and "baseline" not in trajectories
    assert {"PPO policy speed", "map-aware expert 10 m/s command"} <= set(speeds)
    trajectories, _ = legends("--baseline", "pid", "--baseline-speed", "2.5")
    assert "PID baseline 2.5 m/s" in trajectories and "policy" not in " ".join(trajectories)
    assert "baseline: PID baseline 2.5 m/s" in capsys.readouterr().out  # the table says it too
    assert pilot_title("policy", imitation=True) == "DAgger-trained policy"


@pytest.fixture(scope="module")
def other_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A second tiny policy of the same kind (another seed): different weights, same observations."""
    d = tmp_path_factory.mktemp("run2")
    (d / "tiny.toml").write_text(TINY)
    train_main(["--preset-file", str(d / "tiny.toml"), "--run-dir", str(d / "run"), "--seed", "7", "--no-progress"])
    return d / "run" / "checkpoints" / "latest.pt"


def test_ensemble_flies_the_mean_or_median_of_its_members(checkpoint: Path, other_checkpoint: Path,
                                                          tmp_path: Path) -> None:
    a, b = PolicyPilot.from_checkpoint(checkpoint), PolicyPilot.from_checkpoint(other_checkpoint)
    obs = np.random.default_rng(1).normal(0.0, 3.0, (64, a.env_cfg.obs_dim)).astype(np.float32)
    act_a, act_b = a.act(obs), b.act(obs)
    assert np.abs(act_a - act_b).max() > 1e-3  # two different policies
    np.testing.assert_allclose(EnsemblePilot([a, b]).act(obs), (act_a + act_b) / 2, atol=1e-12)
    np.testing.assert_allclose(EnsemblePilot([a, b, a], reduce="median").act(obs), act_a, atol=1e-12)
    # Through the CLI: a policy in an ensemble with itself flies exactly as it does alone; with another, not.
    alone, pair, mixed = (eval_main(["--checkpoint", str(checkpoint), *extra, "--episodes", "2", "--max-steps", "60",
                                     "--json", str(tmp_path / f"{i}.json")])["pilots"]["policy"]
                          for i, extra in enumerate([[], ["--ensemble", str(checkpoint)],
                                                     ["--ensemble", str(other_checkpoint)]]))
    assert pair["worlds"] == alone["worlds"]
    assert mixed["worlds"][0]["mean_speed_mps"] != alone["worlds"][0]["mean_speed_mps"]
    doc = json.loads((tmp_path / "2.json").read_text())
    assert doc["meta"]["ensemble"] == {"checkpoints": [str(checkpoint), str(other_checkpoint)], "reduce": "mean"}


def test_ensemble_refuses_policies_that_observe_differently(checkpoint: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "rays.toml").write_text(TINY.replace("[env]\n", "[env]\nobs_mode = \"ranger\"\nn_rays = 8\n"))
    train_main(["--preset-file", str(tmp_path / "rays.toml"), "--run-dir", str(tmp_path / "run"), "--no-progress"])
    rays = tmp_path / "run" / "checkpoints" / "latest.pt"
    with pytest.raises(EnsembleError, match=r"latest\.pt observes or commands differently .*env\.obs_mode.*n_rays"):
        EnsemblePilot([PolicyPilot.from_checkpoint(checkpoint), PolicyPilot.from_checkpoint(rays)])
    with pytest.raises(EnsembleError, match="at least 2"):
        EnsemblePilot([PolicyPilot.from_checkpoint(checkpoint)])
    line = one_line_refusal(capsys, lambda: eval_cli(["--checkpoint", str(checkpoint), "--ensemble", str(rays),
                                                      "--episodes", "1"]), "drone_nav.eval")
    assert "--ensemble" in line and "env.obs_mode" in line
    line = one_line_refusal(capsys, lambda: eval_cli(["--ensemble", str(rays), "--baseline", "pid"]),
                            "drone_nav.eval")
    assert "--ensemble" in line and "needs --checkpoint" in line
