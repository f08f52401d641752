"""Presets are parsed in one place (drone_nav/config/preset.py): every shipped preset loads into typed configs,
and a wrong key anywhere is refused naming the table's class and the key, before anything is built."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from drone_nav.config import ConfigError, ControllerConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import PRESET_DIR, load_preset, mixed_world_parts
from drone_nav.envs.sources import MixedWorlds, world_source

PRESETS = sorted(PRESET_DIR.glob("*.toml"))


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


def test_a_preset_builds_on_a_shipped_one_key_by_key(tmp_path: Path) -> None:
    """``base = "fast"``: the variant is the one line that changes; nested tables merge key by key."""
    fast = load_preset(PRESET_DIR / "fast.toml")
    path = tmp_path / "g98.toml"
    path.write_text('base = "fast"\n[ppo]\ngamma = 0.98\n[env.reward]\ncollide = 5.0\n')
    preset = load_preset(path)
    assert preset.bases == (PRESET_DIR / "fast.toml",)
    assert preset.ppo.gamma == 0.98 and fast.ppo.gamma != 0.98
    assert {**preset.ppo.to_dict(), "gamma": fast.ppo.gamma} == fast.ppo.to_dict()
    assert preset.env.reward.collide == 5.0 and preset.env.reward.arrive == fast.env.reward.arrive
    assert dataclasses.replace(preset.env, reward=fast.env.reward) == fast.env  # n_rays, spread starts ... kept
    assert preset.description == fast.description


def test_bases_chain_relative_to_each_file_and_arrays_replace(tmp_path: Path) -> None:
    (tmp_path / "a.toml").write_text('description = "a"\n[ppo]\nlr = 3e-4\nhidden = [64, 64]\n[env]\nn_rays = 8\n'
                                     'obs_mode = "ranger"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n[ppo]\nhidden = [32]\n')
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.toml").write_text('base = "../b.toml"\ndescription = "c"\n[ppo]\nepochs = 3\n')
    preset = load_preset(tmp_path / "sub" / "c.toml")
    assert preset.ppo.lr == 3e-4 and preset.ppo.hidden == (32,) and preset.ppo.epochs == 3
    assert preset.env.n_rays == 8 and preset.description == "c"
    assert preset.bases == ((tmp_path / "b.toml").resolve(), (tmp_path / "a.toml").resolve())


def test_unset_drops_tables_and_keys_of_the_base(tmp_path: Path) -> None:
    wide = load_preset(PRESET_DIR / "generalist_wide.toml")
    tune = load_preset(PRESET_DIR / "generalist_wide_finetune.toml")
    assert wide.imitation is not None and tune.imitation is None  # unset = ["imitation"]
    assert tune.ppo.anchor_coef == 5.0 and tune.ppo.total_frames == 2_048_000
    assert {**tune.ppo.to_dict(), "anchor_coef": wide.ppo.anchor_coef,
            "total_frames": wide.ppo.total_frames} == wide.ppo.to_dict()
    assert tune.env == wide.env and tune.world is not None and wide.world is not None
    assert {**tune.world, "styles": wide.world["styles"]} == wide.world  # ranges, counts, levels inherited
    path = tmp_path / "back.toml"
    path.write_text(f'base = "{PRESET_DIR / "generalist_wide_finetune.toml"}"\nunset = ["ppo.anchor_coef"]\n')
    assert load_preset(path).ppo.anchor_coef == PPOConfig().anchor_coef


@pytest.mark.parametrize(("files", "owner", "field", "words"), [
    ({"p": 'base = "q.toml"\n', "q": 'base = "p.toml"\n'}, "preset", "base", "cycle"),
    ({"p": 'base = "p.toml"\n'}, "preset", "base", "cycle"),
    ({"p": 'base = "no_such_preset"\n'}, "preset", "base", "not found"),
    ({"p": 'base = "gone.toml"\n'}, "preset", "base", "not found"),
    ({"p": 'base = 3\n'}, "preset", "base", "name or a .toml path"),
    ({"p": 'base = "x/y"\n'}, "preset", "base", "neither"),
    ({"p": 'unset = ["imitation"]\n'}, "preset", "unset", "needs a base"),
    ({"p": 'base = "fast"\nunset = ["imitation"]\n'}, "preset", "unset", "'imitation' is not in"),
    ({"p": 'base = "fast"\nunset = ["ppo.gama"]\n'}, "preset", "unset", "'ppo.gama' is not in"),
    ({"p": 'base = "fast"\nunset = "ppo"\n'}, "preset", "unset", "list of dotted keys"),
    ({"p": 'base = "q.toml"\n', "q": "[ppo]\nepoch = 3\n"}, "PPOConfig", "epoch", "unknown field"),
    ({"p": 'base = "q.toml"\n', "q": "bogus = 1\n"}, "preset", None, "unknown top-level keys ['bogus']"),
    ({"p": 'base = "q.toml"\n', "q": "[ppo\n"}, "preset", None, "cannot read preset"),
])
def test_a_bad_base_is_refused_naming_it(files: dict[str, str], owner: str, field: str | None, words: str,
                                         tmp_path: Path) -> None:
    for name, text in files.items():
        (tmp_path / f"{name}.toml").write_text(text)
    with pytest.raises(ConfigError) as err:
        load_preset(tmp_path / "p.toml")
    assert err.value.owner == owner and words in str(err.value)
    if field is not None:
        assert err.value.field == field
