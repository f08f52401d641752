"""Index layouts of the vectors the controller reads and writes.

Three flat float64 vectors carry everything, so that the native callback needs no Python objects:

* ``rotor`` params (model numeric :data:`drone_nav.names.ROTOR_PARAMS`): rotor physics and model addresses.
* ``ctrl`` params (model numeric :data:`drone_nav.names.CONTROL_PARAMS`): controller gains and rates.
* ``state`` (``MjData.userdata``): setpoints written by the user, controller memory, rotor speeds, flags.
  It is part of MuJoCo's physics state (``mjSTATE_USERDATA``), so saving, restoring and resetting a
  simulation saves, restores and resets the controller with it. A reset zeroes it; the controller
  initialises itself on its first call after that (``S_INIT == 0``).

Indices are plain module constants so that numba compiles them in as literals.
"""

from __future__ import annotations

MAGIC = 7251.0
"""First entry of both param vectors: marks a model built by drone_nav (the dispatcher skips others)."""
VERSION = 2.0
"""Second entry: layout version (2: rotor params end with the wrench's point of application)."""


def _enumerate(*names: str) -> dict[str, int]:
    return {n: i for i, n in enumerate(names)}


# ---- rotor physics params (numeric "drone_nav_rotor") ----------------------------------------------
ROTOR_FIELDS = _enumerate(
    "magic", "version",
    "qpos_adr", "qvel_adr", "ctrl_adr", "body_id",  # model addresses of the drone
    "kf", "km", "omega_max", "tau_up", "tau_down", "rotor_drag", "rolling_moment",
    "r1x", "r1y", "r1z", "r2x", "r2y", "r2z", "r3x", "r3y", "r3z", "r4x", "r4y", "r4z",  # hubs, body frame
    "spin1", "spin2", "spin3", "spin4",  # +1: yaw reaction torque +z (rotor spins clockwise from above)
    "com_x", "com_y", "com_z",  # where MuJoCo applies the drag wrench (the body's centre of mass), body frame, m
)
R_MAGIC, R_VERSION = 0, 1
R_QPOS, R_QVEL, R_CTRL, R_BODY = 2, 3, 4, 5
R_KF, R_KM, R_WMAX, R_TAU_UP, R_TAU_DOWN, R_DRAG, R_ROLL = 6, 7, 8, 9, 10, 11, 12
R_HUB = 13  # 4 x 3
R_SPIN = 25  # 4
R_COM = 29  # 3
ROTOR_SIZE = len(ROTOR_FIELDS)

# ---- controller params (numeric "drone_nav_control") -----------------------------------------------
CTRL_FIELDS = _enumerate(
    "magic", "version",
    "p_rate", "p_att", "p_vel",  # loop periods, s
    "mass", "gravity", "jxx", "jyy", "jzz", "arm_xy", "km", "kf", "omega_max",  # nominal airframe
    "kp_vel_xy", "ki_vel_xy", "max_acc_xy", "max_tilt",
    "kp_z", "max_vz", "kp_vz", "ki_vz", "max_acc_z",
    "kp_att_rp", "kp_att_yaw", "max_rate_rp", "max_rate_yaw",
    "kp_p", "kp_q", "kp_r", "ki_p", "ki_q", "ki_r", "kd_p", "kd_q", "kd_r", "max_rate_integral",
    "default_altitude", "max_vel_xy", "attitude_reserve",
)
C_MAGIC, C_VERSION = 0, 1
C_P_RATE, C_P_ATT, C_P_VEL = 2, 3, 4
C_MASS, C_G, C_JXX, C_JYY, C_JZZ, C_ARM, C_KM, C_KF, C_WMAX = 5, 6, 7, 8, 9, 10, 11, 12, 13
C_KP_VXY, C_KI_VXY, C_MAX_AXY, C_MAX_TILT = 14, 15, 16, 17
C_KP_Z, C_MAX_VZ, C_KP_VZ, C_KI_VZ, C_MAX_AZ = 18, 19, 20, 21, 22
C_KP_ATT_RP, C_KP_ATT_Y, C_MAX_RATE_RP, C_MAX_RATE_Y = 23, 24, 25, 26
C_KP_RATE, C_KI_RATE, C_KD_RATE = 27, 30, 33  # 3 each
C_MAX_RATE_I = 36
C_DEFAULT_ALT = 37
C_MAX_VXY = 38
C_ATT_RESERVE = 39
CTRL_SIZE = len(CTRL_FIELDS)

