"""The quadrotor as an MjSpec (from ``assets/iris.xml``) with every parameter taken from the config.

``airframe_spec(cfg)`` gives an editable spec (worlds add their geoms to it); after compiling,
``write_params(model, cfg)`` fills the two parameter vectors the native controller reads.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from drone_nav import names
from drone_nav.config import DroneConfig
from drone_nav.control import layout as L
from drone_nav.control.cascade import MIX_Y

ROTOR_HALF_THICKNESS = 0.005
"""Half thickness of the rotor disks (collision and inertia), m."""


def assets_dir() -> Path:
    """Directory holding the MJCF assets (installed wheel: ``drone_nav/assets``; source tree: ``assets/``)."""
    here = Path(__file__).resolve().parent
    for cand in (here / "assets", here.parent / "assets"):
        if (cand / "iris.xml").is_file():
            return cand
    raise FileNotFoundError(f"drone_nav: iris.xml not found in {here / 'assets'} or {here.parent / 'assets'}")


def hub_positions(cfg: DroneConfig) -> np.ndarray:
    """Rotor hub positions in the body frame, (4, 3) m, in the Eq. (10) order (FL, FR, RR, RL)."""
    a = cfg.airframe.arm_xy
    h = cfg.airframe.rotor_height
    return np.array([[a, a, h], [a, -a, h], [-a, -a, h], [-a, a, h]])


def rotor_inertia(cfg: DroneConfig) -> np.ndarray:
    """Principal inertia of one rotor disk about its hub, (3,) kg m^2 (thin disk, thickness
    2 * ROTOR_HALF_THICKNESS)."""
    af = cfg.airframe
    ixx = af.rotor_mass * (3.0 * af.rotor_radius**2 + (2.0 * ROTOR_HALF_THICKNESS) ** 2) / 12.0
    return np.array([ixx, ixx, 0.5 * af.rotor_mass * af.rotor_radius**2])


def rigid_body(cfg: DroneConfig) -> tuple[float, np.ndarray, np.ndarray]:
    """The frame and its four rotors welded together as one rigid body: mass (kg), centre of mass (3,) m
    in the body frame, and the inertia tensor about it along the body axes (3, 3) kg m^2 (parallel axes).

    The rotors are rigidly attached (no joints), so one body with these properties has exactly the
    dynamics of a frame body with four welded rotor bodies; MuJoCo's kinematics, inertia and force passes
    then run over one body instead of five (about 1.25x faster physics steps, docs/performance.md).
    """
    af = cfg.airframe
    hubs = hub_positions(cfg)
    mass = af.mass + 4.0 * af.rotor_mass
    com = af.rotor_mass * hubs.sum(axis=0) / mass  # the frame's own centre of mass is the body origin
    inertia = np.diag(np.asarray(af.inertia, float)) + af.mass * (com @ com * np.eye(3) - np.outer(com, com))
    for hub in hubs:
        r = hub - com
        inertia += np.diag(rotor_inertia(cfg)) + af.rotor_mass * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def airframe_spec(cfg: DroneConfig | None = None) -> mujoco.MjSpec:
    """Load ``iris.xml`` and overwrite its physical parameters with ``cfg`` (default config).

    The drone is one body: the frame with the four rotors' masses and inertias folded in
    (:func:`rigid_body`) and their thrust sites at the hubs.
    """
    cfg = DroneConfig() if cfg is None else cfg
    af = cfg.airframe
    spec = mujoco.MjSpec.from_file(str(assets_dir() / "iris.xml"))
    spec.option.timestep = cfg.sim.timestep
    spec.option.gravity = [0.0, 0.0, -cfg.sim.gravity]
    spec.option.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    }[cfg.sim.integrator]
    spec.nuserdata = L.STATE_SIZE
    body = spec.body(names.BODY)
    mass, com, inertia = rigid_body(cfg)
    if np.any(np.abs(inertia - np.diag(np.diag(inertia))) > 1e-15):  # hubs symmetric in x and y
        raise ValueError("drone_nav: the rotor layout gives a non-diagonal inertia tensor")
    body.mass = mass
    body.ipos = com.tolist()
    body.inertia = np.diag(inertia).tolist()
    body.explicitinertial = True
    spec.geom(names.FRAME_GEOM).size = [0.5 * af.body_size[0], 0.5 * af.body_size[1], 0.5 * af.body_size[2]]
    for i, hub in enumerate(hub_positions(cfg)):
        spec.site(names.ROTOR_SITES[i]).pos = hub.tolist()
        disk = spec.geom(names.ROTOR_GEOMS[i])
        disk.pos = hub.tolist()
        disk.size = [af.rotor_radius, ROTOR_HALF_THICKNESS, 0.0]
        act = spec.actuator(names.THRUST_ACTUATORS[i])
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, MIX_Y[i] * af.km]
        act.ctrlrange = [0.0, af.max_thrust * (1.0 + 1e-9)]
    spec.numerics[0].size = L.ROTOR_SIZE
    spec.numerics[1].size = L.CTRL_SIZE
    return spec


def write_params(model: mujoco.MjModel, cfg: DroneConfig | None = None) -> None:
    """Fill the rotor and controller parameter vectors of a compiled model (in place).

    The controller's nominal mass is the compiled total mass of the drone's subtree (frame + rotors); the
    rotor model gets the body's centre of mass (where MuJoCo applies its drag wrench).
    """
    cfg = DroneConfig() if cfg is None else cfg
    af, cc = cfg.airframe, cfg.controller
    if model.numeric(0).name != names.ROTOR_PARAMS or model.numeric(1).name != names.CONTROL_PARAMS:
        raise ValueError(f"model's first two numerics must be {names.ROTOR_PARAMS!r}, {names.CONTROL_PARAMS!r}")
    jnt = model.joint(names.JOINT)
    body_id = model.body(names.BODY).id
    rp = np.zeros(L.ROTOR_SIZE)
    rp[L.R_MAGIC], rp[L.R_VERSION] = L.MAGIC, L.VERSION
    rp[L.R_QPOS], rp[L.R_QVEL] = jnt.qposadr[0], jnt.dofadr[0]
    rp[L.R_CTRL] = model.actuator(names.THRUST_ACTUATORS[0]).id
    rp[L.R_BODY] = body_id
    rp[L.R_KF], rp[L.R_KM], rp[L.R_WMAX] = af.kf, af.km, af.omega_max
    rp[L.R_TAU_UP], rp[L.R_TAU_DOWN] = af.tau_up, af.tau_down
    rp[L.R_DRAG], rp[L.R_ROLL] = af.rotor_drag, af.rolling_moment
    rp[L.R_HUB:L.R_HUB + 12] = hub_positions(cfg).ravel()
    rp[L.R_SPIN:L.R_SPIN + 4] = MIX_Y
    rp[L.R_COM:L.R_COM + 3] = model.body_ipos[body_id]
    for i in range(1, 4):
        if model.actuator(names.THRUST_ACTUATORS[i]).id != rp[L.R_CTRL] + i:
            raise ValueError("thrust actuators must be consecutive, in rotor order")
    cp = np.zeros(L.CTRL_SIZE)
    cp[L.C_MAGIC], cp[L.C_VERSION] = L.MAGIC, L.VERSION
    cp[L.C_P_RATE], cp[L.C_P_ATT], cp[L.C_P_VEL] = 1.0 / cc.rate_hz, 1.0 / cc.attitude_hz, 1.0 / cc.velocity_hz
    cp[L.C_MASS] = model.body_subtreemass[body_id]
    cp[L.C_G] = cfg.sim.gravity
    cp[L.C_JXX:L.C_JZZ + 1] = af.inertia
    cp[L.C_ARM], cp[L.C_KM], cp[L.C_KF], cp[L.C_WMAX] = af.arm_xy, af.km, af.kf, af.omega_max
    cp[L.C_KP_VXY], cp[L.C_KI_VXY], cp[L.C_MAX_AXY], cp[L.C_MAX_TILT] = (
        cc.kp_vel_xy, cc.ki_vel_xy, cc.max_acc_xy, cc.max_tilt)
    cp[L.C_KP_Z], cp[L.C_MAX_VZ], cp[L.C_KP_VZ], cp[L.C_KI_VZ], cp[L.C_MAX_AZ] = (
        cc.kp_z, cc.max_vz, cc.kp_vz, cc.ki_vz, cc.max_acc_z)
    cp[L.C_KP_ATT_RP], cp[L.C_KP_ATT_Y] = cc.kp_att_rp, cc.kp_att_yaw
    cp[L.C_MAX_RATE_RP], cp[L.C_MAX_RATE_Y] = cc.max_rate_rp, cc.max_rate_yaw
    cp[L.C_KP_RATE:L.C_KP_RATE + 3] = cc.kp_rate
    cp[L.C_KI_RATE:L.C_KI_RATE + 3] = cc.ki_rate
    cp[L.C_KD_RATE:L.C_KD_RATE + 3] = cc.kd_rate
    cp[L.C_MAX_RATE_I] = cc.max_rate_integral
    cp[L.C_DEFAULT_ALT] = cc.default_altitude
    cp[L.C_MAX_VXY] = cc.max_vel_xy
    cp[L.C_ATT_RESERVE] = cc.attitude_reserve
    a0, a1 = int(model.numeric_adr[0]), int(model.numeric_adr[1])
    model.numeric_data[a0:a0 + L.ROTOR_SIZE] = rp
    model.numeric_data[a1:a1 + L.CTRL_SIZE] = cp


def build_airframe_model(cfg: DroneConfig | None = None) -> mujoco.MjModel:
    """The drone alone over a floor, compiled, with parameters written."""
    cfg = DroneConfig() if cfg is None else cfg
    model = airframe_spec(cfg).compile()
    write_params(model, cfg)
    return model
