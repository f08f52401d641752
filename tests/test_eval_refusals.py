"""The eval CLI refuses bad input before flying, in one line naming the flag (exit 2), and applies what it says."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import one_line_refusal

from drone_nav.eval import _parse, _worlds, cli
from drone_nav.eval import main as eval_main
from drone_nav.world import default_world

REPO = Path(__file__).resolve().parent.parent


def _refused(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    return one_line_refusal(capsys, lambda: cli(list(argv)), "drone_nav.eval")


def _wall(path: Path) -> Path:
    rows = [f"{x / 2:.1f}, 5" for x in range(-4, 29)]
    path.write_text("# @bounds -2, -2, 14, 14\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(("argv", "flag"), [
    (["--episodes", "0"], "--episodes"),
    (["--moving", "-1"], "--moving"),
    (["--moving", "2", "--moving-speed", "nan"], "--moving-speed"),
    (["--start-noise", "5"], "--start-noise"),       # the default world's start is 2 m from the arena's edge
    (["--start-noise", "inf"], "--start-noise"),
    (["--latency", "-1"], "--latency"),               # not RandomizationConfig.obs_latency
    (["--max-steps", "0"], "--max-steps"),
    (["--hold", "nan"], "--hold"),
    (["--baseline-speed", "1e6"], "--baseline-speed"),
    (["--baseline-speed", "-3"], "--baseline-speed"),
    (["--expert-law", "mintime"], "--expert-law"),   # the pilot here is the PID baseline
    (["--expert-guard", "1"], "--expert-guard"),     # the guard is the expert's trace law's
    (["--baseline", "expert", "--expert-law", "trace", "--expert-guard", "nan"], "--expert-guard"),
    (["--baseline", "expert", "--expert-law", "trace", "--expert-guard-clearance", "0.1"], "--expert-guard-clearance"),
    (["--baseline", "expert", "--expert-law", "trace", "--expert-guard", "1", "--expert-guard-clearance", "-0.1"],
     "--expert-guard-clearance"),
    (["--expert-a-lat", "6"], "--expert-a-lat"),     # the PID baseline has no turn law
    (["--baseline", "expert", "--expert-a-lat", "0"], "--expert-a-lat"),
    (["--video", "v.mp4", "--video-size", "0", "0"], "--video-size"),
    (["--video", "v.mp4", "--video-size", "100000", "100000"], "--video-size"),
    (["--video", "v.mp4", "--video-size", "1281", "720"], "--video-size"),   # the offscreen buffer is 1280 x 720
    (["--video", "/proc/x.mp4"], "--video"),
    (["--json", "{tmp}"], "--json"),                  # a directory
    (["--json", "{tmp}/no/such/dir/m.json"], "--json"),
    (["--plot", "{tmp}/missing/fig.png"], "--plot"),
    (["--suite", "/no/such/dir"], "--suite"),
    (["--suite", "random:abc"], "--suite"),
    (["--suite", "random:1,spiral:2"], "--suite"),
    (["--style", "spiral"], "--style"),
    (["--layout", "{tmp}/missing.txt"], "--layout"),
    (["--checkpoint", "{tmp}/garbage.pt"], "--checkpoint"),
])
def test_bad_input_is_one_line_naming_the_flag(argv: list[str], flag: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    err = _refused(capsys, "--baseline", "pid", "--episodes", "1", "--max-steps", "5", *argv)
    assert f"error: {flag}:" in err
    assert list(tmp_path.iterdir()) == [tmp_path / "garbage.pt"]  # nothing written


def test_help_names_the_real_flags(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _parse(["--help"])
    out = capsys.readouterr().out
    assert "--seed-world" not in out and "--style S --seed K" not in out
    assert "(with --world-seed)" in out and "--style S --world-seed K" in out


def test_moving_cylinders_are_added_to_the_default_world(tmp_path: Path) -> None:
    args = _parse(["--baseline", "pid", "--moving", "3", "--moving-speed", "1.5"])
    (w,) = _worlds(args, default_world())
    assert len(w.movers) == 3
    np.testing.assert_allclose(np.hypot(w.movers[:, 4], w.movers[:, 5]), 1.5)
    np.testing.assert_array_equal(w.cylinders, default_world().cylinders)
    doc = eval_main(["--baseline", "expert", "--episodes", "1", "--max-steps", "5", "--moving", "3",
                     "--json", str(tmp_path / "m.json")])
    assert doc["worlds"][0]["moving_cylinders"] == 3
    plain = eval_main(["--baseline", "expert", "--episodes", "1", "--max-steps", "5"])
    assert plain["worlds"][0]["moving_cylinders"] == 0


def test_unsolvable_world_is_said_once_and_pid_refuses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    wall = _wall(tmp_path / "wall.txt")
    doc = eval_main(["--baseline", "expert", "--layout", str(wall), "--episodes", "2", "--max-steps", "10"])
    err = capsys.readouterr().err
    assert err.count("world 'wall' has no collision-free path") == 1
    assert doc["worlds"][0]["solvable"] is False and doc["worlds"][0]["success_rate"] == 0.0
    e = _refused(capsys, "--baseline", "pid", "--layout", str(wall), "--episodes", "1")
    assert "--baseline: pid: world 'wall' has no collision-free path" in e
    ok = eval_main(["--baseline", "expert", "--episodes", "1", "--max-steps", "5"])
    assert ok["worlds"][0]["solvable"] is True


def test_guided_policy_trains_and_refuses_a_world_without_a_way(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A policy that observes the map's way to the goal (``obs_guide``) trains and flies the default world, and
    is refused, naming the checkpoint and the world, where there is no way (it cannot be given a direction)."""
    from conftest import tiny_preset

    from drone_nav.train import main as train_main

    preset = tmp_path / "guided.toml"
    guided = '[env]\nobs_mode = "ranger"\nobs_guide = true\n'
    preset.write_text(tiny_preset(total_frames=160).replace("[env]\n", guided))
    train_main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "run"), "--no-progress"])
    ckpt = str(tmp_path / "run" / "checkpoints" / "latest.pt")
    doc = eval_main(["--checkpoint", ckpt, "--episodes", "1", "--max-steps", "5"])
    assert doc["meta"]["env"]["obs_guide"] is True and doc["worlds"][0]["episodes"] == 1
    e = _refused(capsys, "--checkpoint", ckpt, "--layout", str(_wall(tmp_path / "wall.txt")), "--episodes", "1")
    assert "--checkpoint: the policy observes the map's way to the goal" in e and "'wall'" in e


