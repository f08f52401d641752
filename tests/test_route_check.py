"""``PPOConfig.route_check``: once solved, a run whose way is long trains a second policy that practised the map on
thinner posts, and goes on with the one whose way is shorter. Real MuJoCo flights and tiny real runs; the runs'
path measure is replaced by fixed values (as if the first policy had flown a long way) only where the test is
about what the run does with it, and the measure itself is tested on real flights."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import tiny_preset

from drone_nav.config import ConfigError, DroneConfig
from drone_nav.config.env import EnvConfig
from drone_nav.config.ppo import PPOConfig
from drone_nav.config.preset import env_config_from_dict
from drone_nav.envs.core import NavCore
from drone_nav.rl import routecheck
from drone_nav.rl.checkpoint import load_checkpoint
from drone_nav.rl.loop import LoopOptions
from drone_nav.train import TrainArgs, main, resolve_config
from drone_nav.world import save_world
from drone_nav.world.layout import World

UNTIMED = {"time_s", "fps", "collect_s", "update_s", "eval_s"}
ROUTE = "practice_shrink = 0.075\npractice_below_slack = 0.3\nroute_check = 1.1\nroute_check_frames = 480\n"


@pytest.fixture(scope="module")
def world() -> World:
    """A gate between two 0.25 m posts 2 m apart (0.39 m a side for the drone: roomy), goal 6 m east."""
    return World(name="gate", bounds=np.array([-2.0, -4.0, 10.0, 4.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array([6.0, 0.0, 1.0]), goal_radius=0.5,
                 cylinders=np.array([[3.0, 1.0, 0.25, 3.0], [3.0, -1.0, 0.25, 3.0]]))


class Via:
    """Flies at 2 m/s to ``via`` (2,) m, if given, then to the goal ``goal`` (2,) m."""

    def __init__(self, goal: np.ndarray, via: np.ndarray | None, max_command_speed: float) -> None:
        self.goal, self.via, self.scale = goal, via, 2.0 / max_command_speed
        self.passed = np.zeros(0, dtype=bool)

    def reset(self, core: NavCore, ids: np.ndarray) -> None:
        self.passed = np.full(core.nsim, self.via is None)

    def __call__(self, core: NavCore, obs: np.ndarray) -> np.ndarray:
        xy = core.sim.pos[:, :2]
        if self.via is not None:
            self.passed |= np.linalg.norm(xy - self.via, axis=1) < 0.3
        to = np.where(self.passed[:, None], self.goal, self.via if self.via is not None else self.goal) - xy
        return self.scale * to / np.linalg.norm(to, axis=1, keepdims=True)


def test_path_ratio_measures_the_way_flown_over_the_shortest(world: World) -> None:
    """Real flights: straight to the goal ~1.0; by a detour through (3, -2.5), south of the gate, about its
    polyline's length over the shortest way (5.5 m to the goal disc; 7.3 m by the detour's corner, and up to
    0.6 m more where the velocity loop's lag carries the drone past the corner)."""
    cfg, env_cfg, drone = PPOConfig(eval_episodes=4), EnvConfig(max_episode_steps=300), DroneConfig()
    goal = world.goal[:2]
    straight = routecheck.path_ratio(world, Via(goal, None, env_cfg.max_command_speed), cfg, env_cfg, drone)
    detour = routecheck.path_ratio(world, Via(goal, np.array([3.0, -2.5]), env_cfg.max_command_speed), cfg,
                                   env_cfg, drone)
    assert straight == pytest.approx(1.0, abs=0.03)
    expected = (2 * np.hypot(3.0, 2.5) - world.goal_radius) / (6.0 - world.goal_radius)
    assert expected - 0.03 < detour < expected + 0.12
    # No episode arrives (a pilot that hovers): inf, i.e. longer than any way.
    hover = Via(goal, None, env_cfg.max_command_speed)
    hover.scale = 0.0
    assert routecheck.path_ratio(world, hover, cfg, EnvConfig(max_episode_steps=20), drone) == np.inf


