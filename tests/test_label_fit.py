"""eval/label_fit.py: fresh networks fitted to a DAgger student's labels, scored on held-out drones' labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import eval_script, tiny_dagger_student

from drone_nav.rl.policy import PolicyPilot


@pytest.fixture(scope="module")
def student(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_dagger_student(tmp_path_factory.mktemp("fit"))


def test_labels_split_by_drone_scored_as_the_student_flies_and_fitted(student: dict) -> None:
    fit = eval_script("label_fit")
    data = fit.collect(student, 30, 5, movers=2, seed=1)
    assert len(data["act"]) == 150 and np.isfinite(data["mover_gap"]).any()
    rows = fit.fit_networks(student, data, [(16,)], mirror=True, fit_steps=300, minibatch=64, lr=3e-3)
    assert [(r["network"], r["mirror"]) for r in rows] == [("checkpoint", None), ("16", False), ("16", True)]
    own = rows[0]
    assert own["train"]["labels"] == 120 and own["held_out"]["labels"] == 30  # drone 4 of 0..4 held out
    pilot = PolicyPilot.from_state(student)  # the checkpoint's row is its own deterministic commands' error
    held = data["drone"] == 4
    mse = float(np.mean((pilot.act(data["obs"][held]) - data["act"][held]) ** 2))
    assert own["held_out"]["mse"] == pytest.approx(mse, rel=1e-4)
    assert rows[1]["train"]["mse"] < 0.5 * own["train"]["mse"]  # 300 steps fit far closer than the 5-step student
    assert rows[1]["train"]["mse"] != rows[2]["train"]["mse"]  # the mirror changes what is fitted


def test_cli_refuses_a_missing_checkpoint_and_bad_sizes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = eval_script("label_fit")
    with pytest.raises(SystemExit):
        fit.main(["--checkpoint", str(tmp_path / "missing.pt")])
    with pytest.raises(SystemExit):
        fit.main(["--checkpoint", "x.pt", "--hidden", "256x0"])
    assert "at least 1 unit" in capsys.readouterr().err


def test_a_student_without_a_teacher_is_refused(student: dict) -> None:
    fit = eval_script("label_fit")
    with pytest.raises(ValueError, match="no \\[imitation\\] table"):
        fit.collect({**student, "config": {**student["config"], "imitation": None}}, 2, 2)


def test_a_mixture_density_network_is_scored_by_its_likeliest_and_its_nearest_component(student: dict) -> None:
    fit = eval_script("label_fit")
    data = fit.collect(student, 30, 5, movers=2, seed=1)
    rows = fit.fit_networks(student, data, [(16,)], fit_steps=200, minibatch=64, lr=3e-3, mixtures=(3,))
    mdn = rows[-1]
    assert mdn["network"] == "16 mdn3" and mdn["components"] == 3
    for part in ("train", "held_out"):  # the likeliest component is one of those the nearest is chosen from
        assert mdn[part]["best_component_mse"] <= mdn[part]["mse"] + 1e-9
    assert mdn["train"]["mse"] < 0.5 * rows[0]["train"]["mse"]  # it fits, as the squared-error network does