def test_start_noise_inside_the_arena_is_accepted() -> None:
    doc = eval_main(["--baseline", "pid", "--episodes", "2", "--max-steps", "5", "--start-noise", "1.0"])
    assert doc["meta"]["env"]["start_noise"] == 1.0


def _run(env: dict[str, str], *argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "drone_nav.eval", *argv], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=300)


def test_unknown_gl_backend_matters_only_when_rendering(tmp_path: Path) -> None:
    env = {**os.environ, "MUJOCO_GL": "nosuchgl"}
    env.pop("PYOPENGL_PLATFORM", None)
    ok = _run(env, "--baseline", "pid", "--episodes", "1", "--max-steps", "3")
    assert ok.returncode == 0, ok.stderr[-2000:]
    bad = _run(env, "--baseline", "pid", "--episodes", "1", "--max-steps", "3", "--video", str(tmp_path / "v.mp4"))
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "--video: cannot render: MUJOCO_GL='nosuchgl'" in bad.stderr, bad.stderr
    assert not (tmp_path / "v.mp4").exists()


def test_eval_json_fields(tmp_path: Path) -> None:
    """The JSON fields docs/eval.md documents, with values that follow from the flights."""
    out = tmp_path / "m.json"
    eval_main(["--baseline", "pid", "--episodes", "2", "--json", str(out), "--seed", "4", "--start-noise", "0"])
    doc = json.loads(out.read_text())
    assert doc["schema"] == "drone_nav.eval/1" and doc["meta"]["episodes_per_world"] == 2 and doc["meta"]["seed"] == 4
    assert doc["meta"]["baseline"]["kind"] == "pid" and doc["meta"]["baseline"]["speed"] == 3.0
    (w,) = doc["worlds"]
    assert w["name"] == "default" and w["episodes"] == 2 and w["solvable"] is True and w["moving_cylinders"] == 0
    assert w["success_rate"] == 1.0 and w["collision_rate"] == 0.0 and w["timeout_rate"] == 0.0
    from drone_nav.analysis import accel_time_bound
    from drone_nav.config import DroneConfig
    from drone_nav.config.env import EnvConfig
    from drone_nav.world import path_length_lower_bound

    env = EnvConfig()
    assert doc["meta"]["env"]["start_noise"] == 0.0 and doc["meta"]["env"]["speed_limit"] == env.speed_limit
    length = path_length_lower_bound(default_world(), doc["meta"]["footprint_m"])
    assert length > 14.14
    assert w["min_time_bound_s"] == pytest.approx(length / env.speed_limit, rel=1e-9)
    assert w["accel_bound_s"] == pytest.approx(accel_time_bound(length - 0.5, env.speed_limit,
                                                                DroneConfig().controller.max_acc_xy), rel=1e-9)
    assert w["accel_bound_s"] > w["min_time_bound_s"]  # starting from hover costs time
    assert w["time_over_bound"] == pytest.approx(w["mean_time_to_goal_s"] / w["min_time_bound_s"])
    assert w["time_over_accel_bound"] == pytest.approx(w["mean_time_to_goal_s"] / w["accel_bound_s"])
    assert w["mean_time_to_goal_s"] > w["accel_bound_s"]
    assert len(w["episodes_detail"]) == 2
    assert doc["overall"]["episodes"] == 2 and doc["overall"]["success_rate"] == 1.0