@pytest.mark.parametrize(("fields", "match"), [
    ({"route_check": 0.9, "practice_shrink": 0.075, "practice_below_slack": 0.3}, "route_check: is a path"),
    ({"route_check": True, "practice_shrink": 0.075, "practice_below_slack": 0.3}, "route_check: is a path"),
    ({"route_check": 1.1}, "route_check: trains its second policy"),
    ({"route_check": 1.1, "practice_shrink": 0.075}, "route_check: trains its second policy"),
    ({"route_check_frames": 0}, "route_check_frames"),
    ({"route_check_reference": 1}, "route_check_reference"),
])
def test_bad_settings_are_refused(fields: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        PPOConfig(**fields)  # type: ignore[arg-type]


def _preset(tmp_path: Path, name: str, extra: str = ROUTE) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(tiny_preset(epochs=1, total_frames=960, eval_episodes=2)
                 + f"frames_after_solve = 320\nsolve_success = 0.0\n{extra}")
    return p


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in UNTIMED} for r in csv.DictReader(f)]


def _ratios(monkeypatch: pytest.MonkeyPatch, plain: float, practised: float, reference: float = 1.0) -> list[str]:
    """Make the runs' path measure return ``plain`` for the first policy, ``practised`` for the second, ``reference``
    for the third (the one with the fast flight's starts from its first batch)."""
    measured: list[str] = []

    def fake(world: World, pilot: object, cfg: PPOConfig, env_cfg: EnvConfig, drone_cfg: object) -> float:
        which = ("plain" if cfg.practice_below_slack is not None
                 else "reference" if not env_cfg.spread_reference_after_solve else "practised")
        measured.append(which)
        return {"plain": plain, "practised": practised, "reference": reference}[which]

    monkeypatch.setattr(routecheck, "path_ratio", fake)
    return measured


def _killed_in_the_move(monkeypatch: pytest.MonkeyPatch, renames: int, argv: list[str]) -> None:
    """Run ``main(argv)`` with its promotion killed (KeyboardInterrupt) after ``renames`` of its renames."""
    real_promote, real_rename = routecheck.promote, Path.rename
    done: list[int] = []

    def cut_rename(self: Path, target: Path) -> Path:
        if len(done) == renames:
            raise KeyboardInterrupt
        done.append(1)
        return real_rename(self, target)

    def cut_promote(path: Path, trial_name: str) -> None:
        monkeypatch.setattr(Path, "rename", cut_rename)
        try:
            real_promote(path, trial_name)
        finally:
            monkeypatch.setattr(Path, "rename", real_rename)

    monkeypatch.setattr(routecheck, "promote", cut_promote)
    with pytest.raises(KeyboardInterrupt):
        main(argv)
    monkeypatch.setattr(routecheck, "promote", real_promote)


