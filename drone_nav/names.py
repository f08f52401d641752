"""Every MJCF name the code refers to, in one place (bodies, joints, sites, sensors, actuators, cameras).

Code reads MuJoCo state by these names (``model.body(names.BODY)``), never by array slices.
"""

from __future__ import annotations

BODY = "drone"
"""The quadrotor: one rigid body carrying the frame's and the four rotors' mass and inertia."""
JOINT = "drone_free"
"""The free joint of :data:`BODY`: qpos = (x, y, z, qw, qx, qy, qz), qvel = (v_world, omega_body)."""
FRAME_GEOM = "drone_frame"
"""Collision box of the frame, 0.47 x 0.47 x 0.11 m."""
IMU_SITE = "imu"
"""Site at the centre of mass carrying the onboard and motion-capture sensors."""
ROTOR_SITES = ("rotor1_site", "rotor2_site", "rotor3_site", "rotor4_site")
"""Thrust application points (rotor hubs, sites of :data:`BODY`), numbered as in the paper's mixer (Eq. 10);
z axis = thrust direction. The rotors have no bodies: their masses are folded into :data:`BODY`."""
ROTOR_GEOMS = ("rotor1_disk", "rotor2_disk", "rotor3_disk", "rotor4_disk")
"""Rotor disks (collision cylinders, radius 0.1 m)."""
THRUST_ACTUATORS = ("thrust1", "thrust2", "thrust3", "thrust4")
"""Per-rotor actuators: ctrl = thrust (N) along the site's z axis, with the yaw reaction torque in the gear."""

# Sensors (all at the IMU site).
GYRO = "gyro"
"""Body-frame angular velocity, rad/s (3)."""
ACCELEROMETER = "accelerometer"
"""Body-frame specific force, m/s^2 (3)."""
ORIENTATION = "orientation"
"""Attitude quaternion (w, x, y, z), world frame (4)."""
POSITION = "position"
"""Motion-capture position of the IMU site, world frame, m (3)."""
VELOCITY = "velocity"
"""Motion-capture linear velocity, world frame, m/s (3)."""

# Custom numeric blocks read by the native controller (see drone_nav.control.layout).
ROTOR_PARAMS = "drone_nav_rotor"
"""Rotor physics parameters (kf, km, lags, drag, geometry) and model addresses."""
CONTROL_PARAMS = "drone_nav_control"
"""Cascaded-controller gains, rates and nominal airframe values."""

# World (arena) names.
FLOOR = "floor"
"""The ground plane."""
GOAL_SITE = "goal"
"""The yellow destination box (a site: visual only, no collision)."""
START_SITE = "start"
"""Take-off marker (a site)."""
OBSTACLE_PREFIX = "obstacle_"
"""Cylinder obstacles are geoms named obstacle_0, obstacle_1, ..."""
MESH_PREFIX = "mesh_obstacle_"
"""Mesh obstacles are geoms named mesh_obstacle_0, ..."""
MOVER_PREFIX = "mover_"
"""Moving cylinders are mocap bodies mover_0, mover_1, ... (geoms mover_<i>_geom)."""
WALL_PREFIX = "wall_"
"""Optional arena walls."""
CHASE_CAMERA = "chase"
"""Camera that follows the drone from behind and above."""
TOP_CAMERA = "top"
"""Fixed top-down camera over the arena."""

OBSTACLE_GROUP = 1
"""Geom group of obstacles (range rays see groups 0 and 1, never the drone's own group)."""
DRONE_GROUP = 2
"""Geom group of the drone's own geoms."""
