"""The Ray backend on a local loopback cluster: two workers, real MuJoCo envs in each, TorchRL RayCollector."""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
from torchrl.data import Bounded

ray = pytest.importorskip("ray")

from conftest import tiny_preset  # noqa: E402

from drone_nav.config.ppo import PPOConfig  # noqa: E402
from drone_nav.config.preset import env_config_from_dict  # noqa: E402
from drone_nav.rl.checkpoint import load_checkpoint  # noqa: E402
from drone_nav.rl.collection import RayCollection, RayOptions, WorkerLostError  # noqa: E402
from drone_nav.rl.models import make_actor  # noqa: E402
from drone_nav.rl.ppo import RunningStats  # noqa: E402
from drone_nav.train import TrainArgs, resolve_config  # noqa: E402
from drone_nav.train import main as train_main  # noqa: E402

TINY = tiny_preset(epochs=1, total_frames=320, eval_episodes=2)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


@pytest.fixture(scope="module")
def cluster() -> Iterator[None]:
    """One local Ray runtime on loopback for the module (collections then do not own it)."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _collection(max_restarts: int = 2) -> tuple[RayCollection, torch.nn.Module, PPOConfig]:
    config = resolve_config(TrainArgs())
    cfg = PPOConfig.from_dict({**config["ppo"], "num_envs": 4, "frames_per_batch": 4 * 30, "minibatch_size": 60})
    env_cfg = env_config_from_dict(config["env"])
    actor = make_actor(cfg, env_cfg.obs_dim, Bounded(low=-1.0, high=1.0, shape=(4, 2)))
    return RayCollection(config["world_source"], config["env"], cfg, actor,
                         RayOptions(workers=2, max_restarts=max_restarts)), actor, cfg


def test_frames_come_from_both_workers_with_the_broadcast_weights_and_statistics(cluster: None) -> None:
    rc, actor, cfg = _collection()
    try:
        first = rc.next_batch(0)
        assert first.batch_size == (4, 30)
        pids = first["worker_pid"][:, 0, 0]
        assert len(set(pids.tolist())) == 2  # two worker processes, two drones each
        assert (pids[:2] == pids[0]).all() and (pids[2:] == pids[2]).all()
        assert (first["policy_version"] == 0).all()
        # The default preset's correlated exploration runs in the workers: successive noise nearly equal.
        eps = (first["action"] - first["loc"]) / first["scale"]  # (drones, steps, 2)
        assert cfg.noise_correlation > 0 and float((eps[:, 1:] * eps[:, :-1]).mean() / eps.var()) > 0.7
        # New weights and new observation statistics: the next batch must have been acted on with both.
        with torch.no_grad():
            for p in actor.parameters():
                p.add_(0.05 * torch.randn_like(p))
        dim = rc.policy.obs_loc.numel()  # 4 task values (+ ranges with a ranger preset)
        obs = torch.zeros(2, dim, dtype=torch.float64)
        obs[:, :4] = torch.tensor([[3.0, -2.0, 0.5, 0.1], [9.0, 4.0, -0.5, 0.3]], dtype=torch.float64)
        obs[1, 4:] = 1.0
        stats = RunningStats(dim)
        stats.update(obs)
        rc.set_obs_stats(stats)
        second = rc.next_batch(1)
        assert (second["policy_version"] == 1).all()
        with torch.no_grad():
            again = actor(second.select("observation").clone())  # observations arrive standardised
        torch.testing.assert_close(again["loc"], second["loc"], rtol=1e-5, atol=1e-5)
        raw = second["observation"] * rc.policy.obs_scale + rc.policy.obs_loc
        assert raw[:, 0, :2].abs().max() > 5.0  # goal - position of a drone near the start: ~10 m
        assert rc.last_timing["broadcast_s"] >= 0.0 and rc.last_timing["transfer_s"] >= 0.0
    finally:
        rc.shutdown()
    assert ray.is_initialized()  # the collection did not own (so did not stop) the runtime


def test_a_killed_worker_is_replaced_then_the_budget_runs_out(cluster: None) -> None:
    rc, _, _ = _collection(max_restarts=1)
    try:
        before = set(rc.next_batch(0)["worker_pid"].unique().tolist())
        ray.kill(rc.worker_actors()[0])
        after = rc.next_batch(1)  # replaced, collected again
        assert rc.restarts == 1 and after.batch_size == (4, 30) and (after["policy_version"] == 1).all()
        assert set(after["worker_pid"].unique().tolist()).isdisjoint(before)
        ray.kill(rc.worker_actors()[1])
        with pytest.raises(WorkerLostError, match="1 replacements are spent"):
            rc.next_batch(2)
    finally:
        rc.shutdown()


def test_ray_training_run_and_a_lost_worker_leaves_a_resumable_run(cluster: None, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    preset = tmp_path / "tiny.toml"  # with the default preset's starts near the failed flights (not on Ray)
    preset.write_text(TINY.replace("[env]\n", '[env]\nobs_mode = "ranger"\nn_rays = 8\nspread_starts = 0.5\n'
                                   "spread_width = 1.0\nspread_flown = true\n"))
    run = tmp_path / "run"
    original = RayCollection.next_batch

    def kill_at_iteration_1(self: RayCollection, iteration: int):  # a real worker death, mid-run
        if iteration == 1:
            ray.kill(self.worker_actors()[1])
        return original(self, iteration)

    monkeypatch.setattr(RayCollection, "next_batch", kill_at_iteration_1)
    with pytest.raises(SystemExit, match=r"Nothing is lost.*--resume"):
        train_main(["--preset-file", str(preset), "--run-dir", str(run), "--no-progress", "--backend", "ray",
                    "--ray-max-restarts", "0"])
    ckpt = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert ckpt["iteration"] == 1 and ckpt["frames"] == 160
    with open(run / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["policy_lag"] for r in rows] == ["0"]
    monkeypatch.setattr(RayCollection, "next_batch", original)
    with pytest.warns(UserWarning, match="spread_flown is not applied on Ray"):
        summary = train_main(["--resume", str(run), "--no-progress", "--backend", "ray"])
    with open(run / "metrics.csv") as f:
        rows = list(csv.DictReader(f))  # both invocations' rows: neither applied the flown starts on Ray
    assert len(rows) == 2 and all(r["flown_cells"] == "" for r in rows)
    assert summary["iterations"] == 2 and summary["frames"] == 320 and summary["backend"]["kind"] == "ray"


def test_bad_ray_options_are_named() -> None:
    import socket

    from drone_nav.config import ConfigError
    from drone_nav.rl.collection import probe_address

    free = socket.socket()
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()  # a port nothing listens on
    with pytest.raises(ConfigError, match="no Ray cluster answers"):
        probe_address(f"127.0.0.1:{port}", timeout=1.0)
    with pytest.raises(ConfigError, match="host:port"):
        probe_address("not an address")
    probe_address("auto")  # left to Ray

    with pytest.raises(ConfigError, match="workers"):
        RayOptions(workers=0)
    config = resolve_config(TrainArgs())
    cfg = PPOConfig.from_dict({**config["ppo"], "num_envs": 4, "frames_per_batch": 120, "minibatch_size": 60})
    actor = make_actor(cfg, 4, Bounded(low=-1.0, high=1.0, shape=(4, 2)))
    with pytest.raises(ConfigError, match="cannot split num_envs = 4"):
        RayCollection(config["world_source"], config["env"], cfg, actor, RayOptions(workers=3))


@pytest.mark.slow
def test_joining_an_existing_cluster(tmp_path: Path) -> None:
    """`ray start --head` on loopback, then `train --ray-address host:port` in a fresh process."""
    import os
    import shutil
    import signal
    import socket
    import subprocess
    import sys
    import tempfile
    import time

    ray_cli = shutil.which("ray")
    if ray_cli is None:
        pytest.skip("the ray command is not on PATH")
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    head = subprocess.Popen([ray_cli, "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
                             "--include-dashboard=false", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        for _ in range(60):  # wait for the GCS port
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
                break
            except OSError:
                time.sleep(1.0)
        preset = tmp_path / "tiny.toml"
        preset.write_text(TINY)
        run = tmp_path / "run"
        out = subprocess.run([sys.executable, "-m", "drone_nav.train", "--preset-file", str(preset), "--run-dir",
                              str(run), "--no-progress", "--backend", "ray", "--ray-address", f"127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        with open(run / "metrics.csv") as f:
            rows = list(csv.DictReader(f))
        assert [r["policy_lag"] for r in rows] == ["0", "0"]
        assert '"address": "127.0.0.1:' in (run / "config.json").read_text()
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        head.wait(timeout=60)
        current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"  # `ray start` leaves it behind
        if current.exists() and current.read_text().strip().endswith(f":{port}"):
            current.unlink()
