"""Domain randomisation, latency, noise and asynchronous sensors (EnvConfig.randomization)."""

from __future__ import annotations

import numpy as np
import pytest

from drone_nav.config import ConfigError
from drone_nav.config.env import EnvConfig, RandomizationConfig
from drone_nav.envs.core import NavCore
from drone_nav.world import World, default_world

EMPTY = World(name="empty", bounds=np.array([-30.0, -30.0, 30.0, 30.0]), start=np.array([0.0, 0.0, 1.0]),
              goal=np.array([25.0, 25.0, 1.0]), goal_radius=0.5)


def _actions(n: int, steps: int) -> np.ndarray:
    return np.random.default_rng(1).uniform(-0.4, 0.4, (steps, n, 2))


def test_observation_latency_delays_by_whole_periods() -> None:
    cfg = EnvConfig(start_noise=0.0, randomization=RandomizationConfig(obs_latency=(0.04, 0.04)))
    core = NavCore(EMPTY, 2, env_cfg=cfg, seed=0)
    first = core.reset()
    true = [core.observe()]
    seen = [first]
    for a in _actions(2, 30):
        obs, *_ = core.step(a)
        true.append(core.observe())
        seen.append(obs)
    for t in range(2, 31):
        np.testing.assert_array_equal(seen[t], true[t - 2])
    np.testing.assert_array_equal(seen[1], true[0])  # before the buffer fills: the reset observation


def test_action_latency_shifts_the_commands() -> None:
    acts = _actions(2, 40)
    lagged = NavCore(EMPTY, 2, env_cfg=EnvConfig(randomization=RandomizationConfig(action_latency=(0.06, 0.06))),
                     seed=0)
    plain = NavCore(EMPTY, 2, env_cfg=EnvConfig(), seed=0)
    lagged.reset()
    plain.reset()
    shifted = np.concatenate([np.zeros((3, 2, 2)), acts[:-3]])
    for a, b in zip(acts, shifted, strict=True):
        lagged.step(a)
        plain.step(b)
    np.testing.assert_array_equal(lagged.sim.qpos, plain.sim.qpos)


def test_physical_randomisation_is_seeded_and_the_nominal_controller_copes() -> None:
    r = RandomizationConfig(mass=0.2, inertia=0.2, kf=0.1, km=0.1, motor_tau=0.3, rotor_drag=0.3)
    a = NavCore(EMPTY, 16, env_cfg=EnvConfig(randomization=r), seed=3)
    b = NavCore(EMPTY, 16, env_cfg=EnvConfig(randomization=r), seed=3)
    a.reset()
    b.reset()
    masses = a.perturb.mass[:, a.perturb.body]
    np.testing.assert_array_equal(masses, b.perturb.mass[:, b.perturb.body])
    assert masses.min() < 1.5 * 0.9 and masses.max() > 1.5 * 1.1 and np.all(np.abs(masses / 1.5 - 1) <= 0.2)
    inertia = a.perturb.inertia[:, a.perturb.body]
    assert np.all(inertia[:, 0] + inertia[:, 1] >= inertia[:, 2])
    kf = a.perturb.numeric[:, a.perturb.rotor_adr + 6]
    assert len(np.unique(kf)) == 16
    for _ in range(300):  # 6 s of hover: the integrators absorb the mass and thrust errors
        _, _, _, code = a.step(np.zeros((16, 2)))
    assert np.all(code == 0)
    np.testing.assert_allclose(a.sim.pos[:, 2], 1.0, atol=0.03)
    # The drawn values reach the physics: in a steady hover each drone's rotors carry its own weight with its
    # own thrust coefficient, sum_i kf w_i^2 = m g (a nominal mass or kf in the physics would miss by ~10 %).
    from drone_nav.control import layout as L

    g = -float(a.sim.model.opt.gravity[2])
    lift = kf * (a.sim.rotor_speeds ** 2).sum(axis=1)
    others = float(a.sim.model.body_mass.sum() - a.sim.model.body_mass[a.perturb.body])  # rotors etc., nominal
    np.testing.assert_allclose(lift, (masses + others) * g, rtol=2e-3)
    nominal = float(a.perturb.nominal_rotor[L.R_KF])
    assert np.abs(lift / (nominal * (a.sim.rotor_speeds ** 2).sum(axis=1)) - 1).max() > 0.03  # kf really varied