# ---- controller state (MjData.userdata) ------------------------------------------------------------
STATE_FIELDS = _enumerate(
    # setpoints (written by the user / env at any time)
    "vx_sp", "vy_sp", "z_sp", "yaw_sp", "sp_valid",
    # flags
    "init", "contact", "n_vel_updates",
    # schedule (simulation time of the next run of each loop, and of the last motor update)
    "t_next_rate", "t_next_att", "t_next_vel", "t_motor",
    # velocity loop memory and held outputs
    "i_vx", "i_vy", "i_vz", "roll_sp", "pitch_sp", "fz_des",
    # attitude loop held outputs (body-rate setpoints)
    "p_sp", "q_sp", "r_sp",
    # rate loop memory and held outputs
    "i_p", "i_q", "i_r", "p_prev", "q_prev", "r_prev",
    "mt", "mr", "mp", "my",
    # rotors: speed (state of the first-order motor model) and held speed setpoints, rad/s
    "w1", "w2", "w3", "w4", "wsp1", "wsp2", "wsp3", "wsp4",
)
S_VX_SP, S_VY_SP, S_Z_SP, S_YAW_SP, S_SP_VALID = 0, 1, 2, 3, 4
S_INIT, S_CONTACT, S_NVEL = 5, 6, 7
S_T_RATE, S_T_ATT, S_T_VEL, S_T_MOTOR = 8, 9, 10, 11
S_I_VX, S_I_VY, S_I_VZ, S_ROLL_SP, S_PITCH_SP, S_FZ = 12, 13, 14, 15, 16, 17
S_P_SP, S_Q_SP, S_R_SP = 18, 19, 20
S_I_P, S_I_Q, S_I_R, S_P_PREV, S_Q_PREV, S_R_PREV = 21, 22, 23, 24, 25, 26
S_MT, S_MR, S_MP, S_MY = 27, 28, 29, 30
S_W = 31  # 4
S_WSP = 35  # 4
STATE_SIZE = len(STATE_FIELDS)


def _check() -> None:
    """The hand-written indices must match the field lists (import-time guard)."""
    pairs = [
        (ROTOR_FIELDS, {"qpos_adr": R_QPOS, "kf": R_KF, "rolling_moment": R_ROLL, "r1x": R_HUB, "spin1": R_SPIN,
                        "com_x": R_COM}),
        (CTRL_FIELDS, {"p_rate": C_P_RATE, "mass": C_MASS, "omega_max": C_WMAX, "kp_vel_xy": C_KP_VXY,
                       "max_tilt": C_MAX_TILT, "kp_z": C_KP_Z, "max_acc_z": C_MAX_AZ, "kp_att_rp": C_KP_ATT_RP,
                       "max_rate_yaw": C_MAX_RATE_Y, "kp_p": C_KP_RATE, "ki_p": C_KI_RATE, "kd_p": C_KD_RATE,
                       "max_rate_integral": C_MAX_RATE_I, "default_altitude": C_DEFAULT_ALT,
                       "max_vel_xy": C_MAX_VXY, "attitude_reserve": C_ATT_RESERVE}),
        (STATE_FIELDS, {"sp_valid": S_SP_VALID, "n_vel_updates": S_NVEL, "t_motor": S_T_MOTOR, "fz_des": S_FZ,
                        "r_sp": S_R_SP, "r_prev": S_R_PREV, "my": S_MY, "w1": S_W, "wsp1": S_WSP}),
    ]
    for fields, expect in pairs:
        for name, idx in expect.items():
            if fields[name] != idx:
                raise AssertionError(f"layout index of {name!r} is {idx}, field list says {fields[name]}")


_check()
