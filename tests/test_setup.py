"""The README's set-up is two commands (``make train``, ``make test``) that set themselves up; CI runs the second."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _section(title: str) -> str:
    text = (REPO / "README.md").read_text()
    return text.split(f"\n## {title}")[1].split("\n## ")[0]


def _commands(block: str) -> list[str]:
    return [ln.split("#")[0].strip() for ln in block.splitlines() if ln.split("#")[0].strip()]


def test_readme_set_up_is_two_commands_and_ci_runs_the_test_one() -> None:
    block = re.findall(r"^```bash\n(.*?)^```", _section("Set-up"), flags=re.M | re.S)[0]  # the section's first
    assert _commands(block) == ["make train", "make test"]
    (test_block,) = re.findall(r"^```bash\n(.*?)^```", _section("Test"), flags=re.M | re.S)
    assert _commands(test_block) == ["make test"]
    ci = [ln for ln in _commands((REPO / ".ci" / "run").read_text()) if not ln.startswith(("set ", "cd "))]
    assert ci[-1] in ("make test", "exec make test")
    assert ".venv/" in (REPO / ".gitignore").read_text().split()


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_sets_up_torch_pin_first_then_the_extras_then_runs() -> None:
    def dry(*argv: str) -> list[str]:
        skip = ("MAKEFLAGS", "MAKELEVEL", "MFLAGS", "ARGS")  # set when this runs under make test
        env = {k: v for k, v in os.environ.items() if k not in skip}
        out = subprocess.run(["make", "--no-print-directory", "-n", "-B", *argv], cwd=REPO, env=env,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        return out.stdout.splitlines()

    lines = dry("train", "ARGS=--stop-after 1")
    torch = next(i for i, ln in enumerate(lines) if "pip install -q torch==2.13.0" in ln)
    extras = next(i for i, ln in enumerate(lines) if '-e ".[dev,export,ray]"' in ln)
    assert torch < extras and "-c .venv/constraints.txt" in lines[extras]
    assert any("apt-get install -y" in ln and "libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6" in ln for ln in lines)
    assert lines[-1] == ".venv/bin/python -m drone_nav.train --stop-after 1"
    assert dry("test", "ARGS=")[-1] == ".venv/bin/python -m pytest -q "
    extras_declared = (REPO / "pyproject.toml").read_text().split("[project.optional-dependencies]")[1].split("\n[")[0]
    assert {ln.split("=")[0].strip() for ln in extras_declared.splitlines() if "=" in ln} == {"dev", "export", "ray"}
