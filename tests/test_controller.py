"""The cascaded controller flying the real MuJoCo airframe: hover, velocity steps, determinism, limits.

Flight figures are measured with :mod:`drone_nav.analysis` (shared with ``eval/tune_controller.py``).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from drone_nav import names
from drone_nav.airframe import build_airframe_model
from drone_nav.analysis import StepResponse, fly_step_response, step_metrics, tracking_metrics
from drone_nav.config import AirframeConfig, ConfigError, ControllerConfig, DroneConfig, SimConfig
from drone_nav.control import layout, reference
from drone_nav.control.cascade import yaw_of
from drone_nav.sim import BatchSimulation, SetpointError, Simulation


@pytest.fixture(scope="module")
def cfg() -> DroneConfig:
    return DroneConfig()


@pytest.fixture(scope="module")
def model(cfg: DroneConfig) -> mujoco.MjModel:
    return build_airframe_model(cfg)


def _state(sim: Simulation) -> np.ndarray:
    """Physical state (time, qpos, qvel) and controller state, one flat copy."""
    d = sim.data
    return np.concatenate([[d.time], d.qpos, d.qvel, d.userdata])


# A 5 s flight that changes every setpoint: (time s, vx m/s, vy m/s, z m or None, yaw rad or None).
SCHEDULE = (
    (0.0, 2.0, 0.0, None, None),
    (1.0, 2.0, -1.5, 1.6, None),
    (2.0, -1.0, 1.0, None, 1.2),
    (3.0, 0.0, 3.0, 0.8, -0.7),
    (4.0, 4.0, 0.0, None, None),
)


def _fly_schedule(sim: Simulation, duration: float = 5.0) -> np.ndarray:
    """Fly :data:`SCHEDULE` from a reset at (0, 0, 1); positions after every physics step, (n, 3) m."""
    sim.reset(pos=(0.0, 0.0, 1.0))
    dt = sim.cfg.sim.timestep
    changes = {round(t / dt): (vx, vy, z, yaw) for t, vx, vy, z, yaw in SCHEDULE}
    out = np.empty((round(duration / dt), 3))
    for k in range(out.shape[0]):
        if k in changes:
            vx, vy, z, yaw = changes[k]
            sim.set_setpoint(vx, vy, z=z, yaw=yaw)
        sim.step(1)
        out[k] = sim.pos
    return out


# ---- hover ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("z0", [1.0, 0.7])
def test_hover_equilibrium(cfg: DroneConfig, model: mujoco.MjModel, z0: float) -> None:
    sim = Simulation(model, cfg)
    sim.reset(pos=(0.0, 0.0, z0), z_sp=1.0)
    sim.step(3000)
    m_total = model.body_subtreemass[model.body(names.BODY).id]
    w_hover = math.sqrt(m_total * cfg.sim.gravity / (4.0 * cfg.airframe.kf))
    assert abs(sim.pos[2] - 1.0) < 0.02
    np.testing.assert_allclose(sim.rotor_speeds, w_hover, rtol=0.01)
    np.testing.assert_allclose(sim.pos[:2], 0.0, atol=1e-6)


# ---- velocity steps ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def step5(cfg: DroneConfig, model: mujoco.MjModel) -> StepResponse:
    return fly_step_response(cfg, 5.0, 5.0, model=model)


def test_step_5ms_response(step5: StepResponse) -> None:
    m = step_metrics(step5.t, step5.vel[:, 0], 5.0)
    assert m["rise_time"] < 0.8
    assert m["overshoot"] < 0.10
    assert m["steady_state_error"] < 0.02


def test_step_5ms_leaves_altitude_and_heading(step5: StepResponse) -> None:
    tr = tracking_metrics(step5, z_ref=1.0, yaw_ref=0.0)
    assert tr["altitude_deviation"] < 0.10
    assert tr["yaw_deviation"] < math.radians(2.0)


def test_10ms_reached_and_held(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    r = fly_step_response(cfg, 10.0, 6.0, model=model)
    held = r.vel[r.t >= 4.0, 0]
    assert held.size > 0
    assert np.max(np.abs(held - 10.0)) < 0.02 * 10.0
    assert tracking_metrics(r, z_ref=1.0)["altitude_deviation"] < 0.10


def test_step_metrics_on_a_known_curve() -> None:
    """First-order lag v = 1 - exp(-t/tau): rise time tau ln 9, no overshoot, no steady-state error."""
    tau = 0.2
    t = np.linspace(0.0, 5.0, 50001)
    m = step_metrics(t, 2.0 * (1.0 - np.exp(-t / tau)), 2.0)
    assert m["rise_time"] == pytest.approx(tau * math.log(9.0), abs=1e-4)
    assert m["overshoot"] == 0.0
    assert m["steady_state_error"] < 1e-9
    # Second-order underdamped: overshoot exp(-pi zeta / sqrt(1 - zeta^2)).
    zeta, wn = 0.5, 5.0
    wd = wn * math.sqrt(1 - zeta**2)
    x = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    assert step_metrics(t, x, 1.0)["overshoot"] == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)),
                                                                 abs=1e-4)


# ---- native == reference; independence; determinism ----------------------------------------------
def test_native_matches_reference(cfg: DroneConfig, model: mujoco.MjModel, restore_native: None) -> None:
    native_pos = _fly_schedule(Simulation(model, cfg))
    sim = Simulation(model, cfg)  # installs the native dispatcher ...
    reference.install()  # ... which the reference replaces for this flight
    ref_pos = _fly_schedule(sim)
    assert np.max(np.abs(native_pos - ref_pos)) < 1e-6
    # The schedule really flew: every setpoint axis moved the drone.
    assert np.ptp(native_pos[:, 0]) > 1.0 and np.ptp(native_pos[:, 1]) > 1.0 and np.ptp(native_pos[:, 2]) > 0.3


def test_two_simulations_interleaved_are_independent(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    def solo(vx: float, vy: float, z: float, n: int) -> np.ndarray:
        s = Simulation(model, cfg)
        s.set_setpoint(vx, vy, z=z)
        out = []
        for _ in range(n):
            s.step(1)
            out.append(_state(s))
        return np.array(out)

    n = 1500
    a_solo, b_solo = solo(3.0, 0.0, 1.0, n), solo(-1.0, 2.0, 1.5, n)
    a, b = Simulation(model, cfg), Simulation(model, cfg)
    a.set_setpoint(3.0, 0.0, z=1.0)
    b.set_setpoint(-1.0, 2.0, z=1.5)
    a_out, b_out = [], []
    for _ in range(n):
        a.step(1)
        b.step(1)
        a_out.append(_state(a))
        b_out.append(_state(b))
    np.testing.assert_array_equal(np.array(a_out), a_solo)
    np.testing.assert_array_equal(np.array(b_out), b_solo)
    assert not np.array_equal(a_solo, b_solo)


BATCH_SETPOINTS = ((2.0, 0.0, 1.0), (2.0, 1.0, 1.4), (-1.0, 3.0, 0.8))
"""(vx, vy, z) for sim 0, each held for 25 control periods; sim i flies vxy * (1 + 0.5 i)."""


def _fly_batch(model: mujoco.MjModel, cfg: DroneConfig, nthread: int, nsim: int = 4) -> np.ndarray:
    b = BatchSimulation(model, nsim, nthread, cfg)
    b.step_control(1)  # one hover period first: see test_setpoint_right_after_reset_batch_vs_solo
    out = []
    scale = 1.0 + 0.5 * np.arange(nsim)[:, None]
    for vx, vy, z in BATCH_SETPOINTS:
        b.set_setpoints(scale * np.array([[vx, vy]]), z=np.full(nsim, z))
        for _ in range(25):
            b.step_control(1)
            out.append(np.concatenate([b.time[:, None], b.qpos, b.qvel, b.userdata], axis=1).copy())
    return np.array(out)  # (T, nsim, state)


def _fly_solo_like_batch(model: mujoco.MjModel, cfg: DroneConfig, sim_index: int) -> np.ndarray:
    s = Simulation(model, cfg)
    s.step_control(1)
    out = []
    for vx, vy, z in BATCH_SETPOINTS:
        s.set_setpoint(vx * (1.0 + 0.5 * sim_index), vy * (1.0 + 0.5 * sim_index), z=z)
        for _ in range(25):
            s.step_control(1)
            out.append(_state(s))
    return np.array(out)


def test_batch_thread_count_and_solo_agree_bitwise(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    one = _fly_batch(model, cfg, nthread=1)
    two = _fly_batch(model, cfg, nthread=2)
    np.testing.assert_array_equal(one, two)
    for i in (0, 3):
        np.testing.assert_array_equal(one[:, i], _fly_solo_like_batch(model, cfg, i))
    assert not np.array_equal(one[:, 0], one[:, 1])


def test_setpoint_right_after_reset_batch_vs_solo(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    b = BatchSimulation(model, 1, 1, cfg)
    b.set_setpoints(np.array([[2.0, 0.0]]))
    s = Simulation(model, cfg)
    s.set_setpoint(2.0, 0.0)
    b.step_control(1)
    s.step_control(1)
    np.testing.assert_allclose(b.qvel[0], s.data.qvel, rtol=0, atol=1e-12)


def test_extra_mj_forward_does_not_change_trajectory(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    def fly(extra_forwards: int) -> np.ndarray:
        s = Simulation(model, cfg)
        s.set_setpoint(3.0, -2.0, z=1.5, yaw=0.5)
        out = []
        for _ in range(1500):
            s.step(1)
            for _ in range(extra_forwards):
                mujoco.mj_forward(model, s.data)
            out.append(np.concatenate([[s.data.time], s.data.qpos, s.data.qvel]))
        return np.array(out)

    # Bitwise: the loops run from time, so a forward at the same time only does early what mj_step would do.
    np.testing.assert_array_equal(fly(0), fly(3))


# ---- validation and limits -----------------------------------------------------------------------
def test_loop_rates_must_divide() -> None:
    with pytest.raises(ConfigError, match="velocity_hz") as exc:
        DroneConfig(controller=ControllerConfig(velocity_hz=33))
    assert exc.value.field == "velocity_hz"


def test_negative_mass_rejected() -> None:
    with pytest.raises(ConfigError, match=r"AirframeConfig\.mass") as exc:
        AirframeConfig(mass=-1)
    assert exc.value.field == "mass"


def test_physics_rate_must_be_a_multiple_of_the_rate_loop() -> None:
    sim = SimConfig(timestep=0.0015)  # valid on its own
    with pytest.raises(ConfigError, match="rate_hz") as exc:
        DroneConfig(sim=sim)
    assert exc.value.field == "rate_hz"


def test_nan_setpoint_raises(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    sim = Simulation(model, cfg)
    before = sim.state.copy()
    for bad in ({"vx": math.nan, "vy": 0.0}, {"vx": 0.0, "vy": 0.0, "z": math.nan},
                {"vx": 0.0, "vy": 0.0, "yaw": math.inf}):
        with pytest.raises(SetpointError):
            sim.set_setpoint(**bad)
    np.testing.assert_array_equal(sim.state, before)
    b = BatchSimulation(model, 2, 1, cfg)
    with pytest.raises(SetpointError):
        b.set_setpoints(np.array([[0.0, math.nan], [0.0, 0.0]]))


def test_rotor_speeds_stay_in_range_under_aggressive_command(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    sim = Simulation(model, cfg)
    sim.set_setpoint(30.0, -30.0, z=6.0, yaw=3.0)
    speeds, setpoints = [], []
    for _ in range(3000):
        sim.step(1)
        speeds.append(sim.rotor_speeds)
        setpoints.append(sim.state[layout.S_WSP:layout.S_WSP + 4].copy())
    w, wsp = np.array(speeds), np.array(setpoints)
    w_max = cfg.airframe.omega_max
    assert w.min() >= 0.0 and w.max() <= w_max
    assert wsp.min() >= 0.0 and wsp.max() <= w_max
    assert w.max() > 0.99 * w_max  # the command really saturated the rotors
    thrust_max = cfg.airframe.max_thrust
    assert sim.thrusts.min() >= 0.0 and sim.thrusts.max() <= thrust_max * (1 + 1e-9)


def test_drop_onto_floor_latches_contact(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    sim = Simulation(model, cfg)
    sim.reset(pos=(0.0, 0.0, 0.2), z_sp=-1.0)
    assert not sim.contact
    touched = False
    for _ in range(2000):
        sim.step(1)
        touched |= sim.data.ncon > 0
    assert touched and sim.contact
    sim.set_setpoint(0.0, 0.0, z=1.0)  # climb away: the flag stays latched until reset
    sim.step(3000)
    assert sim.data.ncon == 0 and sim.pos[2] > 0.9
    assert sim.contact
    sim.reset(pos=(0.0, 0.0, 1.0))
    assert not sim.contact


def test_heading_reported_by_yaw_of(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    sim = Simulation(model, cfg)
    sim.reset(pos=(0.0, 0.0, 1.0), yaw=0.4)
    sim.step(2000)
    assert yaw_of(*sim.quat) == pytest.approx(0.4, abs=1e-3)


def test_velocity_step_with_large_yaw_change(cfg: DroneConfig, model: mujoco.MjModel) -> None:
    sim = Simulation(model, cfg)
    sim.set_setpoint(5.0, 0.0, yaw=3.0)
    z_min = math.inf
    for _ in range(4000):
        sim.step(1)
        z_min = min(z_min, sim.pos[2])
    assert z_min > 0.9  # tilt priority: the heading change costs < 10 cm of altitude
    assert sim.pos[0] > 15.0 and abs(sim.pos[1]) < 0.3
    assert yaw_of(*sim.quat) == pytest.approx(3.0, abs=0.02)


@pytest.mark.parametrize(("mean", "std"), [(0.0, 0.1), (0.0, 0.707), (0.5, 0.1), (0.5, 0.707)])
def test_altitude_holds_under_jittery_velocity_commands(mean: float, std: float) -> None:
    """Exploration noise (paper: covariance 0.5, std 0.707 of the action) must not crash the drone.

    32 drones over 8 s in an empty arena, a new random velocity command every 20 ms (action units of
    10 m/s): attitude demands saturate the rotors, and the mixer keeps the collective first.
    """
    from drone_nav.envs.core import NavCore
    from drone_nav.world import World

    world = World(name="empty", bounds=np.array([-60.0, -60.0, 60.0, 60.0]), start=np.array([0.0, 0.0, 1.0]),
                  goal=np.array([50.0, 50.0, 1.0]), goal_radius=0.5)
    core = NavCore(world, 32, seed=0)
    core.reset()
    rng = np.random.default_rng(0)
    z_min = np.full(32, np.inf)
    for _ in range(400):
        _, _, _, code = core.step(mean + rng.normal(0.0, std, (32, 2)))
        z_min = np.minimum(z_min, core.sim.pos[:, 2])
        assert not np.any(code == 2), f"drones {np.flatnonzero(code == 2)} crashed"
    assert z_min.min() > 0.6


def test_hard_braking_and_turns_do_not_upset_the_drone() -> None:
    """Sprint-then-brake manoeuvres (what an obstacle-dodging pilot commands) must not tip the drone over.

    32 drones in an empty arena; every 0.4-1.2 s each gets a new command, alternately a sprint (3-6 m/s)
    and a slow one (0.5-2 m/s), in random directions. Before the mixer gave roll/pitch priority beyond
    the tilt limit, braking from ~3.5 m/s rolled drones on to ~65 degrees and onto the floor.
    """
    from drone_nav.envs.core import NavCore
    from drone_nav.world import World

    world = World(name="empty", bounds=np.array([-80.0, -80.0, 80.0, 80.0]), start=np.array([0.0, 0.0, 1.0]),
                  goal=np.array([70.0, 70.0, 1.0]), goal_radius=0.5)
    n = 32
    core = NavCore(world, n, seed=0)
    core.reset()
    rng = np.random.default_rng(1)
    cmd = np.zeros((n, 2))
    switch = np.zeros(n, dtype=np.int64)
    sprint = np.ones(n, dtype=bool)
    max_tilt = np.zeros(n)
    for t in range(600):
        due = switch <= t
        k = int(due.sum())
        speed = np.where(sprint[due], rng.uniform(3.0, 6.0, k), rng.uniform(0.5, 2.0, k))
        ang = rng.uniform(-np.pi, np.pi, k)
        cmd[due] = np.stack([np.cos(ang), np.sin(ang)], axis=1) * speed[:, None] / 10.0
        switch[due] = t + rng.integers(20, 61, k)
        sprint[due] = ~sprint[due]
        _, _, _, code = core.step(cmd)
        q = core.sim.qpos[:, 3:7]
        max_tilt = np.maximum(max_tilt, np.degrees(np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1))))
        assert not np.any(code == 2), f"drones {np.flatnonzero(code == 2)} crashed (max tilt {max_tilt.max():.0f} deg)"
    assert max_tilt.max() < 60.0, f"max tilt {max_tilt.max():.1f} deg"


def test_the_tuning_script_flies_a_candidate_and_refuses_an_unknown_field(tmp_path) -> None:
    """eval/tune_controller.py --set: a 180 deg/s rate limit (the default is 120) sinks the drone 0.28 m on the
    diagonal brake (target 0.15 m, the reason for the default), so the candidate misses its targets; no plot unless
    asked for; a field the controller has not, a value its config refuses and a wrong count are refused (one line,
    exit 2) before anything flies."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "eval" / "tune_controller.py"
    run = subprocess.run([sys.executable, str(script), "--set", f"max_rate_rp={math.radians(180.0)}"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 1, run.stdout + run.stderr
    brake = next(line for line in run.stdout.splitlines() if line.startswith("10 -> 0 m/s (diag): altitude error"))
    assert brake.split()[-1] == "FAIL" and float(brake.split()[-6]) > 20.0  # cm
    assert "with max_rate_rp=" in run.stdout and not list(tmp_path.rglob("*.png"))
    bad = subprocess.run([sys.executable, str(script), "--set", "max_rate=1"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "'max_rate=1'" in bad.stderr and "ControllerConfig field" in bad.stderr
    for item, says in (("max_tilt=-1", "ControllerConfig.max_tilt: must be in"),  # the config's own check
                       ("kp_rate=28,28", "ControllerConfig.kp_rate: needs 3 values"), ("max_tilt=1,2", "one number")):
        bad = subprocess.run([sys.executable, str(script), "--set", item], capture_output=True, text=True, timeout=120)
        assert bad.returncode == 2 and says in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
