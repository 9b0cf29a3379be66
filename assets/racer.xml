<!--
  Agile racing quadrotor for QuadTrack (vehicle="racer"): the Agilicious-class racer of UZH RPG
  (Foehn et al., "Agilicious: Open-source and open-hardware agile quadrotor for vision-based
  flight", Science Robotics 7(67), 2022), with the parameters its group publishes for it in
  Flightmare's control environment, flightpy/configs/control/config.yaml, section
  quadrotor_dynamics (github.com/uzh-rpg/flightmare, commit 0d988101a69a39d1b2ab35dd5fa92067aa299f81).
  Same convention as quadrotor.xml (docs/env.md, "Vehicles"): one free body "quadrotor" with the
  centre of mass at its origin, four <motor> actuators rotor0..rotor3 on sites in the X layout
  (rotor0 +x+y, rotor1 +x-y, rotor2 -x-y, rotor3 -x+y), gear "0 0 1 0 0 +-c", ctrlrange "0 F_MAX".
  - mass 0.752 kg (mass).
  - inertia diag(0.0025, 0.0021, 0.0043) kg m^2 (inertia).
  - arm: rotors at x = +-0.075 m, y = +-0.10 m (tbm_fl, tbm_fr, tbm_bl, tbm_br), a stretched X.
  - rotor limit: thrust_map 1.562522e-6 N/(rad/s)^2 x motor_omega_max 2333 rad/s squared
    = 8.5046 N per rotor (the config's comment: "max thrust = 8.50 N"); 34.02 N in all,
    thrust-to-weight 4.61.
  - yaw-torque coefficient: kappa 0.022 m (N m of reaction torque per N of thrust).
  - motor time constant: motor_tau 0.033 s. QuadTrack's rotors respond at once on every vehicle
    (as on the Crazyflie default); the motor lag enters only through domain randomisation's
    motor_tau (docs/env.md).
  Contacts and constraints are disabled as in quadrotor.xml.
-->
<mujoco model="quadtrack_racer">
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
      <inertial pos="0 0 0" mass="0.752" diaginertia="0.0025 0.0021 0.0043"/>
      <geom name="hull" type="box" size="0.05 0.025 0.015" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_a" type="capsule" fromto="-0.075 -0.10 0 0.075 0.10 0" size="0.006" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_b" type="capsule" fromto="-0.075 0.10 0 0.075 -0.10 0" size="0.006" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop0" type="cylinder" pos="0.075 0.10 0.01" size="0.0635 0.002" material="prop_ccw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop1" type="cylinder" pos="0.075 -0.10 0.01" size="0.0635 0.002" material="prop_cw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop2" type="cylinder" pos="-0.075 -0.10 0.01" size="0.0635 0.002" material="prop_ccw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop3" type="cylinder" pos="-0.075 0.10 0.01" size="0.0635 0.002" material="prop_cw" contype="0" conaffinity="0" mass="0"/>
      <site name="rotor0" pos="0.075 0.10 0"/>
      <site name="rotor1" pos="0.075 -0.10 0"/>
      <site name="rotor2" pos="-0.075 -0.10 0"/>
      <site name="rotor3" pos="-0.075 0.10 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="rotor0" site="rotor0" gear="0 0 1 0 0 0.022" ctrlrange="0 8.5046"/>
    <motor name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.022" ctrlrange="0 8.5046"/>
    <motor name="rotor2" site="rotor2" gear="0 0 1 0 0 0.022" ctrlrange="0 8.5046"/>
    <motor name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.022" ctrlrange="0 8.5046"/>
  </actuator>
</mujoco>
