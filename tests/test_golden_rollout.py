"""Fixed-seed rollouts of NavCore match the arrays recorded from the code before the issue-16 speed-ups.

The hot path (NavCore.step/observe, task.*, the MJCF) was optimised for speed only; this test fails if any
observation, reward term or outcome code of four fixed-seed rollouts (paper and ranger observations, a
fixed and a generated-world source, moving cylinders) drifts from the recorded values.

Re-record (only when a behaviour change is intended, and say so in the commit):
    PYTHONPATH=. python tests/test_golden_rollout.py --record
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from drone_nav.config.env import EnvConfig
from drone_nav.config.world import WorldConfig
from drone_nav.envs.core import GeneratedWorlds, NavCore
from drone_nav.world import default_world

DATA = Path(__file__).resolve().parent / "data" / "golden_rollout.npz"
STEPS = 120
CASES = ("paper_fixed", "ranger_generated", "ranger_movers_history", "paper_proximity")


def _core(case: str) -> NavCore:
    if case == "paper_fixed":
        return NavCore(default_world(), 3, env_cfg=EnvConfig(max_episode_steps=60), seed=7)
    if case == "ranger_generated":
        return NavCore(GeneratedWorlds(WorldConfig(count=20)), 3, env_cfg=EnvConfig(obs_mode="ranger"), seed=3)
    if case == "ranger_movers_history":
        cfg = EnvConfig(obs_mode="ranger", ray_history=2, history_stride=2, ray_inflate=0.1)
        return NavCore(GeneratedWorlds(WorldConfig(count=15, moving=3, moving_speed=1.0)), 2, env_cfg=cfg, seed=5)
    if case == "paper_proximity":
        from drone_nav.config.env import RewardConfig

        cfg = EnvConfig(reward=RewardConfig(proximity=0.5), max_episode_steps=50)
        return NavCore(default_world(), 2, env_cfg=cfg, seed=11)
    raise KeyError(case)


def rollout(case: str) -> dict[str, np.ndarray]:
    """Observations, rewards, weighted terms and codes of ``STEPS`` steps with seeded random actions
    (environments that end are reset, as a collector does)."""
    core = _core(case)
    rng = np.random.default_rng(1234)
    out: dict[str, list[np.ndarray]] = {"obs0": [core.reset()], "obs": [], "reward": [], "code": [], "reset_obs": []}
    for _ in range(STEPS):
        # Biased towards +x so that collisions and timeouts (with resets) happen within the rollout.
        a = np.clip(rng.normal([0.6, 0.0], 0.7, (core.nsim, 2)), -1.5, 1.5)
        obs, reward, terms, code = core.step(a)
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["code"].append(code)
        for name, v in terms.items():
            out.setdefault(f"term_{name}", []).append(v)
        done = np.flatnonzero(code != 0)
        out["reset_obs"].append(core.reset(done) if done.size else obs)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(DATA) as z:
        return dict(z)


@pytest.mark.parametrize("case", CASES)
def test_rollout_matches_recorded_arrays(case: str, golden: dict[str, np.ndarray]) -> None:
    now = rollout(case)
    keys = sorted(k[len(case) + 1:] for k in golden if k.startswith(case + "/"))
    assert keys == sorted(now), f"{case}: recorded {keys}, now {sorted(now)}"
    # Every outcome code exactly; continuous values to rounding: the one-body drone (issue 16) has the
    # multi-body drone's dynamics in exact arithmetic but rounds differently (float64 differences up to
    # ~2e-9 after 120 steps, i.e. a float32 observation may flip its last bit or two). A change of the
    # physics or the task shows as >= 1e-5 (omitting the drag wrench's centre-of-mass shift: 1e-5 in the
    # rewards, up to 7e-3 in the observations).
    np.testing.assert_array_equal(now["code"], golden[f"{case}/code"], err_msg=case)
    for k in keys:
        tol = 1e-6 if now[k].dtype == np.float32 else 1e-7
        np.testing.assert_allclose(now[k], golden[f"{case}/{k}"], rtol=tol, atol=tol, err_msg=f"{case}/{k}")


def test_recorded_rollouts_end_episodes() -> None:
    """The recording covers terminations and resets (arrivals or collisions), not only free flight."""
    with np.load(DATA) as z:
        for case in CASES:
            codes = z[f"{case}/code"]
            assert (codes != 0).any(), case


def _record() -> None:
    arrays = {f"{case}/{k}": v for case in CASES for k, v in rollout(case).items()}
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    for case in CASES:
        print(case, "codes:", np.unique(arrays[f"{case}/code"], return_counts=True))


if __name__ == "__main__":
    if "--record" in sys.argv:
        _record()
    else:
        print(__doc__)
