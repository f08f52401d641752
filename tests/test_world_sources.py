"""World sources beyond one generator setting (MixedWorlds.ranges) and DAgger's dodge weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch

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
