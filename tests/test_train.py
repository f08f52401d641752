"""The training CLI end to end on tiny budgets: outputs, exact resume, checkpoint safety, presets."""

from __future__ import annotations

import copy
import csv
import json
import math
import re
from pathlib import Path

import pytest
import torch
from conftest import tiny_preset

from drone_nav.config import ConfigError
from drone_nav.config.ppo import PPOConfig
from drone_nav.rl.checkpoint import CheckpointError, load_checkpoint
from drone_nav.train import PRESET_DIR, TrainArgs, main, resolve_config

TINY = tiny_preset()
TIMING = {"time_s", "fps", "collect_s", "update_s", "eval_s"}


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_smoke_run_writes_outputs(tiny: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    summary = main(["--preset-file", str(tiny), "--run-dir", str(run), "--no-progress"])
    assert summary["iterations"] == 2 and summary["frames"] == 320
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["ppo"]["num_envs"] == 4 and cfg["env"]["max_episode_steps"] == 40
    assert cfg["world"]["name"] == "default" and len(cfg["world"]["cylinders"]) == 34
    rows = _rows(run)
    assert [int(r["iteration"]) for r in rows] == [0, 1]
    assert int(rows[-1]["frames"]) == 320 and {"reward/progress", "eval_success", "loss_critic"} <= set(rows[0])
    assert (run / "reward_curve.png").stat().st_size > 0
    ck = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert ck["iteration"] == 2 and ck["frames"] == 320 and ck["config"]["ppo"]["frames_per_batch"] == 160
    assert (run / "checkpoints" / "best.pt").exists()
    assert list((run / "tb").glob("events.out.tfevents.*"))  # TensorBoard scalars
    shown = main(["--resume", str(run), "--print-config", "--total-frames", "640"])  # what a resume would train
    assert shown == {**ck["config"], "ppo": {**ck["config"]["ppo"], "total_frames": 640}}
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["iteration"] == 2 and len(_rows(run)) == 2  # untouched


def test_obs_std_floor_is_the_least_scale_in_training_and_in_the_checkpoint(tmp_path: Path) -> None:
    """PPOConfig.obs_std_floor: the standardisation never divides by less, in the run and wherever its checkpoint
    is flown; the checkpoint keeps the raw statistics."""
    from drone_nav.rl.loop import make_learner
    from drone_nav.rl.policy import PolicyPilot

    preset = tmp_path / "floor.toml"
    preset.write_text(TINY.replace("[ppo]\n", "[ppo]\nobs_std_floor = 0.2\n"))
    main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "run"), "--no-progress"])
    ck = load_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt")
    std = ck["obs_stats"]["var"].sqrt().float()
    assert float(std.min()) < 0.2 < float(std.max())  # some entries under the floor (40 steps barely move the goal)
    pilot = PolicyPilot.from_state(ck)
    torch.testing.assert_close(pilot.scale, std.clamp_min(0.2))
    learner = make_learner(PPOConfig.from_dict(ck["config"]["ppo"]), 4)  # what the run standardised with
    learner.stats.load_state_dict(ck["obs_stats"])
    torch.testing.assert_close(learner.stats.loc_scale()[1], pilot.scale)


@pytest.mark.parametrize("extra", ["noise_correlation = 0.0", "noise_correlation = 0.2", "anchor_coef = 5.0"])
def test_resume_is_exact(tmp_path: Path, extra: str) -> None:
    """Stopped after one iteration and resumed, a run ends where an uninterrupted one does (with white and
    with correlated exploration noise, which restarts from the reseeded generator at every batch, and with an
    anchor, which the checkpoint carries)."""
    tiny = tmp_path / "tiny.toml"
    tiny.write_text(TINY + extra + "\n")
    straight, split = tmp_path / "straight", tmp_path / "split"
    main(["--preset-file", str(tiny), "--run-dir", str(straight), "--no-progress"])
    main(["--preset-file", str(tiny), "--run-dir", str(split), "--no-progress", "--stop-after", "1"])
    assert load_checkpoint(split / "checkpoints" / "latest.pt")["iteration"] == 1
    main(["--resume", str(split), "--no-progress"])
    a = load_checkpoint(straight / "checkpoints" / "latest.pt")
    b = load_checkpoint(split / "checkpoints" / "latest.pt")
    assert a["frames"] == b["frames"] == 320
    for part in ("actor", "critic"):
        for k, v in a[part].items():
            assert torch.equal(v, b[part][k]), f"{part}.{k} differs after resume"
    assert torch.equal(a["history"]["returns"], b["history"]["returns"])
    ra, rb = _rows(straight), _rows(split)
    assert len(ra) == len(rb) == 2
    for x, y in zip(ra, rb, strict=True):
        assert {k: v for k, v in x.items() if k not in TIMING} == {k: v for k, v in y.items() if k not in TIMING}


