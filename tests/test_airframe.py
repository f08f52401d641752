"""The compiled airframe carries exactly the documented values (paper Table 1, corrected inertia)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from drone_nav import names
from drone_nav.airframe import airframe_spec, assets_dir, build_airframe_model
from drone_nav.config import CORRECTED_INERTIA, PAPER_INERTIA, AirframeConfig, ConfigError, DroneConfig

ARM_XY = 0.2555 / math.sqrt(2.0)
"""Documented hub offset along body x and y, m (wheel base 0.511 m, X configuration)."""
HUB_SIGNS = ((1, 1), (1, -1), (-1, -1), (-1, 1))
"""Eq. (10) rotor order: front-left, front-right, rear-right, rear-left (body FLU)."""
YAW_SIGNS = (1.0, -1.0, 1.0, -1.0)
"""Rotors 1 and 3 clockwise from above (yaw reaction +z), 2 and 4 counter-clockwise."""


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_airframe_model(DroneConfig())


@pytest.fixture(scope="module")
def raw_model() -> mujoco.MjModel:
    """assets/iris.xml compiled on its own, without drone_nav rewriting anything."""
    return mujoco.MjModel.from_xml_path(str(assets_dir() / "iris.xml"))


def test_corrected_inertia_is_the_documented_triple() -> None:
    assert CORRECTED_INERTIA == (0.0404399, 0.0515765, 0.0920164)
    ixx, iyy, izz = CORRECTED_INERTIA
    assert ixx + iyy >= izz


ROTOR_MASS = 0.005
ROTOR_DISK = (0.1, 0.01)
"""Documented rotor disk radius and thickness, m."""
HUB_Z = 0.023


def documented_rigid_body() -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and principal inertia of frame + 4 rotor disks from the documented numbers
    (assets/README.md), by the parallel-axis theorem written out per axis."""
    r, t = ROTOR_DISK
    disk_xx, disk_zz = ROTOR_MASS * (3 * r * r + t * t) / 12, ROTOR_MASS * r * r / 2
    mass = 1.5 + 4 * ROTOR_MASS
    cz = 4 * ROTOR_MASS * HUB_Z / mass
    ixx, iyy, izz = CORRECTED_INERTIA
    off_z = 1.5 * cz**2 + 4 * ROTOR_MASS * (HUB_Z - cz) ** 2  # frame and rotors off the joint centre of mass in z
    inertia = np.array([ixx + 4 * disk_xx + 4 * ROTOR_MASS * ARM_XY**2 + off_z,
                        iyy + 4 * disk_xx + 4 * ROTOR_MASS * ARM_XY**2 + off_z,
                        izz + 4 * disk_zz + 4 * ROTOR_MASS * 2 * ARM_XY**2])
    return mass, np.array([0.0, 0.0, cz]), inertia


def test_drone_is_one_body_with_frame_plus_rotor_mass_properties(model: mujoco.MjModel) -> None:
    assert model.nbody == 2  # world and the drone: the rotors have no bodies of their own
    mass, com, inertia = documented_rigid_body()
    body = model.body(names.BODY)
    assert body.mass[0] == pytest.approx(mass, abs=1e-12)
    np.testing.assert_allclose(body.ipos, com, rtol=0, atol=1e-15)
    np.testing.assert_allclose(body.inertia, inertia, rtol=1e-12, atol=0)
    np.testing.assert_allclose(body.iquat, [1, 0, 0, 0], atol=0)  # principal axes = body axes, in order
    assert model.body_subtreemass[body.id] == pytest.approx(1.52, abs=1e-12)


def test_rotor_sites_at_the_hubs_on_the_drone_body(model: mujoco.MjModel) -> None:
    for site, (sx, sy) in zip(names.ROTOR_SITES, HUB_SIGNS, strict=True):
        assert model.site_bodyid[model.site(site).id] == model.body(names.BODY).id
        np.testing.assert_allclose(model.site(site).pos, [sx * ARM_XY, sy * ARM_XY, HUB_Z], rtol=0, atol=1e-12)


def multibody_reference(cfg: DroneConfig) -> mujoco.MjModel:
    """The drone as it was built before issue 16: the 1.5 kg frame body with four welded 5 g rotor bodies
    carrying the thrust sites, parameters written (the rotor model's centre of mass is then the origin)."""
    from drone_nav.airframe import rotor_inertia, write_params

    spec = airframe_spec(cfg)
    body = spec.body(names.BODY)
    body.mass, body.ipos, body.inertia = 1.5, [0.0, 0.0, 0.0], list(CORRECTED_INERTIA)
    for i, (sx, sy) in enumerate(HUB_SIGNS):
        hub = [sx * ARM_XY, sy * ARM_XY, HUB_Z]
        rotor = body.add_body(name=f"ref_rotor{i + 1}", pos=hub, ipos=[0.0, 0.0, 0.0], mass=ROTOR_MASS,
                              inertia=rotor_inertia(cfg).tolist(), explicitinertial=True)
        act = spec.actuator(names.THRUST_ACTUATORS[i])
        site = rotor.add_site(name=f"ref_rotor{i + 1}_site")
        act.target = site.name
    m = spec.compile()
    write_params(m, cfg)
    return m


