"""Reinforcement-learning wiring: actor/critic, PPO builders, checkpoints, deterministic evaluation."""

from drone_nav.rl.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from drone_nav.rl.evaluate import EvalResult, evaluate
from drone_nav.rl.models import make_actor, make_critic

__all__ = ["CheckpointError", "EvalResult", "evaluate", "load_checkpoint", "make_actor", "make_critic",
           "save_checkpoint"]