def test_anchor_holds_the_policy_near_where_ppo_began(tmp_path: Path) -> None:
    """``anchor_coef``: the anchor is the actor PPO started from (here the run's initial actor), the checkpoint
    carries it, and it holds the trained policy's mean action far nearer to it than PPO alone leaves it."""
    from drone_nav.config.preset import env_config_from_dict
    from drone_nav.rl.loop import make_learner
    from drone_nav.rl.models import mean_net

    final = {}
    for coef in (0.0, 50.0):
        p = tmp_path / f"p{coef}.toml"
        p.write_text(tiny_preset(epochs=4) + f"anchor_coef = {coef}\nlr = 0.003\n")
        main(["--preset-file", str(p), "--run-dir", str(tmp_path / f"r{coef}"), "--no-progress"])
        final[coef] = load_checkpoint(tmp_path / f"r{coef}" / "checkpoints" / "latest.pt")
    assert "anchor" not in final[0.0]
    cfg = PPOConfig.from_dict(final[50.0]["config"]["ppo"])
    torch.manual_seed(cfg.seed)
    start = mean_net(make_learner(cfg, env_config_from_dict(final[50.0]["config"]["env"]).obs_dim).actor)
    for k, v in start.state_dict().items():
        assert torch.equal(final[50.0]["anchor"][k], v), k
    x = torch.randn(512, start[0].in_features, generator=torch.Generator().manual_seed(0))
    drift = {}
    for coef, ck in final.items():
        net = copy.deepcopy(start)
        net.load_state_dict({k[len("module.0.module.0."):]: v for k, v in ck["actor"].items()
                             if k.startswith("module.0.module.0.")})
        with torch.no_grad():
            drift[coef] = float((net(x) - start(x)).square().mean())
    assert drift[50.0] < 0.2 * drift[0.0], drift


def test_evaluation_in_a_worker_process_gives_the_same_run(tmp_path: Path) -> None:
    """Evaluations flown in the worker process beside the next collection: the same metrics, best.pt and
    latest.pt (weights, statistics, RNG state) as flying them in turn."""
    preset = tmp_path / "p.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=640, eval_episodes=3))
    runs = {}
    for mode in ("on", "off"):
        runs[mode] = tmp_path / mode
        main(["--preset-file", str(preset), "--run-dir", str(runs[mode]), "--no-progress", "--background-eval", mode])
    ra, rb = _rows(runs["on"]), _rows(runs["off"])
    assert len(ra) == 4 and all(r["eval_success"] != "" for r in ra)  # evaluated every iteration
    assert [{k: v for k, v in x.items() if k not in TIMING} for x in ra] == \
           [{k: v for k, v in y.items() if k not in TIMING} for y in rb]
    for name in ("best.pt", "latest.pt"):
        a, b = (load_checkpoint(runs[m] / "checkpoints" / name) for m in ("on", "off"))
        assert a["iteration"] == b["iteration"] and torch.equal(a["rng"], b["rng"]), name
        for part in ("actor", "critic", "obs_stats"):
            assert a[part].keys() == b[part].keys()
            assert all(torch.equal(v, b[part][k]) for k, v in a[part].items()), f"{name}: {part} differs"
        for k, st in a["optimizer"]["state"].items():
            assert all(torch.equal(v, b["optimizer"]["state"][k][n]) for n, v in st.items()), f"{name}: Adam state"
        assert torch.equal(a["history"]["returns"], b["history"]["returns"])


