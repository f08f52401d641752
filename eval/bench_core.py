"""Benchmark of the simulation core on the standard arena (34 cylinders, 14 m x 14 m).

    python eval/bench_core.py [--seconds 2.0] [--json OUT.json]

Prints, for the same hover at (0, 0, 1) m:
  * raw ``mj_step`` physics steps/s with no control callback (ctrl held at the hover thrust m g / 4),
  * the same with the native controller in ``mjcb_control``, and their ratio (target >= 0.8),
  * the interpreted reference controller (Python callback), for comparison,
  * control steps/s (one control step = 20 physics steps) for one Simulation and for a 64-simulation
    BatchSimulation on all cores (nthread=0) and on 1 thread (target >= 25,000 control steps/s on 2 cores).
Each figure is the best of 3 timed repeats after a warm-up.

    python eval/bench_core.py --models [--seconds 2.0]

compares one physics step of the full model (as the env runs it) with a bare one-body quad (same mass,
inertia, collision geoms and four site actuators over the same 34 cylinders, no callback) and with the
candidate variants (rotor bodies, sensors on), interleaved, best of 3 (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from drone_nav import names
from drone_nav.airframe import airframe_spec, hub_positions, rigid_body, rotor_inertia, write_params
from drone_nav.config import DroneConfig
from drone_nav.control import native, reference
from drone_nav.sim import BatchSimulation, Simulation

N_CYLINDERS = 34
RADIUS = 0.25
HEIGHT = 3.0
AREA = (0.0, 0.0, 14.0, 14.0)
START_CLEARANCE = 1.0


def arena_model(cfg: DroneConfig, seed: int = 0) -> mujoco.MjModel:
    """The drone plus 34 cylinders (r 0.25 m, h 3 m) scattered over 14 m x 14 m, params written."""
    spec = airframe_spec(cfg)
    _add_cylinders(spec, seed)
    model = spec.compile()
    write_params(model, cfg)
    return model


CPU_LOAD: dict[str, float] = {}
"""Process CPU time / wall time of the best repeat of each :func:`best_rate` call, by label."""


def best_rate(fn: Callable[[], int], repeats: int = 3, label: str = "") -> float:
    """Best items/s of ``fn`` (which returns how many items it did) over ``repeats`` timed calls.

    Also records the CPU load (process CPU s per wall s) of that repeat in :data:`CPU_LOAD` under
    ``label``: about 1 for one busy thread, about nthread when threads really ran in parallel, less
    when other processes took the cores.
    """
    fn()  # warm-up
    best = 0.0
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        n = fn()
        wall = time.perf_counter() - t0
        if n / wall > best:
            best = n / wall
            CPU_LOAD[label] = (time.process_time() - c0) / wall
    return best


def _arena_centres(seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    centres: list[np.ndarray] = []
    while len(centres) < N_CYLINDERS:
        c = rng.uniform(AREA[:2], AREA[2:])
        if np.linalg.norm(c) < START_CLEARANCE + RADIUS:
            continue
        if any(np.linalg.norm(c - o) < 2 * RADIUS + 0.6 for o in centres):
            continue
        centres.append(c)
    return centres


def bare_quad_model(cfg: DroneConfig, seed: int = 0) -> mujoco.MjModel:
    """The reference for what one physics step of this scene needs: one free body with the drone's mass and
    inertia (frame + rotors), its collision geoms (frame box, four rotor disks) and four site actuators,
    over the floor and the same 34 cylinders; no sensors, no visual geoms, no callback, no custom data."""
    af = cfg.airframe
    mass, com, inertia = rigid_body(cfg)
    spec = mujoco.MjSpec()
    spec.option.timestep = cfg.sim.timestep
    spec.option.gravity = [0.0, 0.0, -cfg.sim.gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    wb = spec.worldbody
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20.0, 20.0, 0.05])
    for x, y in _arena_centres(seed):
        wb.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[RADIUS, 0.5 * HEIGHT, 0.0], pos=[x, y, 0.5 * HEIGHT])
    body = wb.add_body(pos=[0.0, 0.0, 1.0], mass=mass, ipos=com.tolist(), inertia=np.diag(inertia).tolist(),
                       explicitinertial=True)
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5 * v for v in af.body_size])
    for i, hub in enumerate(hub_positions(cfg)):
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=hub.tolist(), size=[af.rotor_radius, 0.005, 0.0])
        site = body.add_site(name=f"bare_rotor{i}", pos=hub.tolist())
        spec.add_actuator(target=site.name, trntype=mujoco.mjtTrn.mjTRN_SITE,
                          gear=[0.0, 0.0, 1.0, 0.0, 0.0, 0.016 * (-1) ** i])
    return spec.compile()


def rotor_bodies_model(cfg: DroneConfig, seed: int = 0) -> mujoco.MjModel:
    """The arena model as built before issue 16: the 1.5 kg frame body with four welded 5 g rotor bodies
    carrying the thrust sites (same dynamics as the one-body drone, tests/test_airframe.py)."""
    spec = airframe_spec(cfg)
    body = spec.body(names.BODY)
    body.mass, body.ipos, body.inertia = cfg.airframe.mass, [0.0, 0.0, 0.0], list(cfg.airframe.inertia)
    for i, hub in enumerate(hub_positions(cfg)):
        rotor = body.add_body(name=f"rotor{i + 1}", pos=hub.tolist(), ipos=[0.0, 0.0, 0.0],
                              mass=cfg.airframe.rotor_mass, inertia=rotor_inertia(cfg).tolist(), explicitinertial=True)
        spec.actuator(names.THRUST_ACTUATORS[i]).target = rotor.add_site(name=f"rotor{i + 1}_hub").name
    _add_cylinders(spec, seed)
    model = spec.compile()
    write_params(model, cfg)
    return model


def _add_cylinders(spec: mujoco.MjSpec, seed: int) -> None:
    for i, (x, y) in enumerate(_arena_centres(seed)):
        spec.worldbody.add_geom(
            name=f"{names.OBSTACLE_PREFIX}{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[RADIUS, 0.5 * HEIGHT, 0.0], pos=[x, y, 0.5 * HEIGHT],
            group=names.OBSTACLE_GROUP, contype=1, conaffinity=1, rgba=[0.6, 0.6, 0.65, 1.0],
        )


def model_costs(cfg: DroneConfig, nstep: int, repeats: int = 3) -> dict[str, float]:
    """Physics steps/s of one hovering drone (one MjData, one thread) for the full model as the env runs it
    (sensors off, native controller), the same without the controller, the pre-issue-16 rotor-body model, the
    full model with its sensors on, and the bare one-body quad (ctrl held at m g / 4, no callback).
    Interleaved: each repeat runs every variant once; best of ``repeats``."""
    full = arena_model(cfg)
    full.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR  # as NavCore builds it (EnvConfig.sensors)
    sensors = arena_model(cfg)
    rotors = rotor_bodies_model(cfg)
    rotors.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    bare = bare_quad_model(cfg)
    variants = {  # name: (model, native controller in mjcb_control)
        "full model, native controller": (full, True),
        "full model, no callback": (full, False),
        "rotor bodies (before), native controller": (rotors, True),
        "full model + sensors, native controller": (sensors, True),
        "bare one-body quad, no callback": (bare, False),
    }
    hover = 0.25 * float(full.body_subtreemass[full.body(names.BODY).id]) * cfg.sim.gravity
    datas = {k: mujoco.MjData(m) for k, (m, _) in variants.items()}
    best = dict.fromkeys(variants, 0.0)

    def run(name: str) -> float:
        m, callback = variants[name]
        d = datas[name]
        mujoco.mj_resetData(m, d)
        d.qpos[:3] = [0.0, 0.0, 1.0]
        if m.nuserdata >= 5:  # drone_nav model: a hover setpoint at 1 m
            d.userdata[2], d.userdata[4] = 1.0, 1.0
        d.ctrl[:] = hover
        if callback:
            native.install()
        else:
            mujoco.set_mjcb_control(None)
        mujoco.mj_step(m, d, 200)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep)
        rate = nstep / (time.perf_counter() - t0)
        native.install()
        return rate

    for name in variants:
        run(name)  # warm-up
    for _ in range(repeats):
        for name in variants:
            best[name] = max(best[name], run(name))
    return best


def print_model_costs(best: dict[str, float]) -> None:
    bare = best["bare one-body quad, no callback"]
    print(f"{'physics steps/s, one drone, 1 thread (best of 3, interleaved)':<56} {'steps/s':>10} {'bare/this':>9}")
    for name, rate in best.items():
        print(f"  {name:<54} {rate:>10,.0f} {bare / rate:>9.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per timed repeat")
    parser.add_argument("--nsim", type=int, default=64, help="simulations in the batch")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    parser.add_argument("--models", action="store_true",
                        help="only the model-cost comparison (full model vs bare one-body quad and variants)")
    args = parser.parse_args()
    if args.models:
        cfg = DroneConfig()
        best = model_costs(cfg, round(args.seconds / cfg.sim.timestep))
        print_model_costs(best)
        if args.json is not None:
            args.json.write_text(json.dumps(best, indent=2) + "\n")
        return 0

    cfg = DroneConfig()
    model = arena_model(cfg)
    nstep = round(args.seconds / cfg.sim.timestep)
    per_control = round(cfg.sim.physics_hz / cfg.controller.velocity_hz)
    ncontrol = nstep // per_control
    m_total = float(model.body_subtreemass[model.body(names.BODY).id])
    ctrl_ids = [model.actuator(n).id for n in names.THRUST_ACTUATORS]

    # Same hover state for both raw runs: at rest at (0, 0, 1), every rotor at m g / 4.
    sim = Simulation(model, cfg)

    def hover_from_rest() -> None:
        sim.reset(pos=(0.0, 0.0, 1.0))
        sim.data.ctrl[ctrl_ids] = 0.25 * m_total * cfg.sim.gravity

    def run_physics() -> int:
        hover_from_rest()
        mujoco.mj_step(model, sim.data, nstep)
        return nstep

    mujoco.set_mjcb_control(None)
    raw = best_rate(run_physics, label="raw")
    drift_raw = float(np.linalg.norm(sim.pos - [0.0, 0.0, 1.0]))
    native.install()
    with_native = best_rate(run_physics, label="native")
    drift_native = float(np.linalg.norm(sim.pos - [0.0, 0.0, 1.0]))
    reference.install()
    n_ref = max(nstep // 10, per_control)

    def run_reference() -> int:
        hover_from_rest()
        mujoco.mj_step(model, sim.data, n_ref)
        return n_ref

    with_reference = best_rate(run_reference)
    native.install()

    def run_control() -> int:
        sim.reset(pos=(0.0, 0.0, 1.0))
        sim.set_setpoint(1.0, 0.5)
        sim.step_control(ncontrol)
        return ncontrol

    solo_control = best_rate(run_control)

    batch_rates: dict[int, float] = {}
    for nthread in (0, 1):
        batch = BatchSimulation(model, args.nsim, nthread, cfg)
        vxy = np.tile([1.0, 0.5], (args.nsim, 1))

        def run_batch(batch: BatchSimulation = batch, vxy: np.ndarray = vxy) -> int:
            batch.reset()
            batch.set_setpoints(vxy)
            batch.step_control(ncontrol)
            return ncontrol * batch.nsim

        batch_rates[nthread] = best_rate(run_batch, label=f"batch{nthread}")
        assert not batch.contact.any(), "a benchmark drone touched something"

    ncpu = os.cpu_count() or 1
    results = {
        "machine": f"{platform.processor() or platform.machine()}, {ncpu} CPUs",
        "mujoco": mujoco.__version__,
        "arena": f"{N_CYLINDERS} cylinders r={RADIUS} m h={HEIGHT} m in 14x14 m; ngeom={model.ngeom}",
        "physics_steps_per_s_no_callback": raw,
        "physics_steps_per_s_native": with_native,
        "native_over_raw": with_native / raw,
        "physics_steps_per_s_reference": with_reference,
        "control_steps_per_s_solo": solo_control,
        f"control_steps_per_s_batch{args.nsim}_all_threads": batch_rates[0],
        f"control_steps_per_s_batch{args.nsim}_1_thread": batch_rates[1],
        "hover_drift_m_no_callback": drift_raw,
        "hover_drift_m_native": drift_native,
        "cpu_load": dict(CPU_LOAD),
    }

    def line(name: str, value: str, target: str = "", ok: bool | None = None) -> str:
        verdict = "" if ok is None else ("PASS" if ok else "FAIL")
        return f"{name:<52} {value:>14} {target:<10} {verdict}"

    print(f"Core benchmark: {results['machine']}, MuJoCo {results['mujoco']}")
    print(f"arena: {results['arena']}; {args.seconds:g} s simulated per repeat, best of 3")
    print("-" * 84)
    print(line("physics steps/s, no callback (ctrl = m g / 4)", f"{raw:,.0f}"))
    print(line("physics steps/s, native controller", f"{with_native:,.0f}"))
    ratio = with_native / raw
    print(line("  ratio native / no callback", f"{ratio:.3f}", ">= 0.8", ratio >= 0.8))
    print(line("physics steps/s, reference (Python callback)", f"{with_reference:,.0f}"))
    print(line("  native / reference speed-up", f"{with_native / with_reference:.1f}x"))
    print(line("control steps/s, one Simulation", f"{solo_control:,.0f}"))
    ok_batch = batch_rates[0] >= 25_000 if ncpu >= 2 else None
    print(line(f"control steps/s, Batch {args.nsim} sims, all {ncpu} threads", f"{batch_rates[0]:,.0f}",
               ">= 25,000", ok_batch))
    print(line(f"control steps/s, Batch {args.nsim} sims, 1 thread", f"{batch_rates[1]:,.0f}"))
    print(line("  thread scaling (all / 1)", f"{batch_rates[0] / batch_rates[1]:.2f}x"))
    load = f"{CPU_LOAD['batch0']:.2f} / {CPU_LOAD['batch1']:.2f}"
    print(line("  CPU load, all threads / 1 thread (CPU s per s)", load))
    print(line("hover drift after a repeat, no callback / native (m)", f"{drift_raw:.1e} / {drift_native:.1e}"))
    print("-" * 84)
    if CPU_LOAD["batch0"] < 0.9 * min(ncpu, args.nsim):
        print(f"note: the all-threads batch used {CPU_LOAD['batch0']:.2f} of {ncpu} CPUs: other processes shared "
              "the cores, so the batch figures are lower bounds")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
