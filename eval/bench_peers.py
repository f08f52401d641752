"""drone_nav against Crazyflow, side by side: env steps/s at N = 1, 64, 256 in one process tree.

    python eval/bench_peers.py [--peer-python PATH] [--sizes 1 64 256] [--steps 300] [--repeats 3]
                               [--peer-freq 50] [--json OUT]

drone_nav: ``NavCore`` on the default world (34 cylinders, 1 kHz physics with contacts, the cascaded
controller in the physics callback), uniformly random actions, partial resets as a collector does,
all cores (the ``env`` column of ``eval/bench_env.py``). Crazyflow: ``DroneReachVel-v0`` (JAX on the
CPU, 500 Hz analytical dynamics, no contacts) with random actions, driven by ``eval/peer_crazyflow.py``
in Crazyflow's own interpreter, JAX compilation excluded. Both step 0.02 s of simulated time per env
step by default (``--peer-freq 50``; Crazyflow's default env rate is 500 Hz: ``--peer-freq 500``).
steps/s = env steps x N / wall s. The two run alternately (drone_nav N, Crazyflow N, next N, ...),
``--repeats`` rounds, best of each; the last line prints drone_nav / Crazyflow per N.

Crazyflow pins JAX and numpy 2, so it is never a drone_nav dependency: give it its own venv,
    python3.11 -m venv /work/venvs/crazyflow && /work/venvs/crazyflow/bin/pip install crazyflow==0.4.0
and point at it with ``--peer-python /work/venvs/crazyflow/bin/python`` or ``DRONE_NAV_PEER_PYTHON``.
Without one the script says so and exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from bench_env import env_rate  # eval/ is on sys.path: this script's own directory

from drone_nav.envs.core import NavCore
from drone_nav.world import default_world

HERE = Path(__file__).resolve().parent
PEER_ENV = "DRONE_NAV_PEER_PYTHON"
MARK = "@peer "
"""Prefix of the worker's answer lines (eval/peer_crazyflow.py)."""


class Peer:
    """The peer worker process: one JSON request and one JSON answer per measurement."""

    def __init__(self, python: str) -> None:
        self.proc = subprocess.Popen([python, str(HERE / "peer_crazyflow.py")], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self.info = self._read()

    def _read(self) -> dict:
        while True:  # skip what the peer's libraries print; answers start with the mark
            line = self.proc.stdout.readline()  # type: ignore[union-attr]
            if not line:
                raise RuntimeError(f"peer worker exited (code {self.proc.wait()}); run it by hand to see why: "
                                   f"{self.proc.args[0]} {HERE / 'peer_crazyflow.py'}")
            if line.startswith(MARK):
                return json.loads(line[len(MARK):])

    def rate(self, n: int, steps: int, freq: int) -> float:
        self.proc.stdin.write(json.dumps({"n": n, "steps": steps, "freq": freq}) + "\n")  # type: ignore[union-attr]
        self.proc.stdin.flush()  # type: ignore[union-attr]
        return float(self._read()["steps_per_s"])

    def close(self) -> None:
        self.proc.stdin.close()  # type: ignore[union-attr]
        self.proc.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--peer-python", default=os.environ.get(PEER_ENV),
                    help=f"the interpreter that has crazyflow (default ${PEER_ENV})")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 256])
    ap.add_argument("--steps", type=int, default=300, help="env steps per measurement (N >= 256: 150)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--peer-freq", type=int, default=50, help="Crazyflow env steps per simulated second")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args()
    if not args.peer_python or not Path(args.peer_python).exists():
        print(f"bench_peers: no Crazyflow interpreter (--peer-python or ${PEER_ENV}; got {args.peer_python!r}); "
              "see this script's docstring to set one up. Skipped.")
        return
    check = subprocess.run([args.peer_python, "-c", "import crazyflow"], capture_output=True, text=True)
    if check.returncode != 0:
        print(f"bench_peers: {args.peer_python} cannot import crazyflow ({check.stderr.strip().splitlines()[-1:]}). "
              "Skipped.")
        return
    peer = Peer(args.peer_python)
    print(f"peer: {json.dumps(peer.info)}; drone_nav on {os.cpu_count()} CPUs, python {sys.version.split()[0]}")
    rng = np.random.default_rng(0)
    cores = {n: NavCore(default_world(), n, seed=0) for n in args.sizes}
    steps = {n: args.steps if n < 256 else max(50, args.steps // 2) for n in args.sizes}
    for n in args.sizes:  # warm-up of both (numba, JAX compilation, first-touch memory)
        env_rate(cores[n], 20, rng)
        peer.rate(n, 20, args.peer_freq)
    best = {n: {"drone_nav": 0.0, "crazyflow": 0.0} for n in args.sizes}
    for _ in range(args.repeats):
        for n in args.sizes:
            best[n]["drone_nav"] = max(best[n]["drone_nav"], env_rate(cores[n], steps[n], rng))
            best[n]["crazyflow"] = max(best[n]["crazyflow"], peer.rate(n, steps[n], args.peer_freq))
    peer.close()
    print(f"env steps/s (1 step = {1000 // args.peer_freq} ms simulated for Crazyflow, 20 ms for drone_nav), "
          f"best of {args.repeats}, interleaved")
    print(f"{'N':>5} {'drone_nav':>11} {'crazyflow':>11} {'ratio':>7}")
    for n in args.sizes:
        b = best[n]
        print(f"{n:>5} {b['drone_nav']:>11.0f} {b['crazyflow']:>11.0f} {b['drone_nav'] / b['crazyflow']:>7.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"peer": peer.info, "peer_freq": args.peer_freq, "best": best}, f, indent=2)
    print("drone_nav / crazyflow env steps/s: " + ", ".join(
        f"N={n} {best[n]['drone_nav'] / best[n]['crazyflow']:.2f}x" for n in args.sizes))


if __name__ == "__main__":
    main()