def test_a_lost_evaluation_worker_falls_back_to_evaluating_in_turn(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """When the worker process dies, its evaluation is flown in the learner (same figures) and the run goes on."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    import drone_nav.rl.loop as loop

    class DeadWorker:
        def __init__(self, *args: object) -> None:
            pass

        def submit(self, *args: object) -> Future:
            f: Future = Future()
            f.set_exception(BrokenProcessPool("killed"))
            return f

        def shutdown(self) -> None:
            pass

    preset = tmp_path / "p.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=480, eval_episodes=3))
    main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "off"), "--no-progress",
          "--background-eval", "off"])
    monkeypatch.setattr(loop, "EvalProcess", DeadWorker)
    with pytest.warns(UserWarning, match="evaluation worker lost"):
        main(["--preset-file", str(preset), "--run-dir", str(tmp_path / "dead"), "--no-progress",
              "--background-eval", "on"])
    ra, rb = _rows(tmp_path / "dead"), _rows(tmp_path / "off")
    assert len(ra) == 3 and [{k: v for k, v in x.items() if k not in TIMING} for x in ra] == \
           [{k: v for k, v in y.items() if k not in TIMING} for y in rb]


def test_init_from_starts_a_new_run_from_trained_weights(tiny: Path, tmp_path: Path) -> None:
    from drone_nav.config import ConfigError

    first, second = tmp_path / "first", tmp_path / "second"
    main(["--preset-file", str(tiny), "--run-dir", str(first), "--no-progress", "--total-frames", "160"])
    src = load_checkpoint(first / "checkpoints" / "latest.pt")
    main(["--preset-file", str(tiny), "--run-dir", str(second), "--no-progress", "--total-frames", "160",
          "--init-from", str(first / "checkpoints" / "latest.pt"), "--stop-after", "1"])
    got = load_checkpoint(second / "checkpoints" / "latest.pt")
    assert got["iteration"] == 1 and got["config"]["init_from"].endswith("latest.pt")
    # One update later the weights moved from the source's, but they started there (not from a fresh init).
    w0, w1 = src["actor"], got["actor"]
    key = next(k for k in w0 if k.endswith("weight"))
    assert (w1[key] - w0[key]).abs().max() < 0.02 < w0[key].abs().max()  # a fresh init differs by ~0.5
    # The observation statistics carried on and merged one more batch of 160 frames.
    assert float(got["obs_stats"]["count"]) == pytest.approx(float(src["obs_stats"]["count"]) + 160)
    with pytest.raises(ConfigError, match="init_from"):
        main(["--preset-file", str(tiny), "--run-dir", str(tmp_path / "third"), "--no-progress",
              "--obs-mode", "ranger", "--init-from", str(first / "checkpoints" / "latest.pt")])


def test_anchor_after_init_from_is_the_fine_tuned_policy(tmp_path: Path) -> None:
    """Fine-tuning with ``anchor_coef`` (train/generalist_wide_finetune.toml): the anchor is the actor loaded by
    --init-from, not the fresh initialisation it replaced."""
    from drone_nav.config.preset import env_config_from_dict
    from drone_nav.rl.loop import make_learner
    from drone_nav.rl.models import mean_net

    first, tuned = tmp_path / "first", tmp_path / "tuned"
    plain, anchored = tmp_path / "plain.toml", tmp_path / "anchored.toml"
    plain.write_text(tiny_preset(epochs=4) + "lr = 0.003\n")
    anchored.write_text(tiny_preset(epochs=4) + "lr = 0.003\nanchor_coef = 5.0\nseed = 7\n")
    main(["--preset-file", str(plain), "--run-dir", str(first), "--no-progress"])
    src = load_checkpoint(first / "checkpoints" / "latest.pt")
    main(["--preset-file", str(anchored), "--run-dir", str(tuned), "--no-progress",
          "--init-from", str(first / "checkpoints" / "latest.pt")])
    got = load_checkpoint(tuned / "checkpoints" / "latest.pt")
    learner = make_learner(PPOConfig.from_dict(src["config"]["ppo"]),
                           env_config_from_dict(src["config"]["env"]).obs_dim)
    learner.actor.load_state_dict(src["actor"])
    trained = {k: v.clone() for k, v in mean_net(learner.actor).state_dict().items()}
    assert set(got["anchor"]) == set(trained)
    for k, v in trained.items():
        assert torch.equal(got["anchor"][k], v), k
    # ...and PPO moved the actor off it (the anchor is a pull, not a freeze).
    learner.actor.load_state_dict(got["actor"])
    assert any(not torch.equal(w, trained[k]) for k, w in mean_net(learner.actor).state_dict().items())


def test_corrupt_checkpoint_is_refused(tiny: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    main(["--preset-file", str(tiny), "--run-dir", str(run), "--no-progress", "--total-frames", "160"])
    latest = run / "checkpoints" / "latest.pt"
    data = latest.read_bytes()
    latest.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=re.escape("latest.pt")):
        load_checkpoint(latest)
    with pytest.raises(CheckpointError, match=re.escape("latest.pt")):
        main(["--resume", str(run), "--no-progress"])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match=re.escape("garbage.pt")):
        load_checkpoint(garbage)
    with pytest.raises(CheckpointError, match=re.escape("missing.pt")):
        load_checkpoint(tmp_path / "missing.pt")


def test_paper_preset_is_table_2() -> None:
    cfg = resolve_config(TrainArgs(preset="paper"))
    p = PPOConfig.from_dict(cfg["ppo"])
    assert math.isclose(cfg["control_period"], 0.02)
    assert cfg["env"]["max_episode_steps"] == 400
    assert cfg["env"]["obs_mode"] == "paper"  # 4-D state
    assert p.total_frames == 200_000_000 and p.frames_per_batch == 2048 and p.epochs == 10
    assert p.minibatch_size == 2048  # one full-batch update each of the 10 times
    assert p.lr == 3e-4 and p.clip_epsilon == 0.2 and p.gamma == 0.99
    assert p.hidden == (64, 64) and p.activation == "relu"
    # Covariance element 0.5 (m/s)^2 on the velocity command: std sqrt(0.5) m/s in action units.
    assert not p.learned_std and math.isclose((p.init_std * cfg["env"]["max_command_speed"]) ** 2, 0.5)
    assert p.advantage == "paper" and p.lmbda == 1.0
    assert p.entropy_coef == 0.0 and math.isinf(p.max_grad_norm)


def test_fast_preset_is_default_and_valid() -> None:
    cfg = resolve_config(TrainArgs())
    assert cfg["preset"] == str(PRESET_DIR / "fast.toml")
    p = PPOConfig.from_dict(cfg["ppo"])
    # 200-step batches cut the 400-step episodes (bootstrapped: tests/test_batch_cut.py); 100 did not learn
    # (train/README.md), so a batch must still hold at least half an episode
    assert 2 * p.steps_per_env >= cfg["env"]["max_episode_steps"]


def test_num_envs_override_keeps_steps_per_env() -> None:
    base = PPOConfig.from_dict(resolve_config(TrainArgs())["ppo"])
    p = PPOConfig.from_dict(resolve_config(TrainArgs(num_envs=8))["ppo"])
    assert p.num_envs == 8 and p.steps_per_env == base.steps_per_env and p.minibatches == base.minibatches


def test_frames_after_solve_override_replaces_the_presets() -> None:
    assert resolve_config(TrainArgs())["ppo"]["frames_after_solve"] == 3_000_000  # train/fast.toml
    assert resolve_config(TrainArgs(frames_after_solve=0))["ppo"]["frames_after_solve"] == 0
    assert resolve_config(TrainArgs(frames_after_solve=6_000_000))["ppo"]["frames_after_solve"] == 6_000_000


@pytest.mark.parametrize(("field", "value"), [("frames_per_batch", 100), ("minibatch_size", 7), ("advantage", "td"),
                                              ("gamma", 1.5), ("max_grad_norm", 0.0), ("hidden", ()),
                                              ("obs_std_floor", 0.0)])
def test_ppo_config_rejects_bad_values(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        PPOConfig.from_dict({"num_envs": 64, field: value} if field != "frames_per_batch" else {field: value})


@pytest.mark.parametrize("preset", sorted(p.name for p in PRESET_DIR.glob("*.toml")))
def test_every_shipped_preset_resolves(preset: str) -> None:
    """Each preset under train/ parses into valid configs (PPO, env, world, imitation)."""
    cfg = resolve_config(TrainArgs(preset_file=PRESET_DIR / preset))
    PPOConfig.from_dict(cfg["ppo"])
    assert cfg["world_source"]["kind"] in ("default", "mixed")


def test_curriculum_preset_trains_and_bad_levels_are_refused(tmp_path: Path) -> None:
    world = '[world]\nstyles = ["random"]\ncount_min = 8\ncount_max = 16\nlevels = 3\n'
    good = tmp_path / "curriculum.toml"
    good.write_text(tiny_preset() + world)
    main(["--preset-file", str(good), "--run-dir", str(tmp_path / "ok"), "--no-progress"])
    with open(tmp_path / "ok" / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    counts = [float(r["world_cylinders"]) for r in rows if r["world_cylinders"] not in ("", "nan")]
    assert counts and all(8 <= c <= 16 for c in counts)
    bad = tmp_path / "bad.toml"
    bad.write_text(tiny_preset() + world.replace("levels = 3", "levels = 12"))
    with pytest.raises(ConfigError, match="levels"):
        main(["--preset-file", str(bad), "--run-dir", str(tmp_path / "no"), "--no-progress"])
    assert not (tmp_path / "no").exists()


def test_best_checkpoint_is_the_highest_success_then_the_fastest(tmp_path: Path) -> None:
    """best.pt holds the iteration with the highest evaluation success; at equal success the shorter time to
    goal wins, and a later iteration that only ties (success and time) does not replace it."""
    preset = tmp_path / "three.toml"
    preset.write_text(tiny_preset(epochs=1, total_frames=480, eval_episodes=4))
    run = tmp_path / "run"
    main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress"])
    rows = _rows(run)
    assert len(rows) == 3
    best_it, best = None, (-1.0, math.inf)
    for r in rows:
        t = float(r["eval_time_to_goal"])
        key = (float(r["eval_success"]), t if math.isfinite(t) else math.inf)
        if key[0] > best[0] or (key[0] == best[0] and key[1] < best[1]):
            best_it, best = int(r["iteration"]), key
    ck = load_checkpoint(run / "checkpoints" / "best.pt")
    assert ck["iteration"] == best_it + 1
    assert float(ck["history"]["best_success"]) == best[0]
    latest = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert latest["iteration"] == 3 and float(latest["history"]["best_success"]) == best[0]


def test_frames_after_solve_stops_the_run_that_long_past_the_solve(tmp_path: Path) -> None:
    """``frames_after_solve``: a run solved at its first evaluation (``solve_success = 0``: any success counts)
    stops that many frames past it, before total_frames; one never solved (``solve_success = 1``: the untrained
    policy flies no episode to the goal) trains the whole total_frames. Stopped after one iteration and resumed,
    the solved run ends where the uninterrupted one does: the checkpoint carries the solve."""
    budgets = {}
    for need in (0.0, 1.0):
        p = tmp_path / f"s{need}.toml"
        p.write_text(tiny_preset(total_frames=960) + f"frames_after_solve = 480\nsolve_success = {need}\n")
        budgets[need] = main(["--preset-file", str(p), "--run-dir", str(tmp_path / f"r{need}"), "--no-progress"])
    solved, unsolved = budgets[0.0], budgets[1.0]
    assert solved["solved_frames"] == 160 and solved["frames"] == 160 + 480 and solved["iterations"] == 4
    assert unsolved["solved_frames"] is None and unsolved["frames"] == 960
    split = tmp_path / "split"
    main(["--preset-file", str(tmp_path / "s0.0.toml"), "--run-dir", str(split), "--no-progress", "--stop-after", "1"])
    resumed = main(["--resume", str(split), "--no-progress"])
    assert resumed["frames"] == 640 and resumed["solved_frames"] == 160
    a, b = (load_checkpoint(r / "checkpoints" / "latest.pt") for r in (tmp_path / "r0.0", split))
    for k, v in a["actor"].items():
        assert torch.equal(v, b["actor"][k]), k
    # --frames-after-solve on a resume trains a run the rule stopped on (to the new budget), and 0 lifts the rule.
    longer = main(["--resume", str(split), "--no-progress", "--frames-after-solve", "640", "--total-frames", "1120"])
    assert longer["frames"] == 160 + 640 and longer["solved_frames"] == 160
    assert main(["--resume", str(split), "--no-progress", "--frames-after-solve", "0"])["frames"] == 1120


@pytest.mark.parametrize(("fields", "match"), [
    ({"frames_after_solve": -1}, "frames_after_solve: must be an integer >= 0"),
    ({"frames_after_solve": 1000, "eval_every": 0}, "frames_after_solve: needs evaluations"),
    ({"solve_success": 1.5}, "solve_success: must be in"),
])
def test_an_impossible_solve_extension_is_refused(fields: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        PPOConfig(**fields)


def test_print_config_resolves_a_variant_preset_and_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``--print-config``: the run config a variant (``base = "fast"`` + one key) trains, options applied; no run."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "v.toml").write_text('base = "fast"\n[ppo]\ngamma = 0.98\n')
    cfg = main(["--preset-file", "v.toml", "--print-config", "--seed", "3"])
    assert json.loads(capsys.readouterr().out) == cfg
    fast = resolve_config(TrainArgs(seed=3))
    assert cfg["ppo"]["gamma"] == 0.98 and cfg["ppo"]["seed"] == 3
    assert {**cfg["ppo"], "gamma": fast["ppo"]["gamma"]} == fast["ppo"] and cfg["env"] == fast["env"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.toml"]  # no runs/ directory
