"""Shared test set-up: headless GL before MuJoCo is imported, and restoring the native controller."""

from __future__ import annotations

import os

# Before anything imports mujoco: offscreen rendering through EGL unless the caller chose otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):  # PyOpenGL must use the same platform (glfw: leave unset)
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import importlib.util
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

# torchrl's "torchrl" logger gets a StreamHandler bound to whatever sys.stdout is when torchrl is first imported. Were
# that inside a test using capsys, the handler would keep that test's capture stream, closed when the test ends, and
# each later INFO line (e.g. "Initialized LazyTensorStorage") would print a "--- Logging error ---" traceback into
# some other test's captured stderr (tests/test_eval_refusals.py, run alone, failed so). Imported here, at start-up,
# it binds to pytest's session-wide capture, which lives as long as the run.
import torchrl  # noqa: F401

try:  # hypothesis keeps its working files out of the checkout
    from hypothesis import settings
    from hypothesis.configuration import set_hypothesis_home_dir

    set_hypothesis_home_dir(os.path.join(tempfile.gettempdir(), "drone_nav_hypothesis"))
    # Examples per property: 300 by default; eval/mutation.py asks for fewer (each mutant reruns the properties).
    settings.register_profile("default", max_examples=300, deadline=None, database=None)
    settings.register_profile("mutation", max_examples=60, deadline=None, database=None)
    settings.load_profile(os.environ.get("DRONE_NAV_HYPOTHESIS", "default"))
except ImportError:  # pragma: no cover
    pass


@pytest.fixture
def restore_native() -> Iterator[None]:
    """Reinstall the native ``mjcb_control`` dispatcher after the test, whatever the test installed.

    Use it in any test that calls ``drone_nav.control.reference.install()`` (after constructing its
    ``Simulation``, whose constructor installs the native dispatcher).
    """
    yield
    from drone_nav.control import native

    native.install()


def eval_script(name: str) -> ModuleType:
    """``eval/<name>.py`` (a script, not a package module) loaded as a module."""
    path = Path(__file__).resolve().parents[1] / "eval" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None, path
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def post_wall(y: float, x0: float, x1: float) -> np.ndarray:
    """(K, 4) cylinders (x, y, radius 0.25, height 3) every 0.5 m from x0 to x1 along y: touching, closed."""
    xs = np.arange(x0, x1 + 1e-9, 0.5)
    return np.column_stack([xs, np.full(len(xs), y), np.full(len(xs), 0.25), np.full(len(xs), 3.0)])


def tiny_preset(epochs: int = 2, total_frames: int = 320, eval_episodes: int = 4) -> str:
    """A training preset small enough for tests: 4 drones, 40-step episodes, 160 frames per iteration."""
    return f"""
control_period = 0.02
[env]
max_episode_steps = 40
[ppo]
num_envs = 4
frames_per_batch = 160
minibatch_size = 80
epochs = {epochs}
total_frames = {total_frames}
eval_every = 1
eval_episodes = {eval_episodes}
"""


def tiny_dagger_student(folder: Path) -> dict:
    """A DAgger student trained in ``folder`` in a second: one round of 4 drones x 40 steps on the default world, 8
    rays, the trace teacher at 5 m/s; its ``dagger.pt`` checkpoint, loaded (for the eval scripts that need a
    student with a teacher)."""
    from drone_nav.rl.checkpoint import load_checkpoint
    from drone_nav.train import main

    preset = folder / "dagger.toml"
    preset.write_text(tiny_preset(total_frames=0).replace("[env]\n", "[env]\nobs_mode = \"ranger\"\nn_rays = 8\n")
                      .replace("max_episode_steps = 40", "max_episode_steps = 300")
                      + "[imitation]\niterations = 1\nsteps_per_iteration = 40\nfit_steps = 5\n"
                      "[imitation.expert]\nlaw = \"trace\"\nspeed = 5.0\n")
    main(["--preset-file", str(preset), "--run-dir", str(folder / "run"), "--no-progress"])
    return load_checkpoint(folder / "run" / "checkpoints" / "dagger.pt")


