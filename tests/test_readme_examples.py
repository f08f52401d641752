"""The README's usage examples run as written, each in a fresh interpreter (so the README cannot rot)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _python_blocks(section: str) -> list[str]:
    """The ```python blocks of the README section whose heading starts with ``section``."""
    text = (REPO / "README.md").read_text()
    parts = re.split(r"^## ", text, flags=re.M)
    (body,) = [p for p in parts if p.startswith(section)]
    return re.findall(r"^```python\n(.*?)^```", body, flags=re.M | re.S)


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_readme_has_a_gymnasium_and_a_torchrl_example() -> None:
    gym_block, torchrl_block = _python_blocks("Use as a gymnasium")
    assert 'gym.make("drone_nav:DroneNav-v0")' in gym_block and "import drone_nav" not in gym_block
    assert "DroneNavBatchEnv" in torchrl_block and ".rollout(" in torchrl_block
    assert max(len(b.splitlines()) for b in (gym_block, torchrl_block)) <= 5


@pytest.mark.parametrize("index", [0, 1], ids=["gymnasium", "torchrl"])
def test_readme_example_runs(index: int, tmp_path: Path) -> None:
    """In a fresh interpreter outside the checkout: the gymnasium example works only if the module prefix of
    ``gym.make`` (``import drone_nav``) registers the ids."""
    code = _python_blocks("Use as a gymnasium")[index]
    out = _run(code, tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    if index == 1:
        assert "torch.Size([8, 50, 1])" in out.stdout
    assert list(tmp_path.iterdir()) == []  # an example writes nothing


def test_import_drone_nav_registers_every_id_without_loading_mujoco(tmp_path: Path) -> None:
    code = ("import sys, gymnasium as gym, drone_nav\n"
            "from drone_nav.config.world import WORLD_STYLES\n"
            "ids = ['DroneNav-v0', 'DroneNavRanger-v0', *(f'DroneNav-{s}-v0' for s in WORLD_STYLES)]\n"
            "assert all(i in gym.registry for i in ids), [i for i in ids if i not in gym.registry]\n"
            "assert set(drone_nav.GYM_IDS) == set(ids)\n"
            "assert 'mujoco' not in sys.modules and 'torch' not in sys.modules\n"
            "import drone_nav.envs\n"  # importing the envs again registers nothing twice
            "print(len(ids))\n")
    out = _run(code, tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "8"