def test_slow_sensor_holds_its_reading() -> None:
    cfg = EnvConfig(start_noise=0.0, randomization=RandomizationConfig(pos_rate=10.0))
    core = NavCore(EMPTY, 1, env_cfg=cfg, seed=0)
    obs = [core.reset()[0, :2]]
    true = [(core.goal[0, :2] - core.sim.pos[0, :2]).astype(np.float32)]
    for a in _actions(1, 25):
        o, *_ = core.step(a)
        obs.append(o[0, :2])
        true.append((core.goal[0, :2] - core.sim.pos[0, :2]).astype(np.float32))
    changes = [t for t in range(1, 26) if not np.array_equal(obs[t], obs[t - 1])]
    # 10 Hz under a 50 Hz control loop: a fresh reading every 5th step (random phase), held in between.
    assert len(changes) >= 4 and set(np.diff(changes).tolist()) == {5}
    for t in changes:  # each refresh is the true relative goal position at that step
        np.testing.assert_allclose(obs[t], true[t], atol=1e-5)
    assert not np.array_equal(true[changes[0] + 1], true[changes[0]])  # the drone moved while the reading held


def test_noise_is_seeded() -> None:
    cfg = EnvConfig(randomization=RandomizationConfig(noise_pos=0.05, noise_vel=0.1))
    a, b = NavCore(default_world(), 4, env_cfg=cfg, seed=9), NavCore(default_world(), 4, env_cfg=cfg, seed=9)
    np.testing.assert_array_equal(a.reset(), b.reset())
    assert not np.array_equal(a.reset()[:, :2], a.observe()[:, :2])


def test_bad_randomisation_is_refused() -> None:
    with pytest.raises(ConfigError, match="obs_latency"):
        RandomizationConfig(obs_latency=(0.05, 0.01))
    with pytest.raises(ConfigError, match="mass"):
        RandomizationConfig(mass=1.5)


def test_partial_reset_leaves_other_delay_lines_alone() -> None:
    cfg = EnvConfig(start_noise=0.0, randomization=RandomizationConfig(obs_latency=(0.04, 0.04)))
    core = NavCore(EMPTY, 2, env_cfg=cfg, seed=0)
    core.reset()
    acts = _actions(2, 12)
    for a in acts[:10]:
        seen, *_ = core.step(a)
    after_reset = core.reset(np.array([1]))
    np.testing.assert_array_equal(after_reset[0], seen[0])  # env 0 sees exactly what it saw
    np.testing.assert_array_equal(after_reset[1], core.observe()[1])  # env 1 restarts from its reset state
    twin = NavCore(EMPTY, 2, env_cfg=cfg, seed=0)
    twin.reset()
    for a in acts[:12]:
        ref, *_ = twin.step(a)
    for a in acts[10:12]:
        seen, *_ = core.step(a)
    np.testing.assert_array_equal(seen[0], ref[0])  # env 0's delay line was not shifted by the reset


def test_reseeded_evaluation_under_noise_repeats() -> None:
    """Reseeding (what evaluate(core, pilot, seed) does) repeats the flights exactly, sensor noise included
    (the noise stream used to run on across evaluations, so training-time scores moved with a frozen policy)."""
    from drone_nav.flights import fly

    cfg = EnvConfig(obs_mode="ranger", n_rays=8, max_episode_steps=60,
                    randomization=RandomizationConfig(noise_pos=0.05, noise_vel=0.1, noise_range=0.05))
    core = NavCore(default_world(), 4, env_cfg=cfg, seed=0)

    class FromObservation:  # flies from the (noisy) observation, so the noise reaches the flight
        def reset(self, core: NavCore, ids: np.ndarray) -> None:
            pass

        def __call__(self, core: NavCore, obs: np.ndarray) -> np.ndarray:
            return np.clip(0.04 * obs[:, :2] + 0.05 * obs[:, 2:4] + 0.1 * obs[:, 4:6], -1.0, 1.0)

    core.seed(7)
    first = fly(core, FromObservation())
    core.seed(7)
    second = fly(core, FromObservation())
    np.testing.assert_array_equal(first.pos, second.pos)