def test_a_short_way_trains_on_exactly_as_without_the_check(tmp_path: Path, world: World,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """The first policy's way within route_check: no second policy, and the run logs the rows of a run without
    the check (stopped at the solve, measured, then trained on as one run)."""
    measured = _ratios(monkeypatch, plain=1.05, practised=1.0)
    save_world(world, tmp_path / "w.json")
    common = ["--world-file", str(tmp_path / "w.json"), "--no-progress", "--background-eval", "off"]
    with_check = main(["--preset-file", str(_preset(tmp_path, "route")), *common, "--run-dir", str(tmp_path / "a")])
    main(["--preset-file", str(_preset(tmp_path, "none", extra="")), *common, "--run-dir", str(tmp_path / "b")])
    assert measured == ["plain"]
    assert with_check["route_check"] == {"threshold": 1.1, "kept": "plain", "practised": None, "reference": None,
                                         "plain": {"path_ratio": 1.05, "solved_frames": 160, "frames": 160}}
    assert with_check["frames"] == 160 + 320 and not (tmp_path / "a" / "practised").exists()
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")
    assert json.loads((tmp_path / "a" / "config.json").read_text())["route_check"]["kept"] == "plain"


def test_a_long_way_goes_on_with_the_practised_policy_when_its_way_is_short(
        tmp_path: Path, world: World, monkeypatch: pytest.MonkeyPatch) -> None:
    """The first policy's way over route_check, the practised one's within it: the practised run (practice rows
    first, solved on the map itself at 480 frames) moves up into the run directory and trains on to 320 frames
    past its own solve, with the preset's budget; the first is kept in plain/. Cut short after every iteration
    and resumed, or killed in the middle of the move or just after it, the run ends with the same networks and
    rows."""
    measured = _ratios(monkeypatch, plain=1.3, practised=1.05)
    save_world(world, tmp_path / "w.json")
    common = ["--preset-file", str(_preset(tmp_path, "route")), "--world-file", str(tmp_path / "w.json"),
              "--no-progress", "--background-eval", "off"]
    s = main([*common, "--run-dir", str(tmp_path / "run")])
    assert measured == ["plain", "practised"]
    run = tmp_path / "run"
    assert s["route_check"]["kept"] == "practised" and s["route_check"]["practised"] == {
        "path_ratio": 1.05, "solved_frames": 480, "frames": 480}
    assert s["solved_frames"] == 480 and s["frames"] == 480 + 320
    rows = _rows(run)
    assert [r["practice"] for r in rows] == ["1.0", "1.0", "0.0", "0.0", "0.0"]
    config = json.loads((run / "config.json").read_text())
    assert config["ppo"]["total_frames"] == 960 and config["ppo"]["practice_below_slack"] is None
    assert config["route_check"]["kept"] == "practised"
    assert sorted(p.name for p in run.iterdir()) == ["checkpoints", "config.json", "metrics.csv", "plain",
                                                     "reward_curve.png", "tb"]
    assert [r["frames"] for r in _rows(run / "plain")] == ["160"]  # the first policy, at its solve
    assert "route_check" not in json.loads((run / "plain" / "config.json").read_text())
    assert load_checkpoint(run / "checkpoints" / "best.pt")["history"]["practice_until"] == 2

    split = tmp_path / "split"
    out = main([*common, "--run-dir", str(split), "--stop-after", "1"])
    for _ in range(12):
        if out.get("route_check") is not None:
            break
        out = main(["--resume", str(split), "--no-progress", "--background-eval", "off", "--stop-after", "1"])
    while out["frames"] < s["frames"]:
        out = main(["--resume", str(split), "--no-progress", "--background-eval", "off", "--stop-after", "1"])
    a, b = (load_checkpoint(r / "checkpoints" / "latest.pt") for r in (run, split))
    for k, v in a["actor"].items():
        assert torch.equal(v, b["actor"][k]), k
    assert _rows(split) == rows

    # Killed right after the practised run moved up, before it trained on: the resume goes on as the kept run.
    real_go_on = routecheck._go_on

    def killed(*args: object, **kw: object) -> None:
        routecheck._go_on = real_go_on  # type: ignore[assignment]
        raise KeyboardInterrupt

    monkeypatch.setattr(routecheck, "_go_on", killed)
    with pytest.raises(KeyboardInterrupt):
        main([*common, "--run-dir", str(tmp_path / "killed")])
    assert main(["--resume", str(tmp_path / "killed"), "--no-progress", "--background-eval", "off"])["frames"] == 800
    assert _rows(tmp_path / "killed") == rows

    # Killed in the middle of the move (after 5 of its renames): --resume finishes it first.
    _killed_in_the_move(monkeypatch, 5, [*common, "--run-dir", str(tmp_path / "cut")])
    assert not (tmp_path / "cut" / "checkpoints").exists()  # the first's went down, the practised's not yet up
    assert main(["--resume", str(tmp_path / "cut"), "--no-progress", "--background-eval", "off"])["frames"] == 800
    assert _rows(tmp_path / "cut") == rows and [r["frames"] for r in _rows(tmp_path / "cut" / "plain")] == ["160"]


def test_a_long_way_trains_the_first_policy_on_when_the_practised_ones_is_long_too(
        tmp_path: Path, world: World, monkeypatch: pytest.MonkeyPatch) -> None:
    """Both ways over route_check (1.1), the practised one shorter: the first trains on, as without the check."""
    measured = _ratios(monkeypatch, plain=1.3, practised=1.15)
    save_world(world, tmp_path / "w.json")
    s = main(["--preset-file", str(_preset(tmp_path, "route")), "--world-file", str(tmp_path / "w.json"),
              "--no-progress", "--background-eval", "off", "--run-dir", str(tmp_path / "run")])
    assert measured == ["plain", "practised"] and s["route_check"]["kept"] == "plain"
    assert s["solved_frames"] == 160 and s["frames"] == 160 + 320
    assert [r["practice"] for r in _rows(tmp_path / "run")] == [""] * 3  # the first policy: never practised
    trial = tmp_path / "run" / "practised"
    assert [r["frames"] for r in _rows(trial)][-1] == "480" and (trial / "checkpoints" / "latest.pt").is_file()


def test_the_check_applies_only_where_it_can_change_something(tmp_path: Path, world: World) -> None:
    """Not on a map the preset practises anyway, after --init-from, with --target-success, on Ray, or off."""
    save_world(world, tmp_path / "w.json")

    def config(extra: str = ROUTE) -> dict[str, object]:
        return resolve_config(TrainArgs(preset_file=_preset(tmp_path, "p", extra), world_file=tmp_path / "w.json"))

    from drone_nav.rl.collection import RayOptions

    assert routecheck.applies(config(), world, LoopOptions())
    assert not routecheck.applies(config(ROUTE.replace("below_slack = 0.3", "below_slack = 5.0")), world,
                                  LoopOptions())
    assert not routecheck.applies(config(ROUTE.replace("route_check = 1.1\n", "")), world, LoopOptions())
    assert not routecheck.applies(config(), world, LoopOptions(target_success=0.95))
    assert not routecheck.applies(config(), world, LoopOptions(ray=RayOptions()))
    assert not routecheck.applies({**config(), "init_from": "x.pt"}, world, LoopOptions())


REFERENCE = '[env]\nprogress_distance = "geodesic"\nspread_starts = 0.5\nspread_width = 1.0\nspread_reference = 0.5\n'


def test_the_third_policy_starts_on_the_fast_flight_from_its_first_batch(tmp_path: Path, world: World) -> None:
    """The third trial's config has the minimum-time flight's starts from its first batch (the first's and the
    second's only once solved), and an env built from it draws them at once; the rest of its config is the
    second's."""
    save_world(world, tmp_path / "w.json")
    preset = tmp_path / "p.toml"
    preset.write_text(tiny_preset().replace("[env]\n", REFERENCE) + ROUTE)
    config = resolve_config(TrainArgs(preset_file=preset, world_file=tmp_path / "w.json"))
    second, third = routecheck.trial_config_of(config), routecheck.trial_config_of(config, reference=True)
    assert config["env"]["spread_reference_after_solve"] is True and second["env"] == config["env"]
    assert third["env"] == {**config["env"], "spread_reference_after_solve": False} and third["ppo"] == second["ppo"]
    for cfg, on in ((second, False), (third, True)):
        core = NavCore(world, 4, env_cfg=env_config_from_dict(cfg["env"]), seed=0)
        assert core._reference_on is on
        speeds = []
        for _ in range(8):
            core.reset()
            speeds.append(np.linalg.norm(core.sim.vel[:, :2], axis=1).max())
        assert bool(max(speeds) > 1.0) is on  # the plan's states are at speed; the way's spread-out starts at rest


@pytest.mark.parametrize(("reference", "extra", "kept"), [
    (1.05, "", "reference"),                              # the third's way short: the run goes on with it
    (1.2, "", "plain"),                                   # long too: the first trains on
    (1.05, "route_check_reference = false\n", "plain"),  # no third
])
def test_where_the_practised_way_is_long_too_a_third_policy_meets_the_fast_flight(
        tmp_path: Path, world: World, monkeypatch: pytest.MonkeyPatch, reference: float, extra: str,
        kept: str) -> None:
    """Both ways over route_check (1.1): the third policy (practised, the fast flight's starts from its first batch)
    trains to its own solve in RUN/reference; where its way is short it moves up (the first and the second go to
    plain/) and trains on with the preset's budget, else the first trains on. Cut short after every iteration and
    resumed, the run ends with the same networks and rows."""
    measured = _ratios(monkeypatch, plain=1.3, practised=1.15, reference=reference)
    save_world(world, tmp_path / "w.json")
    preset = _preset(tmp_path, "route", ROUTE + extra)
    preset.write_text(preset.read_text().replace("[env]\n", REFERENCE))
    common = ["--preset-file", str(preset), "--world-file", str(tmp_path / "w.json"), "--no-progress",
              "--background-eval", "off"]
    s = main([*common, "--run-dir", str(tmp_path / "run")])
    run = tmp_path / "run"
    rc = s["route_check"]
    assert rc["kept"] == kept and rc["practised"]["path_ratio"] == 1.15
    if extra:
        assert measured == ["plain", "practised"] and rc["reference"] is None
        assert not (run / "reference").exists()
        return
    assert measured == ["plain", "practised", "reference"]
    assert rc["reference"] == {"path_ratio": reference, "solved_frames": 480, "frames": 480}
    config = json.loads((run / "config.json").read_text())
    if kept == "plain":
        assert s["solved_frames"] == 160 and s["frames"] == 160 + 320
        assert sorted(p.name for p in run.iterdir() if p.is_dir()) == ["checkpoints", "practised", "reference", "tb"]
        assert config["env"]["spread_reference_after_solve"] is True
        return
    assert s["solved_frames"] == 480 and s["frames"] == 480 + 320
    assert config["env"]["spread_reference_after_solve"] is False and config["ppo"]["total_frames"] == 960
    assert config["route_check"]["kept"] == "reference"
    assert sorted(p.name for p in run.iterdir()) == ["checkpoints", "config.json", "metrics.csv", "plain",
                                                     "reward_curve.png", "tb"]
    assert [r["frames"] for r in _rows(run / "plain")] == ["160"]  # the first policy, at its solve
    assert [r["frames"] for r in _rows(run / "plain" / "practised")][-1] == "480"  # the second, at its solve
    rows = _rows(run)
    assert [r["practice"] for r in rows] == ["1.0", "1.0", "0.0", "0.0", "0.0"]

    split = tmp_path / "split"
    out = main([*common, "--run-dir", str(split), "--stop-after", "1"])
    while out.get("route_check") is None or out["frames"] < s["frames"]:
        out = main(["--resume", str(split), "--no-progress", "--background-eval", "off", "--stop-after", "1"])
    a, b = (load_checkpoint(r / "checkpoints" / "latest.pt") for r in (run, split))
    for k, v in a["actor"].items():
        assert torch.equal(v, b["actor"][k]), k
    assert _rows(split) == rows and out["route_check"] == rc

    # Killed in the middle of the move (after 3 of its renames): --resume finishes it, the third moving up.
    _killed_in_the_move(monkeypatch, 3, [*common, "--run-dir", str(tmp_path / "cut")])
    assert (tmp_path / "cut" / "plain.partial").is_dir()
    assert main(["--resume", str(tmp_path / "cut"), "--no-progress", "--background-eval", "off"])["frames"] == 800
    assert _rows(tmp_path / "cut") == rows and [r["frames"] for r in _rows(tmp_path / "cut" / "plain")] == ["160"]


def _tree(path: Path) -> dict[str, str]:
    return {str(p.relative_to(path)): p.read_text() for p in sorted(path.rglob("*")) if p.is_file()}


def test_a_move_cut_short_anywhere_is_finished_by_the_resume(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The practised run's move up (``promote``), killed after any of its renames, is finished by
    ``finish_promotion`` (what --resume calls first) into the layout of a move never cut short."""
    def make(run: Path) -> None:
        for root, tag in ((run, "first"), (run / routecheck.TRIAL_DIR, "practised")):
            (root / "checkpoints").mkdir(parents=True)
            for name in ("checkpoints/latest.pt", "config.json", "metrics.csv"):
                (root / name).write_text(f"{tag} {name}")
        (run / routecheck.TRIAL_DIR / "reward_curve.png").write_text("practised png")

    clean = tmp_path / "clean"
    make(clean)
    routecheck.promote(clean)
    want = _tree(clean)
    assert want["checkpoints/latest.pt"] == "practised checkpoints/latest.pt"
    assert want["plain/config.json"] == "first config.json" and not (clean / routecheck.TRIAL_DIR).exists()
    assert not routecheck.finish_promotion(clean) and _tree(clean) == want  # nothing to finish: untouched
    real = Path.rename
    for k in range(9):  # 3 entries down, the partial directory's rename, 4 entries up, and one past the last
        run = tmp_path / f"cut{k}"
        make(run)
        calls = []

        def rename(self: Path, target: Path, k: int = k, calls: list[int] = calls) -> Path:
            if len(calls) == k:
                raise KeyboardInterrupt
            calls.append(1)
            return real(self, target)

        monkeypatch.setattr(Path, "rename", rename)
        cut = True
        try:
            routecheck.promote(run)
            cut = False
        except KeyboardInterrupt:
            pass
        monkeypatch.setattr(Path, "rename", real)
        assert routecheck.finish_promotion(run) is cut, k
        assert _tree(run) == want, k
        assert not (run / "plain.partial").exists() and not (run / routecheck.TRIAL_DIR).exists()
