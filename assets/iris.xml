<!-- The paper's quadrotor (Liu & Suzuki 2023, Table 1) = the RotorS "iris" airframe, X configuration.
     Units: SI (m, kg, s, N, rad). Frames: world z up; body FLU (x forward, y left, z up).
     Every number here equals the default drone_nav.config.AirframeConfig / SimConfig; drone_nav
     rewrites them from the config when it builds a model (see assets/README.md).
     Loadable on its own: `python -m mujoco.viewer --mjcf assets/iris.xml` (thrust sliders in N, no
     controller; drone_nav's controller runs in mjcb_control). -->
<mujoco model="iris">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler"/>
  <!-- userdata carries the controller state (drone_nav.control.layout.STATE_SIZE entries). -->
  <size nuserdata="39"/>

  <custom>
    <!-- Filled by drone_nav.airframe from the config; must be the model's first two numerics. -->
    <numeric name="drone_nav_rotor" size="32"/>
    <numeric name="drone_nav_control" size="40"/>
  </custom>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="0"/>
  </visual>

  <default>
    <default class="drone">
      <geom group="2" contype="1" conaffinity="1" density="0" rgba="0.15 0.15 0.18 1"/>
      <default class="drone_visual">
        <geom contype="0" conaffinity="0"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.27 0.3" rgb2="0.3 0.32 0.35" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 10" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" group="0"/>

    <body name="drone" pos="0 0 1" childclass="drone">
      <freejoint name="drone_free"/>
      <!-- One rigid body: the 1.5 kg frame plus four 0.005 kg rotor disks (r 0.1 m, 0.01 m thick) at the
           hubs below, folded together by the parallel-axis theorem (drone_nav.airframe.rigid_body):
           1.52 kg, centre of mass 0.000302632 m above the frame's centre. The frame's own inertia is
           Table 1's (0.0347563, 0.0458929, 0.0977) corrected to satisfy Ixx+Iyy>=Izz, i.e.
           (0.0404399, 0.0515765, 0.0920164) (see assets/README.md). Rotor bodies of their own would
           carry the same dynamics at 1.25x the cost per physics step. -->
      <inertial pos="0 0 0.000302632" mass="1.52" diaginertia="0.0411533 0.0522899 0.093422"/>
      <geom name="drone_frame" type="box" size="0.235 0.235 0.055"/>
      <geom class="drone_visual" type="capsule" fromto="-0.180666 -0.180666 0.01 0.180666 0.180666 0.01" size="0.012"/>
      <geom class="drone_visual" type="capsule" fromto="-0.180666 0.180666 0.01 0.180666 -0.180666 0.01" size="0.012"/>
      <geom class="drone_visual" type="box" pos="0.2 0 0" size="0.03 0.02 0.02" rgba="0.9 0.2 0.2 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <!-- Rotor disks are collision geoms of the frame body itself (one body for the broad phase:
           about 1.5x faster than disks on the rotor bodies, same contacts). -->
      <geom name="rotor1_disk" type="cylinder" pos="0.180666 0.180666 0.023" size="0.1 0.005" rgba="0.8 0.8 0.85 0.6"/>
      <geom name="rotor2_disk" type="cylinder" pos="0.180666 -0.180666 0.023" size="0.1 0.005" rgba="0.8 0.8 0.85 0.6"/>
      <geom name="rotor3_disk" type="cylinder" pos="-0.180666 -0.180666 0.023" size="0.1 0.005" rgba="0.3 0.3 0.35 0.6"/>
      <geom name="rotor4_disk" type="cylinder" pos="-0.180666 0.180666 0.023" size="0.1 0.005" rgba="0.3 0.3 0.35 0.6"/>
      <!-- Rotor thrust sites: hubs at (+-arm/sqrt2, +-arm/sqrt2, 0.023), arm = wheel base / 2 = 0.2555 m.
           1 front-left and 3 rear-right spin clockwise (yaw reaction +z): gear yaw = +km;
           2 front-right and 4 rear-left counter-clockwise: gear yaw = -km. -->
      <site name="rotor1_site" pos="0.180666 0.180666 0.023" size="0.01"/>
      <site name="rotor2_site" pos="0.180666 -0.180666 0.023" size="0.01"/>
      <site name="rotor3_site" pos="-0.180666 -0.180666 0.023" size="0.01"/>
      <site name="rotor4_site" pos="-0.180666 0.180666 0.023" size="0.01"/>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl = rotor thrust, N, in [0, kf * omega_max^2] = [0, 6.00319]. -->
    <motor name="thrust1" site="rotor1_site" gear="0 0 1 0 0 0.016" ctrlrange="0 6.00319"/>
    <motor name="thrust2" site="rotor2_site" gear="0 0 1 0 0 -0.016" ctrlrange="0 6.00319"/>
    <motor name="thrust3" site="rotor3_site" gear="0 0 1 0 0 0.016" ctrlrange="0 6.00319"/>
    <motor name="thrust4" site="rotor4_site" gear="0 0 1 0 0 -0.016" ctrlrange="0 6.00319"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <framepos name="position" objtype="site" objname="imu"/>
    <framelinvel name="velocity" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
