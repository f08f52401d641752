"""Tuning figures of the low-level controller, with PASS/FAIL against the targets, and a plot.

    python eval/tune_controller.py [--plot PNG] [--legacy | --set FIELD=VALUE ...]

Flies (native controller, default DroneConfig, i.e. the agile envelope derived from the airframe,
:mod:`drone_nav.config.envelope`): a 3 s hover at 1 m from a start at 0.7 m; a 0 -> 5 m/s step along x
(5 s); a 0 -> 10 m/s step (6 s); and the envelope targets of issue 13: 0 -> 10 m/s and 10 -> 0 m/s along
x and along a diagonal, each with 10-90 % rise <= 1.2 s, overshoot <= 5 %, altitude error <= 0.15 m.
``--legacy`` flies the envelope before issue 13 instead; ``--set FIELD=VALUE ...`` a candidate with those
:class:`~drone_nav.config.ControllerConfig` fields replaced (the config's checks apply), drawn only where
``--plot`` says. Measurements come from :mod:`drone_nav.analysis`, the same code the controller tests use.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from drone_nav import names
from drone_nav.airframe import build_airframe_model
from drone_nav.analysis import StepResponse, along, fly_step_response, step_metrics, tracking_metrics
from drone_nav.config import ConfigError, ControllerConfig, DroneConfig
from drone_nav.sim import Simulation

PLOT = Path("docs/figures/controller_step.png")
"""The step-response figure of docs/controller.md."""


def _row(name: str, value: float, unit: str, target: str, ok: bool) -> str:
    return f"{name:<34} {value:>10.4f} {unit:<6} {target:<12} {'PASS' if ok else 'FAIL'}"


def _plot(path: Path, runs: list[tuple[str, float, StepResponse]], w_hover: float, w_max: float) -> None:
    fig, axes = plt.subplots(3, len(runs), figsize=(4.5 * len(runs), 8), sharex="col", squeeze=False)
    for col, (title, target, r) in enumerate(runs):
        ax = axes[0, col]
        ax.plot(r.t, np.hypot(r.vel[:, 0], r.vel[:, 1]), label="|v_xy|")
        ax.plot(r.t, r.vel[:, 0], lw=0.8, label="v_x")
        ax.plot(r.t, r.vel[:, 1], lw=0.8, label="v_y")
        ax.axhline(target, color="k", ls="--", lw=0.8, label="setpoint speed")
        ax.set_ylabel("velocity (m/s)")
        ax.set_title(title)
        ax.legend(loc="lower right")
        ax = axes[1, col]
        ax.plot(r.t, r.pos[:, 2])
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_ylabel("altitude (m)")
        ax = axes[2, col]
        for i in range(4):
            ax.plot(r.t, r.rotor_speeds[:, i], lw=0.9, label=f"rotor {i + 1}")
        ax.axhline(w_hover, color="k", ls=":", lw=0.8, label="hover")
        ax.axhline(w_max, color="r", ls="--", lw=0.8, label="max")
        ax.set_ylabel("rotor speed (rad/s)")
        ax.set_xlabel("time since step (s)")
        ax.legend(loc="lower right", fontsize=7, ncol=3)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", type=Path, default=None,
                        help=f"where to draw the step responses (default: {PLOT} for the default config, none for "
                             "--legacy or --set)")
    parser.add_argument("--legacy", action="store_true", help="the legacy envelope (35 deg, 6.5 m/s^2)")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="fly a candidate: ControllerConfig fields replaced, in the field's own units "
                             "(e.g. max_rate_rp=3.14 rad/s, kp_att_rp=9, kp_rate=28,28,12 per axis)")
    args = parser.parse_args()

    cfg = DroneConfig(controller=ControllerConfig.from_dict(None)) if args.legacy else DroneConfig()
    if args.set:
        changes: dict[str, float | tuple[float, ...]] = {}
        for item in args.set:
            field, _, value = item.partition("=")
            if field not in {f.name for f in dataclasses.fields(ControllerConfig)} or not value:
                parser.error(f"--set {item!r}: need FIELD=VALUE with FIELD a ControllerConfig field")
            try:
                nums = tuple(float(x) for x in value.split(","))
            except ValueError:
                parser.error(f"--set {item!r}: {value!r} is not a number (or, for a per-axis field, numbers "
                             "separated by commas)")
            per_axis = isinstance(getattr(cfg.controller, field), tuple)
            if not per_axis and len(nums) != 1:
                parser.error(f"--set {item!r}: {field} takes one number")
            changes[field] = nums if per_axis else nums[0]
        try:
            cfg = dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, **changes))
        except (ConfigError, TypeError, ValueError) as err:
            parser.error(f"--set: {err}")
    model = build_airframe_model(cfg)
    m_total = float(model.body_subtreemass[model.body(names.BODY).id])
    w_hover = cfg.airframe.hover_omega(cfg.sim.gravity, m_total)
    rows: list[str] = []
    ok_all = True

    def add(name: str, value: float, unit: str, target: str, ok: bool) -> None:
        nonlocal ok_all
        ok_all &= ok
        rows.append(_row(name, value, unit, target, ok))

    # Hover: start 30 cm low, hold 1 m.
    sim = Simulation(model, cfg)
    sim.reset(pos=(0.0, 0.0, 0.7), z_sp=1.0)
    sim.step(round(3.0 / cfg.sim.timestep))
    z_err = abs(sim.pos[2] - 1.0)
    w_dev = float(np.max(np.abs(sim.rotor_speeds - w_hover)) / w_hover)
    add("hover |z - 1 m| after 3 s", z_err * 100, "cm", "< 2 cm", z_err < 0.02)
    add("hover rotor-speed deviation", w_dev * 100, "%", "< 1 %", w_dev < 0.01)

    r5 = fly_step_response(cfg, 5.0, 5.0, model=model)
    m5 = step_metrics(r5.t, r5.vel[:, 0], 5.0)
    t5 = tracking_metrics(r5, z_ref=1.0)
    add("5 m/s step: rise time 10-90 %", m5["rise_time"], "s", "< 0.8 s", m5["rise_time"] < 0.8)
    add("5 m/s step: overshoot", m5["overshoot"] * 100, "%", "< 10 %", m5["overshoot"] < 0.10)
    add("5 m/s step: steady-state error", m5["steady_state_error"] * 100, "%", "< 2 %",
        m5["steady_state_error"] < 0.02)
    add("5 m/s step: altitude deviation", t5["altitude_deviation"] * 100, "cm", "< 10 cm",
        t5["altitude_deviation"] < 0.10)
    add("5 m/s step: max |yaw|", math.degrees(t5["yaw_deviation"]), "deg", "< 2 deg",
        t5["yaw_deviation"] < math.radians(2.0))

    r10 = fly_step_response(cfg, 10.0, 6.0, model=model)
    m10 = step_metrics(r10.t, r10.vel[:, 0], 10.0)
    t10 = tracking_metrics(r10, z_ref=1.0)
    held = float(np.max(np.abs(r10.vel[r10.t >= 4.0, 0] - 10.0)) / 10.0)
    add("10 m/s: max |v - 10| after 4 s", held * 100, "%", "< 2 %", held < 0.02)
    add("10 m/s: rise time 10-90 %", m10["rise_time"], "s", "(info)", True)
    add("10 m/s: overshoot", m10["overshoot"] * 100, "%", "(info)", True)
    add("10 m/s: altitude deviation", t10["altitude_deviation"] * 100, "cm", "< 10 cm",
        t10["altitude_deviation"] < 0.10)
    add("10 m/s: peak rotor speed", float(r10.rotor_speeds.max()), "rad/s", f"<= {cfg.airframe.omega_max:g}",
        float(r10.rotor_speeds.max()) <= cfg.airframe.omega_max)

    # The envelope targets: accelerate and brake at 10 m/s, along x and along a diagonal.
    steps: list[tuple[str, float, StepResponse]] = []
    for name, v0, v1, heading in (("0 -> 10 m/s (x)", 0.0, 10.0, 0.0), ("0 -> 10 m/s (diag)", 0.0, 10.0, math.pi / 4),
                                  ("10 -> 0 m/s (x)", 10.0, 0.0, 0.0),
                                  ("10 -> 0 m/s (diag)", 10.0, 0.0, -3 * math.pi / 4)):
        r = fly_step_response(cfg, v1, 4.0, hover_time=5.0 if v0 else 1.0, heading=heading, v_start=v0, model=model)
        m = step_metrics(r.t, along(r, heading), v1)
        dz = tracking_metrics(r, z_ref=1.0)["altitude_deviation"]
        add(f"{name}: rise 10-90 %", m["rise_time"], "s", "<= 1.2 s", m["rise_time"] <= 1.2)
        add(f"{name}: overshoot", m["overshoot"] * 100, "%", "<= 5 %", m["overshoot"] <= 0.05)
        add(f"{name}: altitude error", dz * 100, "cm", "<= 15 cm", dz <= 0.15)
        if heading:
            steps.append((name, v1, r))
    env = cfg.controller.envelope(cfg.airframe, cfg.sim.gravity)

    which = ("legacy" if args.legacy else "default") + (" with " + " ".join(args.set) if args.set else "")
    print(f"Controller tuning figures ({which} DroneConfig; hover speed {w_hover:.2f} rad/s, m = {m_total:.3f} kg)")
    print(f"airframe envelope: thrust/weight {env.thrust_to_weight:.3f}, usable collective/weight "
          f"{env.collective_to_weight:.3f}, hold tilt {math.degrees(env.hold_tilt):.1f} deg -> a_max "
          f"{env.max_acc_xy:.2f} m/s^2; in use: max_acc_xy {cfg.controller.max_acc_xy:g} m/s^2, max_tilt "
          f"{math.degrees(cfg.controller.max_tilt):.1f} deg")
    print(f"{'figure':<34} {'value':>10} {'unit':<6} {'target':<12} result")
    print("-" * 72)
    print("\n".join(rows))
    print("-" * 72)
    print("ALL PASS" if ok_all else "SOME TARGETS MISSED")

    plot = args.plot if args.plot is not None or args.legacy or args.set else PLOT
    if plot is not None:
        _plot(plot, [("0 -> 5 m/s step (x)", 5.0, r5), ("0 -> 10 m/s step (x)", 10.0, r10), *steps], w_hover,
              cfg.airframe.omega_max)
        print(f"plot: {plot}")
    return 0 if ok_all else 1


if __name__ == "__main__":
    raise SystemExit(main())