def test_gl_probe_names_the_missing_library_and_its_package() -> None:
    from drone_nav import gl

    fake = {"osmesa": ("NoSuchOSMesaLib", "libnosuchosmesa.so.8", "libosmesa6")}
    reason = gl.probe("osmesa", fake)
    assert reason is not None and "apt-get install -y libosmesa6" in reason and "\n" not in reason
    assert gl.probe("egl") is None  # installed here (the render tests need it)
    assert "not a backend" in (gl.probe("vulkan") or "")
    assert "disabled" in (gl.probe("off") or "")


def test_training_runs_with_an_unusable_gl_backend(tmp_path: Path) -> None:
    """Training needs no GL; and its stdout is the run's JSON summary alone (no library's log lines in it)."""
    from conftest import tiny_preset

    preset = tmp_path / "tiny.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=160, eval_episodes=2))
    env = {**os.environ, "MUJOCO_GL": "nosuchgl"}
    out = subprocess.run([sys.executable, "-m", "drone_nav.train", "--preset-file", str(preset), "--run-dir",
                          str(tmp_path / "run"), "--no-progress"], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "run" / "checkpoints" / "latest.pt").is_file()
    assert json.loads(out.stdout)["frames"] == 160, out.stdout[:500]


def test_hand_edited_checkpoint_is_one_checkpoint_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import torch
    from conftest import tiny_preset

    from drone_nav.rl.checkpoint import load_checkpoint, save_checkpoint
    from drone_nav.train import main as train_main

    preset = tmp_path / "tiny.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=160, eval_episodes=2))
    train_main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "run"), "--no-progress"])
    ck = tmp_path / "run" / "checkpoints" / "latest.pt"
    state = load_checkpoint(ck)
    key = next(k for k in state["actor"] if k.endswith("weight"))
    save_checkpoint(ck, dict(state, actor={**state["actor"], key: torch.zeros(2, 2)}))
    err = _refused(capsys, "--checkpoint", str(ck), "--episodes", "1")
    assert f"--checkpoint: checkpoint {ck} does not fit its own config" in err and "size mismatch" in err
    save_checkpoint(ck, dict(state, config={k: v for k, v in state["config"].items() if k != "env"}))
    err = _refused(capsys, "--checkpoint", str(ck), "--episodes", "1")
    assert "config lacks the ['env'] tables" in err


def test_latency_and_max_steps_reach_the_flights() -> None:
    base = ["--baseline", "pid", "--episodes", "2", "--start-noise", "0"]
    plain = eval_main(base)["worlds"][0]
    late = eval_main([*base, "--latency", "0.2"])
    assert list(late["meta"]["env"]["randomization"]["obs_latency"]) == [0.2, 0.2]
    assert list(late["meta"]["env"]["randomization"]["action_latency"]) == [0.2, 0.2]
    assert late["worlds"][0]["mean_path_length_m"] != pytest.approx(plain["mean_path_length_m"], rel=1e-6)
    short = eval_main([*base, "--max-steps", "5"])["worlds"][0]
    assert short["timeout_rate"] == 1.0
    assert [e["time_s"] for e in short["episodes_detail"]] == pytest.approx([0.1, 0.1])


