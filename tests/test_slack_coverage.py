"""eval/slack_coverage.py: a suite world's widest-way slack against a preset's training worlds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import eval_script, post_wall

from drone_nav.world import World
from drone_nav.world.files import save_world


def _cov():
    return eval_script("slack_coverage")


def _fence(gap_centre_spacing: float) -> World:
    """Posts of radius 0.25 m across the arena at x = 5, one gap centred on the way (0.4 m pitch elsewhere)."""
    half = 0.5 * gap_centre_spacing
    ys = np.r_[np.arange(half, 14.3, 0.4), -np.arange(half, 2.3, 0.4)]
    ys = ys[(ys > -2.0) & (ys < 14.0)]
    return World(name=f"fence-{gap_centre_spacing:g}", bounds=np.array([-2.0, -2.0, 14.0, 14.0]),
                 start=np.array([0.0, 0.0, 1.0]), goal=np.array([10.0, 0.0, 1.0]), goal_radius=0.5,
                 cylinders=np.array([[5.0, y, 0.25, 3.0] for y in ys]))


def _chicane() -> World:
    """Two touching-post walls from opposite arena walls; the goal east of the second's open west end: the way runs
    west between them, away from the goal, for several metres."""
    return World(name="chicane", bounds=np.array([-2.0, -2.0, 14.0, 14.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5,
                 cylinders=np.concatenate([post_wall(3.0, -1.75, 8.0), post_wall(6.0, 6.0, 13.75)]))


def _preset(path: Path, radius: str, style: str = "random", count: int = 60) -> Path:
    path.write_text(f"""control_period = 0.02
[world]
styles = ["{style}"]
count_min = {count}
count_max = {count}
[world.ranges]
radius = {radius}
""")
    return path


def test_coverage_counts_training_worlds_as_tight_or_tighter() -> None:
    cov = _cov()
    train = np.array([0.1, 0.2, 0.2, 0.5])
    assert cov.coverage(train, 0.05) == 0.0
    assert cov.coverage(train, 0.2) == 0.75
    assert cov.coverage(train, 1.0) == 1.0


def test_report_sets_a_tight_fence_against_open_and_dense_training(tmp_path: Path) -> None:
    """A 1.5 m centre gap (1.0 m free, 0.14 m a side) is tighter than every world of thin sparse posts, and
    within reach of dense fat ones; an open world (no posts) is covered by every training world."""
    suite = tmp_path / "suite"
    suite.mkdir()
    save_world(_fence(1.5), suite / "fence.json")
    save_world(World(name="open", bounds=np.array([-2.0, -2.0, 14.0, 14.0]), start=np.array([0.0, 0.0, 1.0]),
                     goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5, cylinders=np.zeros((0, 4))),
               suite / "open.json")
    thin = _preset(tmp_path / "thin.toml", "[0.05, 0.05]")
    fat = _preset(tmp_path / "fat.toml", "[0.35, 0.45]")
    doc = _cov().report([thin, fat], [str(suite)], n=6, seed=0)
    worlds = {w["name"]: w for w in doc["worlds"]}
    assert worlds["fence-1.5"]["slack_m"] == pytest.approx(0.5 - 0.3555, abs=0.03)  # 1.0 m free
    assert worlds["open"]["slack_m"] == 1.0
    thin_q = doc["presets"][str(thin)]["quantiles_m"]
    fat_q = doc["presets"][str(fat)]["quantiles_m"]
    assert thin_q["0.05"] > 0.5 > fat_q["0.5"]  # 60 posts: 0.1 m across leave wide ways, 0.8 m across do not
    assert worlds["fence-1.5"]["coverage"][str(thin)] == 0.0
    assert worlds["fence-1.5"]["coverage"][str(fat)] > 0.0
    assert worlds["open"]["coverage"] == {str(thin): 1.0, str(fat): 1.0}


def test_way_back_coverage_needs_training_worlds_that_turn_back(tmp_path: Path) -> None:
    """A chicane's way back is covered only by training worlds with as long a one: none among random posts, some
    among switchbacks; a world without a way back has no such coverage (None)."""
    suite = tmp_path / "suite"
    suite.mkdir()
    save_world(_chicane(), suite / "chicane.json")
    save_world(_fence(1.5), suite / "fence.json")
    posts = _preset(tmp_path / "posts.toml", "[0.25, 0.25]", count=34)
    zigzag = _preset(tmp_path / "zigzag.toml", "[0.25, 0.25]", style="switchbacks", count=40)
    doc = _cov().report([posts, zigzag], [str(suite)], n=12, seed=0)
    worlds = {w["name"]: w for w in doc["worlds"]}
    assert 0.5 < worlds["chicane"]["way_back_m"] < 5.0  # 1.02 m
    assert worlds["chicane"]["back_coverage"][str(posts)] == 0.0
    assert worlds["chicane"]["back_coverage"][str(zigzag)] > 0.0
    assert worlds["fence-1.5"]["way_back_m"] == 0.0
    assert worlds["fence-1.5"]["back_coverage"] == {str(posts): None, str(zigzag): None}
    assert doc["presets"][str(posts)]["share_back_over"]["0.5"] == 0.0
    assert doc["presets"][str(zigzag)]["share_back_over"]["0.5"] > 0.0


def test_cli_prints_the_table_and_writes_json_or_refuses_a_preset_without_worlds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cov = _cov()
    suite = tmp_path / "suite"
    suite.mkdir()
    save_world(_fence(1.5), suite / "fence.json")
    out = tmp_path / "cov.json"
    cov.main(["--preset", str(_preset(tmp_path / "p.toml", "[0.05, 0.05]")), "--suite", str(suite),
              "--worlds", "2", "--json", str(out)])
    text = capsys.readouterr().out
    assert "fence-1.5" in text and "slack capped at 1 m" in text
    row = json.loads(out.read_text())["worlds"][0]
    assert row["name"] == "fence-1.5" and row["slack_m"] == pytest.approx(0.1445, abs=0.03)
    bare = tmp_path / "bare.toml"
    bare.write_text("control_period = 0.02\n")
    with pytest.raises(SystemExit):
        cov.main(["--preset", str(bare), "--suite", str(suite)])
    assert "has no [world] table" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cov.main(["--preset", str(tmp_path / "missing.toml"), "--suite", str(suite)])
    assert "missing.toml" in capsys.readouterr().err
