"""eval/imitation_gap.py: the student's command error against its teacher along its own flights, by mover gap."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import eval_script, tiny_dagger_student

from drone_nav.config.preset import imitation_configs
from drone_nav.expert import ExpertPilot
from drone_nav.world import World


def _gap():
    return eval_script("imitation_gap")


class _Hover:
    command = (0.0, 0.0)

    def reset(self, core: object, ids: np.ndarray) -> None:
        pass

    def __call__(self, core: object, obs: np.ndarray) -> np.ndarray:
        return np.tile(self.command, (len(obs), 1))


class _East(_Hover):
    command = (0.5, 0.0)


@pytest.fixture(scope="module")
def student(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_dagger_student(tmp_path_factory.mktemp("gap"))


def _world(movers: list[tuple[float, ...]]) -> World:
    return World(name="gap", bounds=np.array([-5.0, -5.0, 15.0, 15.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([6.0, 6.0, 1.0]), goal_radius=0.5, cylinders=np.array([[3.0, 2.0, 0.4, 3.0]]),
                 movers=np.array(movers, dtype=float).reshape(-1, 6))


def test_bands_outcomes_and_the_teacher_as_its_own_student(student: dict) -> None:
    gap = _gap()
    crossing = _world([(2.0, 2.0, 0.4, 3.0, -1.0, 1.0), (4.0, 4.0, 0.4, 3.0, -1.5, -1.5)])
    r = gap.imitation_gap(student, [crossing], 3, 0)
    assert r["episodes"] == 3 and sum(r["outcomes"].values()) == 3
    assert sum(b["share"] for b in r["bands"]) == pytest.approx(1.0)
    assert sum(b["steps"] for b in r["bands"][:-1]) > 0  # the movers came within 2 m
    same = gap.imitation_gap(student, [crossing], 3, 0, student=ExpertPilot(imitation_configs(
        student["config"]["imitation"])[1]))
    assert all(b["rms_command_error_mps"] in (None, 0.0) for b in same["bands"])  # the teacher against itself
    assert same["outcomes"]["arrived"] == 3, same["outcomes"]
    # a hovering "student" errs by the teacher's whole command (m/s), in the far band of a world without movers
    still = gap.imitation_gap(student, [_world([])], 2, 0, student=_Hover())
    assert [b["steps"] for b in still["bands"][:-1]] == [0, 0, 0, 0]
    assert still["outcomes"]["timeout"] == 2
    assert 2.0 < still["bands"][-1]["rms_command_error_mps"] <= 5.0 * np.sqrt(2) + 1e-9  # the teacher's 5 m/s


def test_by_clearance_bands_the_steps_by_the_nearest_cylinder_of_any_kind(student: dict) -> None:
    gap = _gap()
    post = _world([]).replace(cylinders=np.array([[2.5, 0.0, 0.4, 3.0]]))  # a post 2.5 m east of the start
    by_mover = gap.imitation_gap(student, [post], 2, 0, student=_East())
    assert [b["steps"] for b in by_mover["bands"][:-1]] == [0, 0, 0, 0]  # no movers: all in the far band
    near = gap.imitation_gap(student, [post], 2, 0, student=_East(), by="clearance")
    assert near["by"] == "clearance" and near["outcomes"] == by_mover["outcomes"]
    steps = [b["steps"] for b in near["bands"]]
    assert sum(steps) == sum(b["steps"] for b in by_mover["bands"])  # the same steps, banded otherwise
    assert all(s > 0 for s in steps[:4])  # flying east into it, the drone passes through every band to contact
    with pytest.raises(ValueError, match="--by"):
        gap.imitation_gap(student, [post], 1, 0, by="wall")


def test_collisions_are_told_apart_by_what_the_drone_ran_into(student: dict) -> None:
    gap = _gap()
    head_on = _world([(4.0, 0.0, 0.4, 3.0, -3.0, 0.0)])  # a mover flying at the hovering drone
    assert gap.imitation_gap(student, [head_on], 2, 0, student=_Hover())["outcomes"]["collided_mover"] == 2
    post = _world([(8.0, 12.0, 0.4, 3.0, 0.5, 0.0)]).replace(cylinders=np.array([[2.5, 0.0, 0.4, 3.0]]))
    out = gap.imitation_gap(student, [post], 2, 0, student=_East())["outcomes"]  # east into the post at (2.5, 0)
    assert out["collided_static"] == 2 and out["collided_mover"] == 0


def test_a_checkpoint_without_a_teacher_is_refused(student: dict) -> None:
    gap = _gap()
    bare = {**student, "config": {**student["config"], "imitation": None}}
    with pytest.raises(ValueError, match="imitation"):
        gap.imitation_gap(bare, [_world([])], 1, 0)
