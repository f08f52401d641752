"""Batches shorter than an episode (the fast preset's 200 of 400 steps): the cut is bootstrapped, not an end."""

from __future__ import annotations

import torch

from drone_nav.config.env import EnvConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.rl.collection import LocalCollection
from drone_nav.rl.loop import compute_advantages, make_learner
from drone_nav.world import default_world


def test_a_batch_that_cuts_every_episode_bootstraps_its_last_step_with_the_critic() -> None:
    steps = 12  # far below the episode limit: no drone can arrive, time out or (hovering) crash
    cfg = PPOConfig(num_envs=4, frames_per_batch=4 * steps, minibatch_size=24, total_frames=48, seed=5,
                    init_std=0.01)
    env_cfg = EnvConfig(max_episode_steps=400)
    torch.manual_seed(5)
    learner = make_learner(cfg, obs_dim=4)
    collection = LocalCollection(default_world(), cfg, env_cfg, learner.actor, 0)
    try:
        data = collection.next_batch(0)
    finally:
        collection.shutdown()
    assert data.batch_size == torch.Size([4, steps])
    assert not data["next", "done"].any()  # the batch end is not an episode end
    compute_advantages(learner, data)
    last = data[:, -1]
    with torch.no_grad():
        v_next = learner.critic(last["next"].select("observation").clone())["state_value"]
    bootstrapped = last["next", "reward"] + cfg.gamma * v_next
    assert torch.allclose(last["value_target"], bootstrapped, atol=1e-5)
    # an untrained critic is not zero there, so treating the cut as an end (target = reward) would fail
    assert (v_next.abs() > 1e-3).all()
