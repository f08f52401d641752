"""World sources beyond one generator setting (MixedWorlds.ranges) and DAgger's dodge and clutter weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import weighted_dagger_round

from drone_nav.config import ConfigError
from drone_nav.config.expert import ImitationConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import NavCore
from drone_nav.envs.sources import MixedWorlds, world_source
from drone_nav.rl.imitation import dodge_weights

TABLE = {"kind": "mixed", "styles": ["random", "lattice"], "count_min": 10, "count_max": 20,
         "ranges": {"radius": [0.15, 0.5], "min_spacing": [0.6, 1.4]}}


def test_ranges_draw_each_episode_s_sizes_within_bounds() -> None:
    src = world_source(TABLE)
    assert isinstance(src, MixedWorlds) and src.ranges == (("radius", 0.15, 0.5), ("min_spacing", 0.6, 1.4))
    rng = np.random.default_rng(3)
    radii = [float(src.sample(rng).cylinders[0, 2]) for _ in range(40)]  # one radius per world
    assert min(radii) >= 0.15 and max(radii) <= 0.5
    assert max(radii) - min(radii) > 0.2  # drawn per episode, not fixed


def test_no_ranges_keeps_the_base_setting_and_its_draws() -> None:
    plain = world_source({k: v for k, v in TABLE.items() if k != "ranges"})
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    w0 = plain.sample(a)
    assert np.all(w0.cylinders[:, 2] == WorldConfig().radius)
    assert np.array_equal(w0.cylinders, plain.sample(b).cylinders)  # same rng, same world


@pytest.mark.parametrize(("ranges", "match"), [({"radius_max": [0.1, 0.2]}, "not a float field"),
                                                ({"radius": [0.5, 0.2]}, "low <= high"),
                                                ({"style": [0.0, 1.0]}, "not a float field"),
                                                ({"radius": [-0.1, 0.2]}, "radius")])
def test_bad_ranges_are_refused_naming_the_field(ranges: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        world_source({**TABLE, "ranges": ranges})


def test_ranged_worlds_fit_the_env_s_cylinder_slots() -> None:
    src = world_source({**TABLE, "styles": ["random", "corridor", "gaps", "lattice", "cluster", "two_clusters"],
                        "count_min": 30, "count_max": 40,
                        "ranges": {"radius": [0.15, 0.5], "gap_width": [1.0, 1.6], "lattice_jitter": [0.0, 0.6]}})
    core = NavCore(src, 4, seed=1)
    for _ in range(10):
        core.reset()
        assert np.all(core.n_cylinders <= src.max_cylinders)


def test_dodge_weights_grow_as_the_teacher_turns_from_the_goal() -> None:
    obs = torch.tensor([[3.0, 4.0, 0, 0]] * 4)  # goal ahead along (0.6, 0.8)
    act = torch.tensor([[0.6, 0.8], [-0.8, 0.6], [-0.6, -0.8], [0.0, 0.0]])  # straight, 90 deg, reverse, hover
    w = dodge_weights(obs, act, 3.0)
    assert torch.allclose(w, torch.tensor([1.0, 2.5, 4.0, 2.5]), atol=1e-5)
    assert torch.all(dodge_weights(obs, act, 0.0) == 1.0)
    with pytest.raises(ConfigError, match="dodge_weight"):
        ImitationConfig(dodge_weight=-1.0)


def test_dagger_weighs_up_the_labels_taken_close_to_a_cylinder(monkeypatch: pytest.MonkeyPatch) -> None:
    """ImitationConfig.clutter_weight: every label fitted carries 1 + w * max(0, 1 - clearance / clutter_gap),
    clearance the drone's footprint-to-surface distance to the nearest cylinder when the label was taken; the
    round logs the share within clutter_gap."""
    from drone_nav.world import World

    for bad in ({"clutter_weight": -1.0}, {"clutter_gap": 0.0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            ImitationConfig(**bad)
    clear: list[np.ndarray] = []
    clearance = NavCore.clearance

    def spy_clear(self: NavCore) -> np.ndarray:
        clear.append(clearance(self))
        return clear[-1]

    monkeypatch.setattr(NavCore, "clearance", spy_clear)
    # A row of posts across the diagonal the teacher flies: it threads the 1.2 m gaps, close to the posts.
    posts = np.array([[x, 8.0 - x, 0.15, 3.0] for x in np.arange(0.0, 8.1, 1.2)])
    world = World(name="posts", bounds=np.array([-5.0, -5.0, 15.0, 15.0]), start=np.array([0.0, 0.0, 1.0]),
                  goal=np.array([10.0, 10.0, 1.0]), goal_radius=0.5, cylinders=posts)
    weights, row = weighted_dagger_round(world, monkeypatch, clutter_weight=3.0, clutter_gap=0.8)
    assert weights is not None and weights.shape == (400,) and len(clear) == 100
    gaps = np.concatenate(clear)
    expect = 1.0 + 3.0 * np.clip(1.0 - gaps / 0.8, 0.0, 1.0)
    np.testing.assert_allclose(weights.numpy(), expect, rtol=1e-6)
    near = float(np.mean(gaps < 0.8))
    assert 0.0 < near < 1.0 and row["near_clutter"] == pytest.approx(near)
    assert float(weights.max()) > 2.0  # some labels well inside the gap, not only at its edge