def test_every_option_keeps_its_name_and_default(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The eval CLI moved from argparse to tyro: the documented command lines still parse to the same values."""
    monkeypatch.chdir(tmp_path)
    a = _parse(["--baseline", "pid"])
    assert (a.checkpoint, a.baseline_speed, a.layout, a.style, a.suite, a.start_noise, a.max_steps, a.latency,
            a.json, a.plot, a.video) == (None,) * 11
    assert (a.world_seed, a.moving, a.moving_speed, a.episodes, a.seed, a.hold, a.randomize, tuple(a.video_size)) == \
        (0, 0, 1.0, 100, 0, 0.0, False, (640, 480))
    a = _parse(["--checkpoint", "c.pt", "--baseline", "expert", "--baseline-speed", "4", "--style", "lattice",
                "--world-seed", "3", "--moving", "2", "--moving-speed", "1.5", "--episodes", "7", "--seed", "2",
                "--start-noise", "0.5", "--max-steps", "50", "--latency", "0.02", "--randomize", "--hold", "1",
                "--json", "m.json", "--plot", "f.png", "--video", "v.mp4", "--video-size", "320", "240"])
    assert (a.checkpoint, a.baseline, a.baseline_speed, a.style, a.world_seed, a.moving, a.moving_speed) == \
        (Path("c.pt"), "expert", 4.0, "lattice", 3, 2, 1.5)
    assert (a.episodes, a.seed, a.start_noise, a.max_steps, a.latency, a.randomize, a.hold) == \
        (7, 2, 0.5, 50, 0.02, True, 1.0)
    assert (a.json, a.plot, a.video, tuple(a.video_size)) == (Path("m.json"), Path("f.png"), Path("v.mp4"), (320, 240))
    assert _parse(["--baseline", "pid", "--suite", "random:0,lattice:3"]).suite == "random:0,lattice:3"
    assert _parse(["--baseline", "pid", "--style", "structures"]).style == "structures"  # beyond Figure 2
    assert _parse(["--baseline", "pid", "--suite", "structures:2"]).suite == "structures:2"
    assert list(tmp_path.iterdir()) == []


def _option_help(out: str, flag: str) -> str:
    """The help text of ``flag`` in a tyro ``--help`` box, on one line."""
    rows = [ln.strip("│ ") for ln in out.splitlines()]
    start = next(i for i, r in enumerate(rows) if r.startswith(f"{flag} "))
    end = next((i for i in range(start + 1, len(rows)) if rows[i].startswith("--")), len(rows))
    return " ".join(" ".join(rows[start:end]).split())


def test_eval_and_train_help_share_one_style_with_units(capsys: pytest.CaptureFixture[str]) -> None:
    from drone_nav.train import main as train_main

    with pytest.raises(SystemExit) as exc:
        _parse(["--help"])
    assert exc.value.code == 0
    ev = capsys.readouterr().out
    with pytest.raises(SystemExit):
        train_main(["--help"])
    tr = capsys.readouterr().out
    for out in (ev, tr):
        # tyro's layout (a box on a terminal, plain text otherwise), with the defaults shown
        assert any(ln.strip(" │╭╮─-") == "options" for ln in out.splitlines()) and "(default: " in out
    assert ev.startswith("usage: python -m drone_nav.eval ")
    units = {"--baseline-speed": "m/s", "--moving-speed": "m/s", "--start-noise": "+-m", "--max-steps": "20 ms",
             "--latency": "s each", "--hold": ", s.", "--video-size": "Pixels", "--episodes": "per world"}
    for flag, unit in units.items():
        assert unit in _option_help(ev, flag), (flag, _option_help(ev, flag))
    assert "(default: 640 480)" in _option_help(ev, "--video-size")


def test_check_number_refuses_nan_inf_and_the_open_or_closed_bounds() -> None:
    from drone_nav.usage import UsageError, check_number

    check_number("--x", None, "anything")                     # unset: nothing to check
    check_number("--x", 0.0, ">= 0")                          # closed low bound
    check_number("--x", 1.0, "in [0, 1]", high=1.0)           # closed high bound
    for value, kw in ((float("nan"), {}), (float("inf"), {}), (-1e-9, {}), (0.0, {"above": True}),
                      (1.0 + 1e-9, {"high": 1.0}), (float("-inf"), {"low": -math.inf})):
        with pytest.raises(UsageError, match=r"^--x: must be a test, got"):
            check_number("--x", value, "a test", **kw)
