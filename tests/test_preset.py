"""Presets are parsed in one place (drone_nav/config/preset.py): every shipped preset loads into typed configs,
and a wrong key anywhere is refused naming the table's class and the key, before anything is built."""

from __future__ import annotations

from pathlib import Path

import pytest

from drone_nav.config import ConfigError, ControllerConfig
from drone_nav.config.preset import load_preset, mixed_world_parts
from drone_nav.envs.sources import MixedWorlds, world_source

PRESETS = sorted((Path(__file__).resolve().parent.parent / "train").glob("*.toml"))


@pytest.mark.parametrize("path", PRESETS, ids=[p.stem for p in PRESETS])
def test_every_shipped_preset_loads(path: Path) -> None:
    preset = load_preset(path)
    assert preset.ppo.num_envs >= 1 and preset.env.obs_dim >= 4 and preset.description
    if preset.world is not None:  # a mixed-world preset builds its source from the same table
        source = world_source({"kind": "mixed", **preset.world})
        assert isinstance(source, MixedWorlds) and source.styles


def test_controller_table_overrides_the_agile_defaults(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[controller]\nmax_tilt = 0.6\n")
    preset = load_preset(path)
    assert preset.controller.max_tilt == 0.6
    assert preset.controller.max_acc_xy == ControllerConfig().max_acc_xy  # the rest stays agile
    assert load_preset(tmp_path / "p.toml").imitation is None


@pytest.mark.parametrize(("text", "owner", "key"), [
    ("bogus = 1\n", "preset", None),
    ("[ppo]\nepoch = 3\n", "PPOConfig", "epoch"),
    ("[env]\nn_ray = 3\n", "EnvConfig", "n_ray"),
    ("[env.reward]\ncolide = 3.0\n", "RewardConfig", "colide"),
    ("[env.randomization]\nmas = 0.1\n", "RandomizationConfig", "mas"),
    ("[world]\nstyles = ['random']\ncount = 5\nradius_mx = 1.0\n", "WorldConfig", "radius_mx"),
    ("[imitation]\niteration = 3\n", "ImitationConfig", "iteration"),
    ("[imitation.expert]\nspeeed = 3.0\n", "ExpertConfig", "speeed"),
    ("[controller]\nmax_tlt = 0.5\n", "ControllerConfig", "max_tlt"),
])
def test_a_wrong_key_is_refused_naming_it(text: str, owner: str, key: str | None, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_preset(path)
    assert err.value.owner == owner
    if key is not None:
        assert err.value.field == key


def test_world_table_splits_into_the_mix_and_a_world_config() -> None:
    base, mix = mixed_world_parts({"kind": "mixed", "styles": ["gaps"], "count_max": 9, "bounds": [-3, -3, 20, 20],
                                   "moving": 2})
    assert mix == {"styles": ["gaps"], "count_max": 9}
    assert base.bounds == (-3, -3, 20, 20) and base.moving == 2


def test_expert_guard_scales_come_back_the_same_from_toml_and_from_a_run_config(tmp_path: Path) -> None:
    """An array in the preset (and in config.json, where a resumed run reads it) is the ExpertConfig's tuple."""
    import dataclasses
    import json

    from drone_nav.config.preset import imitation_configs

    path = tmp_path / "p.toml"
    path.write_text("[imitation]\niterations = 2\n[imitation.expert]\nguard_horizon = 1.0\nguard_scales = [1.0, 0.5]\n")
    preset = load_preset(path)
    assert preset.imitation is not None
    icfg, ecfg = preset.imitation
    assert ecfg.guard_scales == (1.0, 0.5) and ecfg.guard_horizon == 1.0
    stored = json.loads(json.dumps({**dataclasses.asdict(icfg), "expert": dataclasses.asdict(ecfg)}))
    assert imitation_configs(stored) == (icfg, ecfg)
