"""Crazyflow side of ``eval/bench_peers.py``: runs in Crazyflow's own interpreter (never imports drone_nav).

Reads one JSON request per line on stdin, ``{"n": 64, "steps": 300, "freq": 50, "seed": 0}``, and answers
one line on stdout, ``@peer`` and JSON: ``{"n": 64, "steps_per_s": ...}`` (other lines, printed by the
libraries, are to be skipped), where steps/s = env.step calls x n / wall s,
timed after a warm-up that compiles every jitted function (compilation is excluded). Environments are
built once per (n, freq) and kept. The first line it prints describes the versions.

The env is Crazyflow's velocity task ``DroneReachVel-v0`` (``gymnasium.make_vec``) with uniformly random
actions from its action space (attitude commands), its own auto-resets included.
"""

from __future__ import annotations

import json
import sys
import time

MARK = "@peer "
"""Prefix of the worker's answer lines."""


def main() -> None:
    from importlib.metadata import version

    import crazyflow  # noqa: F401  (registers the gymnasium ids)
    import gymnasium as gym
    import jax
    import numpy as np

    print(MARK + json.dumps({"crazyflow": version("crazyflow"), "jax": jax.__version__, "numpy": np.__version__,
                      "devices": [str(d) for d in jax.devices()]}), flush=True)
    envs: dict[tuple[int, int], object] = {}
    for line in sys.stdin:
        req = json.loads(line)
        n, steps, freq = int(req["n"]), int(req["steps"]), int(req.get("freq", 50))
        key = (n, freq)
        if key not in envs:
            env = gym.make_vec("DroneReachVel-v0", num_envs=n, freq=freq)
            env.reset(seed=int(req.get("seed", 0)))
            envs[key] = env
        env = envs[key]
        rng = np.random.default_rng(int(req.get("seed", 0)))
        low, high = env.action_space.low, env.action_space.high
        actions = rng.uniform(low, high, (steps + 10, *env.action_space.shape)).astype(np.float32)
        for k in range(10):  # warm-up: compile every jitted function before timing
            out = env.step(actions[k])
        jax.block_until_ready(out[1])
        t0 = time.perf_counter()
        for k in range(10, steps + 10):
            out = env.step(actions[k])
        jax.block_until_ready(out[1])
        wall = time.perf_counter() - t0
        print(MARK + json.dumps({"n": n, "freq": freq, "steps": steps, "steps_per_s": n * steps / wall}), flush=True)


if __name__ == "__main__":
    main()
