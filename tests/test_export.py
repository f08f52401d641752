"""``python -m drone_nav.export``: ONNX through torch.export, the parity check, refusals, the README's onboard use."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import one_line_refusal, tiny_preset

import drone_nav.export as export_mod
from drone_nav.export import ExportError, cli, export
from drone_nav.rl.policy import EnsemblePilot, PolicyPilot
from drone_nav.train import main as train_main

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("run")
    (d / "tiny.toml").write_text(tiny_preset(epochs=1, total_frames=160, eval_episodes=2))
    train_main(["--preset-file", str(d / "tiny.toml"), "--run-dir", str(d / "run"), "--no-progress"])
    return d / "run" / "checkpoints" / "latest.pt"


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}


def test_cli_exports_checks_parity_and_the_readme_runs_it_without_torch(checkpoint: Path, tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "drone_nav.export", str(checkpoint), str(tmp_path / "policy.onnx")],
                         cwd=REPO, env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "observation (batch, 4) float32 -> action (batch, 2)" in out.stdout
    diff = float(out.stdout.split("max |action difference| ")[1].split()[0])
    assert 0.0 <= diff <= 1e-5
    assert "onnx" not in out.stderr.lower()  # nothing from the exporter: no deprecation, no torchvision noise
    assert oct((tmp_path / "policy.onnx").stat().st_mode & 0o777) != oct(0o600)
    # The README's onboard snippet, with torch made unimportable: onnxruntime and numpy are all it needs.
    import re

    section = (REPO / "README.md").read_text().split("\n## Export\n")[1].split("\n## ")[0]
    (snippet,) = re.findall(r"^```python\n(.*?)^```", section, flags=re.M | re.S)
    assert "python -m drone_nav.export" in section and "torch" not in snippet.replace("no torch", "")
    blocked = "import sys\nsys.modules['torch'] = None\nsys.modules['drone_nav'] = None\n" + snippet
    run = subprocess.run([sys.executable, "-c", blocked], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip() == "(1, 2)"


def test_export_reports_the_parity_it_measured(checkpoint: Path, tmp_path: Path) -> None:
    import onnxruntime as ort

    report = export(checkpoint, tmp_path / "p.onnx", samples=64, seed=3)
    assert report.samples == 64 and report.obs_dim == 4 and report.max_abs_diff <= report.tolerance == 1e-5
    pilot = PolicyPilot.from_checkpoint(checkpoint)
    obs = np.random.default_rng(1).normal(0.0, 5.0, (33, 4)).astype(np.float32)
    got = ort.InferenceSession(str(report.path)).run(None, {"observation": obs})[0]
    assert got.shape == (33, 2)
    np.testing.assert_allclose(got, pilot.act(obs), atol=1e-5)


def _refused(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    return one_line_refusal(capsys, lambda: cli(list(argv)), "drone_nav.export")


def test_bad_input_is_one_line_and_writes_nothing(checkpoint: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    out = tmp_path / "p.onnx"
    assert "no such file" in _refused(capsys, str(tmp_path / "missing.pt"), str(out))
    assert "corrupt or truncated" in _refused(capsys, str(bad), str(out))
    assert "OUTPUT: directory" in _refused(capsys, str(checkpoint), str(tmp_path / "no" / "p.onnx"))
    assert "--samples" in _refused(capsys, str(checkpoint), str(out), "--samples", "0")
    assert "--tolerance" in _refused(capsys, str(checkpoint), str(out), "--tolerance", "nan")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.pt"]


def test_a_failed_parity_check_leaves_the_old_file(checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.onnx"
    out.write_bytes(b"the previous model")
    monkeypatch.setattr(export_mod, "parity", lambda *a, **k: 0.5)  # as if the exporter had mistranslated the net
    with pytest.raises(ExportError, match=r"0\.5 > tolerance 1e-05"):
        export(checkpoint, out)
    err = _refused(capsys, str(checkpoint), str(out))
    assert "onnxruntime disagrees" in err and "not written" in err
    assert out.read_bytes() == b"the previous model" and [p.name for p in tmp_path.iterdir()] == ["p.onnx"]


def test_parity_sees_a_model_that_is_not_the_policy(checkpoint: Path, tmp_path: Path) -> None:
    import copy

    from drone_nav.export import parity
    from drone_nav.rl.policy import export_onnx

    pilot = PolicyPilot.from_checkpoint(checkpoint)
    assert parity(pilot, export_onnx(pilot, tmp_path / "same.onnx")) <= 1e-5
    shifted = copy.copy(pilot)
    shifted.loc = pilot.loc + 0.5 * pilot.scale  # another normalisation folded in: another map
    assert parity(pilot, export_onnx(shifted, tmp_path / "other.onnx")) > 1e-3


def test_an_ensemble_exports_as_one_model_of_the_mean_or_median(checkpoint: Path, tmp_path: Path) -> None:
    """``--ensemble``: one ONNX model whose action is the element-wise mean (or median) of the policies' actions,
    as ``drone_nav.eval --ensemble`` flies them."""
    import onnxruntime as ort

    others = []
    for seed in (7, 11):
        d = tmp_path / f"run{seed}"
        d.mkdir()
        (d / "tiny.toml").write_text(tiny_preset(epochs=1, total_frames=160, eval_episodes=2))
        train_main(["--preset-file", str(d / "tiny.toml"), "--run-dir", str(d / "run"), "--seed", str(seed),
                    "--no-progress"])
        others.append(d / "run" / "checkpoints" / "latest.pt")
    acts = [PolicyPilot.from_checkpoint(p) for p in (checkpoint, *others)]
    obs = np.random.default_rng(2).normal(0.0, 5.0, (57, 4)).astype(np.float32)
    each = np.stack([p.act(obs) for p in acts])
    assert np.abs(each[0] - each[1]).max() > 1e-3 and np.abs(each[1] - each[2]).max() > 1e-3
    for reduce, members, want in (("mean", others[:1], each[:2].mean(0)), ("median", others, np.median(each, 0))):
        cli([str(checkpoint), str(tmp_path / f"{reduce}.onnx"), "--ensemble", *map(str, members),
             "--ensemble-reduce", reduce])
        got = ort.InferenceSession(str(tmp_path / f"{reduce}.onnx")).run(None, {"observation": obs})[0]
        np.testing.assert_allclose(got, want, atol=1e-5)
        assert np.abs(got - each[0]).max() > 1e-3  # not the first policy alone
    with torch.no_grad():  # an even count's median is the mean of the middle two, as numpy's (and eval's)
        even = EnsemblePilot(acts[:2], "median").deterministic_module()(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(even, np.median(each[:2], 0), atol=1e-6)
