<!--
  Crazyflie 2.x class quadrotor for QuadTrack (values: shared REFERENCE.md, vehicle table).
  One free body; four rotor sites in X layout at 0.04 m on x and y; four motor actuators, each
  applying its rotor thrust along body z at its site plus the rotor's yaw reaction torque
  (gear[5] = +-0.00596 m, alternating). Contacts and constraints are disabled: the env detects
  the ground by height, and the plane below is only for pictures.
  The controller reads mass, inertia, arm, yaw coefficient and thrust limit from this model.
-->
<mujoco model="quadtrack_crazyflie">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" constraint="disable" energy="disable"/>
  </option>

  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <global offwidth="960" offheight="720"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.97 1" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.74" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="12 12" reflectance="0.05"/>
    <material name="frame" rgba="0.15 0.15 0.18 1"/>
    <material name="prop_cw" rgba="0.85 0.25 0.2 0.8"/>
    <material name="prop_ccw" rgba="0.2 0.45 0.85 0.8"/>
  </asset>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.05" material="grid" contype="0" conaffinity="0"/>
    <body name="quadrotor" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.028" diaginertia="2.3951e-5 2.3951e-5 3.2347e-5"/>
      <geom name="hull" type="box" size="0.015 0.015 0.006" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_a" type="capsule" fromto="-0.04 -0.04 0 0.04 0.04 0" size="0.003" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_b" type="capsule" fromto="-0.04 0.04 0 0.04 -0.04 0" size="0.003" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop0" type="cylinder" pos="0.04 0.04 0.006" size="0.022 0.001" material="prop_ccw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop1" type="cylinder" pos="0.04 -0.04 0.006" size="0.022 0.001" material="prop_cw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop2" type="cylinder" pos="-0.04 -0.04 0.006" size="0.022 0.001" material="prop_ccw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop3" type="cylinder" pos="-0.04 0.04 0.006" size="0.022 0.001" material="prop_cw" contype="0" conaffinity="0" mass="0"/>
      <site name="rotor0" pos="0.04 0.04 0"/>
      <site name="rotor1" pos="0.04 -0.04 0"/>
      <site name="rotor2" pos="-0.04 -0.04 0"/>
      <site name="rotor3" pos="-0.04 0.04 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="rotor0" site="rotor0" gear="0 0 1 0 0 0.00596" ctrlrange="0 0.15"/>
    <motor name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.00596" ctrlrange="0 0.15"/>
    <motor name="rotor2" site="rotor2" gear="0 0 1 0 0 0.00596" ctrlrange="0 0.15"/>
    <motor name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.00596" ctrlrange="0 0.15"/>
  </actuator>
</mujoco>
