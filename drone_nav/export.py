"""``python -m drone_nav.export CKPT policy.onnx``: a trained policy as an ONNX model for onboard use.

The model is the checkpoint's deterministic policy (the actor's mean action) with the observation
normalisation folded in: input ``"observation"`` (batch, obs_dim) float32, the raw observation of
:func:`drone_nav.task.observation`; output ``"action"`` (batch, 2) in [-1, 1], the horizontal velocity
command divided by ``EnvConfig.max_command_speed``. It is written by torch's ``torch.export``-based exporter
(:func:`drone_nav.rl.policy.export_onnx`), then checked: onnxruntime and the PyTorch actor must agree on
``--samples`` random observations within ``--tolerance``; only then is the file moved into place (nothing is
written on any failure). Running it needs neither torch nor drone_nav::

    import numpy as np, onnxruntime as ort
    policy = ort.InferenceSession("policy.onnx")
    action = policy.run(None, {"observation": obs.astype(np.float32)})[0]   # obs (B, obs_dim) -> (B, 2)
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import tyro

if TYPE_CHECKING:
    from drone_nav.rl.policy import EnsemblePilot, PolicyPilot

HELP = """Export a checkpoint's policy as ONNX (torch.export-based exporter) and check it with onnxruntime.

  python -m drone_nav.export runs/X/checkpoints/best.pt policy.onnx
  python -m drone_nav.export A.pt ensemble.onnx --ensemble B.pt C.pt   # the mean of 3 policies, one model

The model maps raw observations (batch, obs_dim) float32 to actions (batch, 2) in [-1, 1]
(the normalisation is folded in). Bad input is refused in one line, exit status 2.

