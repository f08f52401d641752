"""The training CLI refuses what it cannot do, before building anything, in one line naming the flag (exit 2)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch
from conftest import one_line_refusal, tiny_preset

from drone_nav.rl.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from drone_nav.train import cli, main
from drone_nav.usage import UsageError


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(tiny_preset(epochs=1, total_frames=160, eval_episodes=2))
    return p


def _cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """Run the console entry point; returns its one-line stderr (and checks the exit status is 2)."""
    monkeypatch.setattr(sys, "argv", ["drone-nav-train", *argv])
    return one_line_refusal(capsys, cli, "drone_nav.train")


def test_existing_run_dir_is_refused_and_left_untouched(tiny: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    main(["--preset-file", str(tiny), "--run-dir", str(run), "--no-progress"])
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    err = _cli(monkeypatch, capsys, "--preset-file", str(tiny), "--run-dir", str(run), "--no-progress")
    assert "--run-dir" in err and f"--resume {run}" in err
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    # Any stray file makes a directory "not empty"; an empty directory is fine to use.
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="--run-dir"):
        main(["--preset-file", str(tiny), "--run-dir", str(tmp_path / "other"), "--no-progress"])
    (tmp_path / "empty").mkdir()
    main(["--preset-file", str(tiny), "--run-dir", str(tmp_path / "empty"), "--no-progress"])
    assert (tmp_path / "empty" / "checkpoints" / "latest.pt").is_file()


def test_run_dir_that_is_a_file_is_refused_before_training(tiny: Path, tmp_path: Path) -> None:
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(UsageError, match=r"--run-dir: .*not a directory"):
        main(["--preset-file", str(tiny), "--run-dir", str(f), "--no-progress"])
    with pytest.raises(UsageError, match="--run-dir: cannot create"):
        main(["--preset-file", str(tiny), "--run-dir", str(f / "sub"), "--no-progress"])


@pytest.mark.parametrize(("argv", "flag"), [
    (["--stop-after", "0"], "--stop-after"),
    (["--frames-after-solve", "-1"], "--frames-after-solve"),
    (["--target-success", "5"], "--target-success"),
    (["--target-success", "0"], "--target-success"),
    (["--world-style", "lattice", "--world-file", "x.txt"], "--world-style"),
    (["--world-style", "spiral"], "--world-style"),
    (["--world-file", "/no/such/world.txt"], "--world-file"),
])
def test_bad_options_are_one_line_naming_the_flag(argv: list[str], flag: str, tiny: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    err = _cli(monkeypatch, capsys, "--preset-file", str(tiny), "--run-dir", str(run), "--no-progress", *argv)
    assert f"error: {flag}:" in err
    assert not run.exists()


def test_flags_that_a_resume_cannot_apply_are_refused(tiny: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    main(["--preset-file", str(tiny), "--run-dir", str(run), "--no-progress", "--stop-after", "1"])
    for argv, flag in ((["--num-envs", "8"], "--num-envs"), (["--obs-mode", "ranger"], "--obs-mode"),
                       (["--world-style", "gaps"], "--world-style"), (["--seed", "3"], "--seed"),
                       (["--preset", "paper"], "--preset")):
        with pytest.raises(UsageError, match=f"^{flag}: cannot change a resumed run"):
            main(["--resume", str(run), "--no-progress", *argv])
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["iteration"] == 1  # untouched
    with pytest.raises(UsageError, match=r"--resume: .* no checkpoints/latest\.pt"):
        main(["--resume", str(tmp_path / "nowhere"), "--no-progress"])
    # What a resume can change is accepted: --total-frames extends the budget.
    main(["--resume", str(run), "--no-progress", "--total-frames", "320"])
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["frames"] == 320


def _wall(path: Path) -> Path:
    """A text world whose row of posts spans the arena between start and goal: no path for any drone."""
    rows = [f"{x / 2:.1f}, 5" for x in range(-4, 29)]
    path.write_text("# @bounds -2, -2, 14, 14\n" + "\n".join(rows) + "\n")
    return path


def test_unsolvable_world_is_refused_unless_allowed(tiny: Path, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    wall = _wall(tmp_path / "wall.txt")
    run = tmp_path / "run"
    err = _cli(monkeypatch, capsys, "--preset-file", str(tiny), "--run-dir", str(run), "--world-file", str(wall))
    assert "--world-file: world 'wall' has no collision-free path" in err and "--allow-unsolvable" in err
    assert not run.exists()
    summary = main(["--preset-file", str(tiny), "--run-dir", str(run), "--world-file", str(wall),
                    "--allow-unsolvable", "--no-progress"])
    assert summary["iterations"] == 1 and summary["best_success"] == 0.0


def test_hand_edited_checkpoint_gives_the_checkpoint_error(tiny: Path, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    main(["--preset-file", str(tiny), "--run-dir", str(run), "--no-progress"])
    latest = run / "checkpoints" / "latest.pt"
    good = load_checkpoint(latest)
    # A weight of the wrong size: the networks no longer fit the config.
    key = next(k for k in good["actor"] if k.endswith("weight"))
    bad = dict(good, actor={**good["actor"], key: torch.zeros(3, 3)})
    save_checkpoint(latest, bad)
    err = _cli(monkeypatch, capsys, "--resume", str(run), "--no-progress", "--total-frames", "320")
    assert f"checkpoint {latest} does not fit" in err and "size mismatch" in err
    # A config without its env table.
    config = {k: v for k, v in good["config"].items() if k != "env"}
    save_checkpoint(latest, dict(good, config=config))
    with pytest.raises(CheckpointError, match=r"config lacks the \['env'\] tables"):
        load_checkpoint(latest)


def test_world_style_beyond_the_figure_trains(tiny: Path, tmp_path: Path) -> None:
    """``--world-style structures`` (beyond Figure 2) is accepted and the run trains on a world of that style."""
    run = tmp_path / "run"
    main(["--preset-file", str(tiny), "--run-dir", str(run), "--no-progress", "--stop-after", "1",
          "--world-style", "structures"])
    source = json.loads((run / "config.json").read_text())["world_source"]
    assert (source["kind"], source["style"]) == ("style", "structures")
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["iteration"] == 1