def test_one_body_has_the_multibody_dynamics(model: mujoco.MjModel) -> None:
    """Same mass matrix and bias forces in a tumbling state, and the same closed-loop flight (native
    controller and rotor drag, whose wrench one body receives at its shifted centre of mass) to rounding."""
    from drone_nav.control import native

    native.install()
    ref = multibody_reference(DroneConfig())
    assert ref.nbody == 6
    q0 = np.array([0.3, -0.2, 1.1, 0.9, 0.1, -0.3, 0.2])
    q0[3:] /= np.linalg.norm(q0[3:])
    v0 = np.array([1.5, -0.7, 0.2, 0.8, -1.1, 0.6])
    runs = []
    for m in (model, ref):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = q0, v0
        mujoco.mj_forward(m, d)
        full = np.zeros((6, 6))
        mujoco.mj_fullM(m, d, full)
        d.userdata[0:5] = [2.0, -1.0, 1.5, 0.0, 1.0]  # vx, vy, z, yaw setpoints, valid
        mujoco.mj_step(m, d, 400)
        runs.append((full, d.qfrc_bias.copy(), d.qpos.copy(), d.qvel.copy()))
    (m1, b1, q1, v1), (m2, b2, q2, v2) = runs
    np.testing.assert_allclose(m1, m2, rtol=0, atol=1e-14)
    np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-8)
    assert np.linalg.norm(v1[:2]) > 0.5  # it flew (drag acted)


def test_actuator_gear_carries_yaw_reaction_signs(model: mujoco.MjModel) -> None:
    max_thrust = 8.54858e-6 * 838.0**2
    for act, sign in zip(names.THRUST_ACTUATORS, YAW_SIGNS, strict=True):
        a = model.actuator(act)
        np.testing.assert_allclose(a.gear, [0, 0, 1, 0, 0, sign * 0.016], rtol=0, atol=1e-15)
        assert a.ctrlrange[0] == 0.0
        assert a.ctrlrange[1] == pytest.approx(max_thrust, rel=1e-8)


def test_physics_options(model: mujoco.MjModel) -> None:
    assert model.opt.timestep == 0.001
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81])
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def test_sensors_exist_by_name_with_dims(model: mujoco.MjModel) -> None:
    dims = {names.GYRO: 3, names.ACCELEROMETER: 3, names.ORIENTATION: 4, names.POSITION: 3, names.VELOCITY: 3}
    for name, dim in dims.items():
        assert model.sensor(name).dim[0] == dim, name
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    np.testing.assert_allclose(d.sensor(names.ORIENTATION).data, [1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(d.sensor(names.POSITION).data, [0, 0, 1], atol=1e-12)


# ---- doc consistency: the raw MJCF carries the same numbers as the config-built model --------------
def test_raw_mjcf_compiles_with_documented_values(raw_model: mujoco.MjModel, model: mujoco.MjModel) -> None:
    m = raw_model
    assert m.opt.timestep == model.opt.timestep
    np.testing.assert_array_equal(m.opt.gravity, model.opt.gravity)
    assert m.opt.integrator == model.opt.integrator
    assert m.nuserdata == model.nuserdata
    np.testing.assert_array_equal(m.numeric_size, model.numeric_size)
    for f in ("body_mass", "body_subtreemass", "actuator_gear", "geom_size"):
        np.testing.assert_array_equal(getattr(m, f), getattr(model, f), err_msg=f)
    # The MJCF prints 6 significant digits (the one body's inertia and centre of mass, ctrlrange).
    np.testing.assert_allclose(m.body_inertia, model.body_inertia, rtol=1e-5, atol=0)
    np.testing.assert_allclose(m.body_ipos, model.body_ipos, rtol=1e-5, atol=0)
    np.testing.assert_allclose(m.actuator_ctrlrange, model.actuator_ctrlrange, rtol=1e-6, atol=0)
    for i in range(m.nsensor):
        assert m.sensor(i).name == model.sensor(i).name
        assert m.sensor_type[i] == model.sensor_type[i]


def test_raw_mjcf_hub_positions_match_config(raw_model: mujoco.MjModel, model: mujoco.MjModel) -> None:
    for site in names.ROTOR_SITES:
        np.testing.assert_allclose(raw_model.site(site).pos, model.site(site).pos, rtol=0, atol=1e-6)


# ---- the paper's Table 1 inertia is not a rigid body --------------------------------------------
def test_paper_inertia_rejected_by_mujoco() -> None:
    spec = airframe_spec(DroneConfig())
    spec.body(names.BODY).inertia = list(PAPER_INERTIA)
    with pytest.raises(ValueError, match="inertia"):
        spec.compile()


def test_paper_inertia_rejected_by_config() -> None:
    with pytest.raises(ConfigError, match="inertia") as exc:
        AirframeConfig(inertia=PAPER_INERTIA)
    assert exc.value.field == "inertia"
    assert str(exc.value).startswith("AirframeConfig.inertia:")
