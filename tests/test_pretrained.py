"""The policies shipped in assets/policies: found by name, loaded by today's code, and still flying worlds they
never trained on (a change to the observation, the controller or the checkpoint layout that breaks them turns
these red)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from drone_nav.eval import main as eval_main
from drone_nav.rl.checkpoint import PRETRAINED, CheckpointError, load_checkpoint, pretrained_dir, resolve_checkpoint

ROOT = Path(__file__).resolve().parents[1]


def test_every_shipped_policy_is_a_checkpoint_and_its_readme_says_how_it_was_made() -> None:
    readme = (pretrained_dir() / "README.md").read_text()
    for name, file in PRETRAINED.items():
        state = load_checkpoint(name)
        assert resolve_checkpoint(name) == pretrained_dir() / file
        assert f"`{file}`" in readme and f"--checkpoint {name}" in readme
        # the README's commands are the ones that made it: the checkpoint's own seed
        assert f"--seed {state['config']['ppo']['seed']}" in readme
    shipped = {p.name for p in pretrained_dir().glob("*.pt")}
    assert shipped == set(PRETRAINED.values()), "a .pt in assets/policies that PRETRAINED does not name (or missing)"


def test_a_file_of_that_name_comes_before_the_shipped_policy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "generalist").write_bytes(b"not a checkpoint")
    assert resolve_checkpoint("generalist") == Path("generalist")
    with pytest.raises(CheckpointError, match="generalist is corrupt"):
        load_checkpoint("generalist")


def test_a_missing_checkpoint_names_the_shipped_policies(tmp_path: Path) -> None:
    names = "generalist, generalist-2, generalist-3"
    with pytest.raises(CheckpointError, match=re.escape(f"no such file (or name a shipped policy: {names})")):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint("generalists")  # near a name is not a name


ENSEMBLE = ["generalist", "--ensemble", "generalist-2", "generalist-3"]
"""The three shipped seeds flown as one (measured: all six paper worlds, eleven of the twelve hand-made; `generalist`
alone: six and ten)."""


@pytest.mark.parametrize(("pilot", "suite", "at_least"), [
    (["generalist"], "paper", 5), (["generalist"], "handmade", 8), (ENSEMBLE, "paper", 5), (ENSEMBLE, "handmade", 10)])
def test_the_shipped_generalists_fly_worlds_they_never_trained_on(pilot: list[str], suite: str, at_least: int) -> None:
    doc = eval_main(["--checkpoint", *pilot, "--suite", str(ROOT / "eval" / "suites" / suite), "--episodes", "1"])
    worlds = doc["pilots"]["policy"]["worlds"]
    arrived = [w["name"] for w in worlds if w["success_rate"] == 1.0]
    assert len(arrived) >= at_least, f"{' '.join(pilot)} arrived in {arrived} only, of {len(worlds)} {suite}"


def test_the_safety_shield_flies_the_shipped_generalist_past_movers(tmp_path: Path) -> None:
    """Every other held-out world among 4 movers at 2 m/s, one episode each: measured 10 of 18 arrivals unshielded,
    16 of 18 shielded (train/README.md, "The safety shield": 69.2 % against 95.7 % over the whole protocol)."""
    suite = tmp_path / "suite"
    suite.mkdir()
    for world in sorted((ROOT / "eval" / "suites" / "heldout").glob("*.json"))[::2]:
        (suite / world.name).symlink_to(world)
    argv = ["--checkpoint", "generalist", "--suite", str(suite), "--episodes", "1", "--moving", "4",
            "--moving-speed", "2"]
    plain, shielded = eval_main(argv), eval_main([*argv, "--shield"])
    arrived = [sum(w["success_rate"] == 1.0 for w in d["worlds"]) for d in (plain, shielded)]
    assert arrived[1] >= 15 and arrived[1] >= arrived[0] + 4, f"arrived unshielded / shielded: {arrived} of 18"
