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


def test_frame_mass_and_inertia(model: mujoco.MjModel) -> None:
    body = model.body(names.BODY)
    assert body.mass[0] == pytest.approx(1.5, abs=1e-12)
    np.testing.assert_allclose(body.inertia, CORRECTED_INERTIA, rtol=0, atol=1e-12)
    np.testing.assert_allclose(body.ipos, 0.0, atol=1e-12)


def test_rotor_masses_and_subtree_mass(model: mujoco.MjModel) -> None:
    for rotor in names.ROTOR_BODIES:
        assert model.body(rotor).mass[0] == pytest.approx(0.005, abs=1e-12)
    assert model.body_subtreemass[model.body(names.BODY).id] == pytest.approx(1.52, abs=1e-12)


def test_hub_positions(model: mujoco.MjModel) -> None:
    for rotor, (sx, sy) in zip(names.ROTOR_BODIES, HUB_SIGNS, strict=True):
        np.testing.assert_allclose(model.body(rotor).pos, [sx * ARM_XY, sy * ARM_XY, 0.023], rtol=0, atol=1e-12)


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
    np.testing.assert_allclose(m.body(names.BODY).inertia, CORRECTED_INERTIA, rtol=0, atol=1e-12)
    # The MJCF prints 6 significant digits (rotor inertia, ctrlrange).
    np.testing.assert_allclose(m.body_inertia, model.body_inertia, rtol=1e-5, atol=0)
    np.testing.assert_allclose(m.actuator_ctrlrange, model.actuator_ctrlrange, rtol=1e-6, atol=0)
    for i in range(m.nsensor):
        assert m.sensor(i).name == model.sensor(i).name
        assert m.sensor_type[i] == model.sensor_type[i]


def test_raw_mjcf_hub_positions_match_config(raw_model: mujoco.MjModel, model: mujoco.MjModel) -> None:
    for rotor in names.ROTOR_BODIES:
        np.testing.assert_allclose(raw_model.body(rotor).pos, model.body(rotor).pos, rtol=0, atol=1e-6)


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