def spied_dagger_round(world: object, monkeypatch: pytest.MonkeyPatch, env_cfg: object = None, stats: object = None,
                       **fields: object) -> tuple[tuple[object, object], dict]:
    """One tiny DAgger round (4 drones x 100 steps, 8 rays unless ``env_cfg`` says otherwise, the trace teacher at
    5 m/s) on ``world`` with the ImitationConfig ``fields`` given (e.g. ``mover_weight=4.0, mover_gap=1.5``) and the
    observation ``stats`` (a RunningStats, or None: no standardisation): what the round handed its one fit, the
    (400,) label weights (None when unweighted) and the mirror (None when off), and the round's logged row."""
    import torch
    from torchrl.data import Bounded

    from drone_nav.config.env import EnvConfig
    from drone_nav.config.expert import ExpertConfig, ImitationConfig
    from drone_nav.config.ppo import PPOConfig
    from drone_nav.rl import imitation
    from drone_nav.rl.models import make_actor

    seen: list[tuple[torch.Tensor | None, object]] = []
    fit = imitation.fit_labels

    def spy(net, opt, x, y, w, *args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append((None if w is None else w.clone(), kwargs.get("mirror")))
        return fit(net, opt, x, y, w, *args, **kwargs)

    monkeypatch.setattr(imitation, "fit_labels", spy)
    env_cfg = EnvConfig(obs_mode="ranger", n_rays=8, max_episode_steps=150) if env_cfg is None else env_cfg
    ppo_cfg = PPOConfig(num_envs=4, frames_per_batch=400, minibatch_size=200, total_frames=400, seed=1)
    torch.manual_seed(0)
    actor = make_actor(ppo_cfg, env_cfg.obs_dim, Bounded(low=-1.0, high=1.0, shape=(2,), dtype=torch.float32))
    icfg = ImitationConfig(iterations=1, steps_per_iteration=100, fit_steps=2, minibatch_size=64, eval_every=0,
                           **fields)
    row = imitation.dagger(world, env_cfg, ppo_cfg, icfg, ExpertConfig(speed=5.0, law="trace"), actor, stats,
                           progress=False).rounds[-1]
    (handed,) = seen
    return handed, row


def weighted_dagger_round(world: object, monkeypatch: pytest.MonkeyPatch, **weights: float) -> tuple[object, dict]:
    """:func:`spied_dagger_round` with the label ``weights`` given: the (400,) weight tensor handed to the fit (None
    when unweighted) and the round's logged row."""
    (w, _), row = spied_dagger_round(world, monkeypatch, **weights)
    return w, row


@pytest.fixture(scope="session")
def offscreen_gl() -> None:
    """Skip the test when this machine has no OpenGL backend for offscreen rendering at all (probed on an empty
    model, outside the code under test); any error the project's own rendering raises then fails the test."""
    import mujoco

    from drone_nav import gl

    try:
        gl.make_renderer(mujoco.MjModel.from_xml_string("<mujoco><visual><global offwidth='64' offheight='64'/>"
                                                       "</visual></mujoco>"), 8, 8).close()
    except gl.RenderError as err:
        pytest.skip(f"no offscreen GL on this machine: {err}")


class Straight:
    """A blind pilot (:class:`drone_nav.flights.Pilot`): ``speed`` m/s straight at the goal, whatever is in the way
    (the fastest any pilot can fly an empty arena)."""

    def __init__(self, speed: float) -> None:
        self.speed = speed

    def reset(self, core: object, ids: np.ndarray) -> None:
        pass

    def __call__(self, core: object, obs: np.ndarray) -> np.ndarray:
        d = core.goal[:, :2] - core.sim.pos[:, :2]  # type: ignore[attr-defined]
        v = self.speed * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        return v / core.env_cfg.max_command_speed  # type: ignore[attr-defined]


def one_line_refusal(capsys: pytest.CaptureFixture[str], call: Callable[[], object], prog: str) -> str:
    """Run a CLI entry point that must refuse: exit status 2 and one stderr line ``"<prog>: error: ..."``;
    returns that line."""
    with pytest.raises(SystemExit) as exc:
        call()
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{prog}: error: "), err
    return err