Docs: README.md (Export)."""
"""The ``--help`` description."""


class ExportError(RuntimeError):
    """The exported model cannot be written or does not reproduce the policy (nothing was written)."""


@dataclass(frozen=True)
class ExportArgs:
    """Command line of ``python -m drone_nav.export`` (tyro, like train and eval)."""

    checkpoint: tyro.conf.Positional[Path]
    """Checkpoint (.pt) written by drone_nav.train (e.g. runs/X/checkpoints/best.pt)."""
    output: tyro.conf.Positional[Path]
    """Where to write the ONNX model (.onnx); written only after the parity check passes."""
    ensemble: tuple[Path, ...] = ()
    """More checkpoints exported with CHECKPOINT as one model that outputs the mean (--ensemble-reduce) of their
    actions, as ``python -m drone_nav.eval --ensemble`` flies them."""
    ensemble_reduce: Literal["mean", "median"] = "mean"
    """How --ensemble combines the actions, element-wise."""
    samples: int = 1024
    """Random observations of the onnxruntime-vs-PyTorch parity check, count."""
    tolerance: float = 1e-5
    """Largest accepted |action difference| of the parity check, in action units (actions are in [-1, 1])."""
    seed: int = 0
    """Seed of the parity check's observations."""


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export` wrote and how well it reproduces the policy."""

    path: Path
    """The ONNX model."""
    obs_dim: int
    """Observation size the model takes."""
    samples: int
    """Observations of the parity check."""
    max_abs_diff: float
    """Largest |onnxruntime action - PyTorch action| over them, action units."""
    tolerance: float
    """The accepted bound on it."""


def parity(pilot: PolicyPilot | EnsemblePilot, onnx_path: str | os.PathLike[str], samples: int = 1024,
           seed: int = 0) -> float:
    """Largest |action| difference between onnxruntime running ``onnx_path`` and ``pilot``'s PyTorch actor,
    over ``samples`` observations spread around the training distribution (loc + 3 scale N(0, 1) per entry)."""
    import onnxruntime as ort

    rng = np.random.default_rng(seed)
    loc, scale = pilot.loc.numpy(), pilot.scale.numpy()
    obs = (loc + scale * rng.normal(0.0, 3.0, (samples, loc.shape[0]))).astype(np.float32)
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = session.run(["action"], {"observation": obs})[0]
    return float(np.abs(got.astype(np.float64) - pilot.act(obs)).max())


def export(checkpoint: str | os.PathLike[str], output: str | os.PathLike[str], samples: int = 1024,
           tolerance: float = 1e-5, seed: int = 0, ensemble: Sequence[str | os.PathLike[str]] = (),
           ensemble_reduce: Literal["mean", "median"] = "mean") -> ExportReport:
    """Export ``checkpoint``'s deterministic policy to ``output`` as ONNX, after an onnxruntime parity check; with
    ``ensemble`` checkpoints, one model of all of them (:class:`~drone_nav.rl.policy.EnsemblePilot`).

    Raises:
        UsageError: ``output`` cannot be written (its directory is missing or read-only, or it is a
            directory), or ``samples`` < 1, or ``tolerance`` not a finite number > 0.
        CheckpointError: a checkpoint is missing, corrupt or does not fit its own config.
        UsageError: the ``ensemble`` policies observe or command differently from ``checkpoint``'s.
        ExportError: onnxscript/onnxruntime are missing, or the model disagrees with the actor by more than
            ``tolerance``. In every case ``output`` is left as it was.
    """
    from drone_nav.rl.policy import EnsembleError, export_onnx, load_pilot
    from drone_nav.usage import UsageError, check_output_file

    checkpoint, output = Path(checkpoint), Path(output)
    if samples < 1:
        raise UsageError("--samples", f"must be >= 1 observation, got {samples}")
    if not (math.isfinite(tolerance) and tolerance > 0.0):
        raise UsageError("--tolerance", f"must be a finite difference > 0, got {tolerance}")
    check_output_file("OUTPUT", output)
    for module in ("onnxscript", "onnxruntime"):
        try:
            __import__(module)
        except ImportError as err:
            raise ExportError(f"{module} is not installed (the 'export' extra: pip install -e \".[export]\")") \
                from err
    try:
        pilot, _ = load_pilot(checkpoint, ensemble, ensemble_reduce, flag="CHECKPOINT")
    except EnsembleError as err:
        raise UsageError("--ensemble", str(err)) from err
    fd, tmp = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".tmp", dir=output.parent)
    os.close(fd)
    try:
        export_onnx(pilot, tmp)
        diff = parity(pilot, tmp, samples, seed)
        if not diff <= tolerance:
            raise ExportError(f"onnxruntime disagrees with the PyTorch policy: max |action difference| {diff:.3g} > "
                              f"tolerance {tolerance:g} over {samples} observations; {output} not written")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # a plain file's mode, not the temporary file's private 0600
        os.replace(tmp, output)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return ExportReport(output, pilot.env_cfg.obs_dim, samples, diff, tolerance)


def main(argv: Sequence[str] | None = None) -> ExportReport:
    """Parse the command line (``argv`` defaults to ``sys.argv[1:]``), export, and print what was written."""
    args = tyro.cli(ExportArgs, prog="python -m drone_nav.export", description=HELP,
                    args=sys.argv[1:] if argv is None else list(argv))
    report = export(args.checkpoint, args.output, args.samples, args.tolerance, args.seed, args.ensemble,
                    args.ensemble_reduce)
    print(f"wrote {report.path}: observation (batch, {report.obs_dim}) float32 -> action (batch, 2) in [-1, 1]")
    print(f"onnxruntime parity over {report.samples} observations: max |action difference| "
          f"{report.max_abs_diff:.2e} (tolerance {report.tolerance:g})")
    return report


def cli(argv: Sequence[str] | None = None) -> None:
    """``python -m drone_nav.export``: :func:`main`, with bad input (checkpoint, output path, a failed parity
    check) reported as one line instead of a traceback (exit status 2)."""
    from drone_nav.rl.checkpoint import CheckpointError
    from drone_nav.usage import UsageError, fail

    try:
        main(argv)
    except KeyboardInterrupt:
        sys.exit(130)
    except (UsageError, CheckpointError, ExportError) as err:
        fail("drone_nav.export", err)


if __name__ == "__main__":
    cli()
